"""The interactive trainer's window: one matplotlib figure with the world, the mode,
the state path and features, the key map, the last message, the examples per state
and the live training report.

The world is drawn by :class:`~hfa_marl.envs.render.WorldDrawing` (the drawing the
RGB frames use), with the trainer's overlays on top: the demonstrated agent
highlighted with its heading and trail, and the session's parameters (``A``, ``B``)
written at the targets they are bound to. The view only draws: it reads what to
show from the trainer (:mod:`hfa_marl.envs.trainer`) in :meth:`TrainerView.refresh`
and hands key presses and clicks in the world back to it.

Shown in a pyplot window, what changes every tick (the agents, the trail, the
status line) is blitted over a saved background; a change of a text panel or of the
food redraws everything. Headless (the Agg canvas) nothing is rendered until the
figure is saved.
"""

from __future__ import annotations

import math
import sys
import textwrap
from collections import deque
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from hfa_marl.envs.keymap import key_map_text
from hfa_marl.envs.render import EMPTY_AGENT, LOADED_AGENT, WorldDrawing
from hfa_marl.errors import HFAError
from hfa_marl.features import FeatureKind
from hfa_marl.model import DONE_BEHAVIOR

if TYPE_CHECKING:
    from hfa_marl.envs.trainer import Trainer

__all__ = ["DPI", "FIGSIZE", "TrainerView"]

#: The window's size in inches at :data:`DPI`: 1280 x 760 pixels, so that it fits a
#: 1280 x 800 screen.
FIGSIZE = (12.8, 7.6)
DPI = 100
#: The screen the window must fit (its dpi is lowered when a backend's pixel
#: density would make it larger), and the height the toolbar and a title bar take.
SCREEN = (1280, 800)
_WINDOW_CHROME = 90
_MODE_COLORS = {
    "demonstrating": "#1f77b4",
    "autonomous": "#2ca02c",
    "paused": "#888888",
}
_MODE_HINTS = {
    "demonstrating": ": keys choose the behavior",
    "autonomous": ": the learned HFA runs; keys correct it",
    "paused": ": space resumes, n steps",
}
_TRAIL = "#9467bd"
_PARAMETER = "#6a3d9a"
_MESSAGE = "#8c2d04"
_STATUS_TOP = 0.885  # figure fraction; the panels below it are stacked under it
_GAP = 0.014  # between panels, figure fraction
_BOTTOM = 0.01
_MESSAGE_WIDTH = 90
_STATUS_WIDTH = 82  # monospace characters that fit right of the world


class TrainerView:
    """The trainer's figure for a session ``name`` with states ``state_names``.

    ``show=True`` makes it a pyplot window (needs a display and an interactive
    backend); otherwise it is a figure on the Agg canvas. ``trail``: how many
    positions of the demonstrated agent the trail keeps.

    Attributes: ``fig``, ``ax_world`` (the world), ``ax_counts`` (examples per
    state), the text panels ``mode_text``, ``status_text``, ``keys_text``,
    ``message_text`` and ``report_text``, the bars ``bars`` (demonstrated) and
    ``cbars`` (corrections), ``trail`` (the agent's recent positions; NaN marks a
    jump) and ``background`` (the saved background the moving artists are blitted
    over; None until the window has been drawn).
    """

    def __init__(
        self,
        name: str,
        state_names: Sequence[str],
        *,
        show: bool = False,
        trail: int = 400,
    ) -> None:
        self.live = bool(show)
        self.fig = _figure(f"hfa-marl trainer: {name}", show)
        fig = self.fig
        self.ax_world = fig.add_axes((0.035, 0.06, 0.43, 0.86))
        ax = self.ax_world
        self.drawing: WorldDrawing | None = None
        self._overlays: list[Any] = []
        (self._trail_line,) = ax.plot(
            [], [], "-", color=_TRAIL, lw=1.2, alpha=0.6, zorder=4
        )
        (self._heading_line,) = ax.plot(
            [], [], "-", color=EMPTY_AGENT, lw=2.5, zorder=6
        )
        (self._agent_dot,) = ax.plot(
            [], [], "o", color=EMPTY_AGENT, ms=10, zorder=6, markeredgecolor="white"
        )
        # the demonstrated agent's sight (a world with a finite sight_range)
        self._sight = Circle((0, 0), 1.0, fill=False, ls="--", lw=1.0,
                             color=_TRAIL, alpha=0.8, zorder=5, visible=False)
        ax.add_patch(self._sight)
        self._title = ax.set_title("", fontsize=9)
        self.trail: deque[tuple[float, float]] = deque(maxlen=max(2, int(trail)))

        fig.text(0.5, 0.975, f"Training {name}", fontsize=16, weight="bold", va="top")
        self.mode_text = fig.text(0.5, 0.925, "", fontsize=13, weight="bold", va="top")
        mono = {"family": "monospace", "va": "top"}
        self.status_text = fig.text(0.5, _STATUS_TOP, "", fontsize=9, **mono)
        self.keys_text = fig.text(0.5, 0.755, "", fontsize=9, **mono)
        self.message_text = fig.text(
            0.5, 0.41, "", fontsize=9, color=_MESSAGE, va="top"
        )
        self.report_text = fig.text(0.5, 0.365, "", fontsize=7.5, **mono)
        # the panels' heights vary (features, states, messages): they are stacked
        # from their line counts and the measured line advance of each text style
        self._advance = {
            t: _line_advance(fig, t)
            for t in (
                self.status_text,
                self.keys_text,
                self.message_text,
                self.report_text,
            )
        }
        self._report = ""
        self._layout: tuple | None = None
        self._build_counts(state_names)

        self.background: Any = None
        self._panels: tuple | None = None
        self._report_key: tuple[int, ...] | None = None
        self._world_version = 0
        self._saving = False
        if self.live:
            for artist in self._animated:
                artist.set_animated(True)
            fig.canvas.mpl_connect("draw_event", self._on_draw)

    def _build_counts(self, state_names: Sequence[str]) -> None:
        bx = self.fig.add_axes((0.82, 0.46, 0.155, 0.3))
        self.ax_counts = bx
        names = [n for n in state_names if n != DONE_BEHAVIOR]
        self._count_states = names
        y = np.arange(len(names))
        zeros = np.zeros(len(names))
        self.bars = bx.barh(y, zeros, color="#4c72b0", label="demonstrated")
        self.cbars = bx.barh(y, zeros, color="#dd8452", label="corrections")
        bx.set_yticks(y, names, fontsize=8)
        bx.invert_yaxis()
        bx.tick_params(axis="x", labelsize=7)
        bx.legend(
            fontsize=7,
            loc="upper center",
            bbox_to_anchor=(0.5, -0.08),
            ncol=2,
            frameon=False,
        )
        bx.set_title("examples per state", fontsize=9)
        self._count_key: tuple[int, int] | None = None

    # -- events -----------------------------------------------------------------------

    def connect(
        self,
        on_key: Callable[[Any], None],
        on_click: Callable[[float, float, int, str | None], None],
        on_close: Callable[[], None],
    ) -> None:
        """Key presses go to ``on_key(event)``; clicks in the world to
        ``on_click(x, y, button, modifier)`` in world coordinates (``modifier``: the
        key held, such as "shift", or None); closing the window to
        ``on_close()``."""
        canvas = self.fig.canvas
        canvas.mpl_connect("key_press_event", on_key)
        self._on_click = on_click
        canvas.mpl_connect("button_press_event", self._click)
        canvas.mpl_connect("close_event", lambda _e: on_close())

    def _click(self, event: Any) -> None:
        if event.inaxes is not self.ax_world or event.xdata is None:
            return
        self._on_click(float(event.xdata), float(event.ydata), int(event.button),
                       getattr(event, "key", None))

    def timer(self, interval: int, callback: Callable[[], None]) -> Any:
        """A timer of the window's event loop (None when not shown)."""
        if not self.live:
            return None
        timer = self.fig.canvas.new_timer(interval=interval)
        timer.add_callback(callback)
        return timer

    # -- the world --------------------------------------------------------------------

    def show_world(self, world: Any, binding: dict[str, str], agent: int) -> None:
        """Draw a new situation: ``world`` (it changes only between episodes), the
        parameters of ``binding`` at their targets, and a fresh trail of
        ``agent``."""
        if self.drawing is not None:
            self.drawing.remove()
        for artist in self._overlays:
            artist.remove()
        self._overlays = []
        self.drawing = WorldDrawing(self.ax_world, world, title=False, legend=False)
        if self.live:
            for artist in self.drawing.moving:
                artist.set_animated(True)
        where = {"station": tuple(world.station)}
        where.update(
            zip(world.waypoint_names, map(tuple, world.waypoints), strict=True)
        )
        for param, target in binding.items():
            if target in where:
                self._overlays.append(
                    self.ax_world.annotate(
                        param,
                        where[target],
                        xytext=(-12, -14),
                        textcoords="offset points",
                        fontsize=12,
                        weight="bold",
                        color=_PARAMETER,
                    )
                )
        sight = float(getattr(world.config, "sight_range", math.inf))
        self._sight.set_visible(math.isfinite(sight))
        if math.isfinite(sight):
            self._sight.set_radius(sight)
        self._world_version += 1
        self.follow(world, agent)

    def follow(self, world: Any, agent: int) -> None:
        """A fresh trail of ``agent`` (a new episode, or another agent picked)."""
        self.trail.clear()
        self.trail.append(_xy(world, agent))

    def trace(self, world: Any, agent: int, *, jump: bool = False) -> None:
        """Add the agent's position to its trail (``jump``: it was moved by hand, a
        jump and not a path)."""
        if jump:
            self.trail.append((math.nan, math.nan))
        self.trail.append(_xy(world, agent))

    # -- refreshing -------------------------------------------------------------------

    def refresh(self, trainer: Trainer) -> None:
        """Update every artist from the trainer's state (its session, world, agent,
        mode, keys and message); redraw if shown."""
        s, world, agent = trainer.session, trainer.world, trainer.shown_agent
        assert self.drawing is not None, "show_world first"
        if self.drawing.update(world):
            self._world_version += 1
        x, y = _xy(world, agent)
        color = LOADED_AGENT if world.stored[agent] > 0 else EMPTY_AGENT
        self._agent_dot.set_data([x], [y])
        self._sight.set_center((x, y))
        self._agent_dot.set_color(color)
        tick = 0.045 * world.config.arena_size
        hd = float(world.headings[agent])
        self._heading_line.set_data(
            [x, x + tick * math.cos(hd)], [y, y + tick * math.sin(hd)]
        )
        self._heading_line.set_color(color)
        trail = np.array(self.trail, dtype=np.float64).reshape(-1, 2)
        self._trail_line.set_data(trail[:, 0], trail[:, 1])
        ledger = world.food_ledger()
        self._title.set_text(
            f"episode {s.episode}   t={s.tick}   stored {int(world.stored[agent])}"
            f"   in patches {ledger['in_patches']}   deposited {ledger['deposited']}"
        )
        mode = trainer.mode
        self.mode_text.set_text(mode.upper() + _MODE_HINTS[mode])
        self.mode_text.set_color(_MODE_COLORS[mode])
        self.status_text.set_text(_status(trainer))
        self.keys_text.set_text(key_map_text(trainer.keys, s.states, s.current))
        self.message_text.set_text(textwrap.fill(trainer.message, _MESSAGE_WIDTH))
        self._update_counts(trainer)
        key = (len(s.examples), len(s.removed), len(s.corrections))
        if key != self._report_key:
            self._report_key = key
            self._report = str(s.report())
        self._stack()
        panels = (
            self._layout,
            mode,
            self.keys_text.get_text(),
            trainer.message,
            self._count_key,
            key,
            self._world_version,
        )
        full = panels != self._panels
        self._panels = panels
        self._render(full)

    def _stack(self) -> None:
        """Place the text panels one under the other, and clip the report to what
        fits under them."""
        y = _STATUS_TOP
        layout = []
        for text in (self.status_text, self.keys_text, self.message_text):
            text.set_y(y)
            layout.append(y)
            lines = text.get_text().count("\n") + 1 if text.get_text() else 0
            y -= lines * self._advance[text] + _GAP
        self.report_text.set_y(y)
        fits = max(1, int((y - _BOTTOM) / self._advance[self.report_text]))
        self.report_text.set_text(_clip(self._report, fits))
        self._layout = (*layout, y, fits)

    def _update_counts(self, trainer: Trainer) -> None:
        s = trainer.session
        key = (len(s.examples), len(s.removed))
        if key == self._count_key:
            return
        self._count_key = key
        index = {n: i for i, n in enumerate(self._count_states)}
        demo = np.zeros(len(index))
        corr = np.zeros(len(index))
        for e in s.examples:
            i = index.get(e.state)
            if i is not None:
                (corr if e.correction else demo)[i] += 1
        for bar, d in zip(self.bars, demo, strict=True):
            bar.set_width(d)
        for bar, d, c in zip(self.cbars, demo, corr, strict=True):
            bar.set_x(d)
            bar.set_width(c)
        self.ax_counts.set_xlim(0, max(5.0, float((demo + corr).max()) * 1.15))
        removed = len(s.removed)
        self.ax_counts.set_title(
            f"examples per state ({removed} removed)"
            if removed
            else "examples per state",
            fontsize=9,
        )

    @property
    def _animated(self) -> list[Any]:
        """What changes every tick: blitted over the background of the rest."""
        moving = self.drawing.moving if self.drawing is not None else []
        return [
            self._trail_line,
            self._sight,
            *moving,
            self._heading_line,
            self._agent_dot,
            self._title,
            self.status_text,
        ]

    def _render(self, full: bool) -> None:
        """Redraw the window: everything when a panel changed, else only the moving
        artists over the saved background (a full draw of the text panels costs
        tens of milliseconds; a blit, a few)."""
        canvas = self.fig.canvas
        if not self.live or not hasattr(canvas, "restore_region"):  # closed
            return
        if full or self.background is None:
            self.background = None  # until the draw below has happened
            canvas.draw_idle()
            return
        canvas.restore_region(self.background)
        for artist in self._animated:
            self.fig.draw_artist(artist)
        canvas.blit(self.fig.bbox)

    def _on_draw(self, _event: Any) -> None:
        if self._saving:
            return
        self.background = self.fig.canvas.copy_from_bbox(self.fig.bbox)
        for artist in self._animated:
            self.fig.draw_artist(artist)

    # -- the window and images -------------------------------------------------------

    def block(self) -> None:
        """Show the window until it is closed (the event loop runs the timers)."""
        import matplotlib.pyplot as plt

        plt.show(block=True)

    def close(self) -> None:
        if self.live:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
            self.live = False

    def snapshot(self, path: str | Path) -> Path:
        """Render the window to an image file (any format matplotlib writes)."""
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        animated = [a for a in self._animated if a.get_animated()]
        self._saving = True
        try:  # a saved image has the moving artists too
            for artist in animated:
                artist.set_animated(False)
            self.fig.savefig(path, dpi=DPI)
        finally:
            for artist in animated:
                artist.set_animated(True)
            self._saving = False
        return path


def _figure(title: str, show: bool) -> Figure:
    if show:
        import matplotlib.pyplot as plt

        try:
            fig = plt.figure(num=title, figsize=FIGSIZE)
        except Exception as err:  # a stale DISPLAY, a broken GUI toolkit
            raise HFAError(
                f"cannot open the trainer window ({type(err).__name__}: "
                f"{' '.join(str(err).split())})"
            ) from err
        # matplotlib's own key bindings (s: save dialog, q: close, ...) would fight
        # the trainer's
        dpi = _fitted_dpi(fig)
        if dpi is not None:  # too big for the screen: the same layout, smaller
            plt.close(fig)
            fig = plt.figure(num=title, figsize=FIGSIZE, dpi=dpi)
        hid = getattr(fig.canvas.manager, "key_press_handler_id", None)
        if hid is not None:
            fig.canvas.mpl_disconnect(hid)
        return fig
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    fig = Figure(figsize=FIGSIZE, dpi=DPI)
    FigureCanvasAgg(fig)
    return fig


def _fitted_dpi(fig: Figure) -> float | None:
    """The dpi at which the window fits :data:`SCREEN` and the real screen, with
    room for the toolbar and a title bar, or None if it fits already. Tk scales a
    figure by the screen's pixel density once the window is mapped (on Linux by
    its measured dpi / 96): that is counted in."""
    window = getattr(fig.canvas.manager, "window", None)
    if window is None or not hasattr(window, "winfo_screenwidth"):
        return None  # not Tk: the nominal size
    try:
        width = min(SCREEN[0], int(window.winfo_screenwidth()))
        height = min(SCREEN[1], int(window.winfo_screenheight()))
        now = float(getattr(fig.canvas, "device_pixel_ratio", 1.0)) or 1.0
        ratio = now
        if sys.platform.startswith("linux"):
            ratio = float(window.winfo_fpixels("1i")) / 96
    except Exception:  # a window that cannot say: leave it
        return None
    logical = fig.dpi / now
    w, h = FIGSIZE[0] * logical * ratio, FIGSIZE[1] * logical * ratio
    scale = min(1.0, (width - 8) / w, (height - _WINDOW_CHROME) / h)
    return logical * scale if scale < 1.0 else None


def _line_advance(fig: Figure, text: Any) -> float:
    """The height one more line adds to ``text`` (in its font), as a figure
    fraction: measured when the canvas can lay text out, else estimated."""
    get_renderer = getattr(fig.canvas, "get_renderer", None)  # Agg-based canvases
    if get_renderer is not None:
        renderer = get_renderer()
        probe = fig.text(0, 0, "Ag", fontproperties=text.get_fontproperties())
        one = probe.get_window_extent(renderer).height
        probe.set_text("Ag\nAg\nAg")
        three = probe.get_window_extent(renderer).height
        probe.remove()
        return (three - one) / 2 / fig.bbox.height
    size = text.get_fontproperties().get_size_in_points()
    return 1.4 * size / 72 / fig.get_figheight()


def _xy(world: Any, agent: int) -> tuple[float, float]:
    p = world.positions[agent]
    return float(p[0]), float(p[1])


def _status(trainer: Trainer) -> str:
    s = trainer.session
    lines = [f"state     {' > '.join(s.path())}"]
    if s.upcoming is not None:
        lines[0] += f"   (the HFA chose {s.upcoming})"
    bind = ", ".join(f"{k}={v}" for k, v in s.binding.items()) or "-"
    lines.append(f"bind      {bind}")
    team = trainer.team
    if team is not None:  # a controller: the keys command the highlighted team
        lines.append(f"team      {trainer.agent} of {team.n_teams} "
                     f"({int(team.sizes[trainer.agent])} members; its first is "
                     f"highlighted)   others {trainer.others_label}")
    else:
        lines.append(
            f"agent     {trainer.agent} of {trainer.world.n_agents}   "
            f"others {trainer.others_label}  (o: none / mirror / learned)"
        )
    feats = []
    row = trainer.obs[trainer.agent]
    for f, v in zip(s.features or (), s.selected(row), strict=True):
        if f.kind is FeatureKind.TOROIDAL:
            feats.append(f"{f.name}={math.degrees(v):.0f}°")
        else:
            feats.append(f"{f.name}={v:.4g}")
    lines.append(
        textwrap.fill(
            "  ".join(feats) or "(only done)",
            _STATUS_WIDTH,
            initial_indent="features  ",
            subsequent_indent=" " * 10,
            break_on_hyphens=False,
            break_long_words=False,
        )
    )
    queued = list(trainer.keyboard.pending)
    lines.append(f"queued    {', '.join(queued) if queued else '-'}")
    if trainer.saved is not None:
        lines.append(f"saved to  {trainer.saved}")
    return "\n".join(lines)


def _clip(text: str, n: int) -> str:
    lines = text.splitlines()
    if len(lines) <= n:
        return text
    return "\n".join([*lines[: n - 1], f"  ... ({len(lines) - n + 1} more lines)"])
