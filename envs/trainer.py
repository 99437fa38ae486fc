"""The interactive trainer: demonstrate a behavior at the keyboard, in a matplotlib
window, as the paper's testbed did.

The lesson picks the states, the features and the grounding of the parameters (the
paper's Figure 3); the trainer then "drives" the agent by pressing the key of a state,
and the session records an example at every change. One key trains the HFA and lets
it run on its own; keys then *correct* it (with unlearning: the examples behind a
mistake are removed, and ``u`` puts them back). One key saves the learned HFA, with
its children, into a library folder.

Keys (shown in the window)::

    1 .. 9, 0, a, b, ...   the states, in the session's order (start excluded)
    space                  pause / resume
    n                      one tick (while paused)
    e                      end the episode: the next situation, the agent re-placed
    t                      train and run autonomously (state keys then correct)
    d                      back to demonstrating
    u                      undo the last unlearning removal
    s                      save the learned HFA and its children into the library
    + / -                  faster / slower
    q                      quit

A left click in the world moves the agent there; a right click turns it toward the
click (the paper "placed the agent in various situations").

Everything is drawn on one :class:`~matplotlib.figure.Figure`. Headless (the Agg
canvas: tests, servers) the same figure is driven by :meth:`Trainer.press` or by
synthetic key events and advanced by :meth:`Trainer.tick`; with a display,
:meth:`Trainer.run` opens it in a pyplot window with a timer that ticks.
"""

from __future__ import annotations

import math
import textwrap
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.collections import PatchCollection
from matplotlib.figure import Figure
from matplotlib.patches import Circle

from hfa_marl.demonstrators import KeyboardDemonstrator
from hfa_marl.envs.demonstrators import Episode, Lesson
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.errors import HFAError
from hfa_marl.features import FeatureKind
from hfa_marl.library import Library, load_library
from hfa_marl.model import DONE_BEHAVIOR, HFA, START
from hfa_marl.training import TrainingSession

__all__ = ["CONTROL_KEYS", "LESSONS", "Trainer", "main", "state_keys"]

#: Control keys and what they do (the state keys are added per session).
CONTROL_KEYS: Mapping[str, str] = {
    "space": "pause / resume",
    "n": "one tick (paused)",
    "e": "end episode, re-place agent",
    "t": "train, run autonomously",
    "d": "back to demonstrating",
    "u": "undo last unlearning",
    "s": "save to the library",
    "+": "faster",
    "-": "slower",
    "q": "quit",
}
_ALIASES = {" ": "space", "=": "+", "pause": "space"}
# state keys after the digits: letters that are not control keys
_LETTERS = "abcfghijklmoprvwxyz"

#: The behaviors main() can teach, and the library behaviors each is trained on.
LESSONS: Mapping[str, tuple[str, ...]] = {
    "go-to": (),
    "harvest": ("go-to",),
    "deposit": ("go-to",),
    "forage": ("harvest", "deposit"),
}

FIGSIZE = (14.0, 8.0)
DPI = 100
_FOOD = "#3a9d23"
_STATION = "#d62728"
_OBSTACLE = "#7f7f7f"
_WAYPOINT = "#1f77b4"
_AGENT = "#222222"
_LOADED = "#ff8c00"
_MODE_COLORS = {
    "demonstrating": "#1f77b4",
    "autonomous": "#2ca02c",
    "paused": "#888888",
}
_REPORT_LINES = 24


def state_keys(states: Sequence[str]) -> dict[str, str]:
    """Key -> state for the choosable states (start excluded): 1..9, 0, then letters
    that no control key uses."""
    choosable = [s for s in states if s != START]
    pool = [*"123456789", "0", *_LETTERS]
    if len(choosable) > len(pool):
        raise HFAError(f"{len(choosable)} states are more than the trainer has keys")
    return dict(zip(pool, choosable, strict=False))


def endless(
    episodes: Callable[[np.random.Generator, int], list[Episode]],
    rng: np.random.Generator,
    chunk: int = 20,
) -> Iterator[Episode]:
    """A lesson's episode generator as an endless stream (drawn ``chunk`` at a time,
    so its rotation of corner cases is kept: go-to every 5th, harvest every 4th)."""
    while True:
        yield from episodes(rng, chunk)


class Trainer:
    """Demonstrate, train, correct and save one behavior in a matplotlib figure.

    ``session``: the :class:`TrainingSession` to record into. The situations come
    from ``episodes`` (an iterable of :class:`~hfa_marl.envs.demonstrators.Episode`,
    such as a lesson's, see :meth:`from_lesson`), or else from ``world`` reset with
    seeds ``seed, seed + 1, ...`` and then ``setup(world)``. ``bind`` grounds the
    session's parameters where an episode does not. ``library`` (the behaviors the
    states run) re-resolves the session's library states. ``out``: the library
    folder ``s`` saves into. ``agent`` is the agent under training; the other agents
    idle. ``max_ticks`` ends an episode early (None, the default: only done, the
    episode's own ``stop``, the world's time limit or ``e`` end it; the episodes'
    ``max_ticks``, budgets for scripted demonstrators, are not used: a person needs
    time).

    ``show=True`` draws on a pyplot window (needs a display; see :meth:`run`);
    otherwise the figure is an Agg canvas that is only rendered when saved.
    """

    def __init__(
        self,
        session: TrainingSession,
        world: ForagingWorld | None = None,
        *,
        out: str | Path,
        library: Mapping[str, HFA] | None = None,
        bind: Mapping[str, str] | None = None,
        setup: Callable[[ForagingWorld], None] | None = None,
        episodes: Iterable[Episode] | None = None,
        agent: int = 0,
        seed: int = 0,
        max_ticks: int | None = None,
        show: bool = False,
        interval: int = 100,
        trail: int = 400,
    ) -> None:
        if episodes is None and world is None:
            raise HFAError("Trainer: give a world or episodes to demonstrate in")
        self.session = session
        if library is not None:
            session.end_episode()
            session.use_library(library)
        self.out = Path(out)
        self.bind = dict(bind or {})
        self.agent = agent
        self.max_ticks = max_ticks
        self.interval = int(interval)
        self.keyboard = KeyboardDemonstrator()
        self.keys = state_keys(session.state_names)
        self.paused = False
        self.running = True
        #: the last thing that happened (shown under the key map)
        self.message = ""
        #: where the last save went (None: not saved yet)
        self.saved: Path | None = None
        if episodes is not None:
            self._episodes: Iterator[Episode] = iter(episodes)
        else:
            assert world is not None
            self._episodes = (Episode(world, seed + k, None, setup) for k in _count())
        self._trail: deque[tuple[float, float]] = deque(maxlen=max(2, int(trail)))
        self._seen_corrections = len(session.corrections)
        self._report_key: tuple[int, ...] | None = None
        self.live = bool(show)
        self._static: list[Any] = []
        self._layout_version = 0
        self._build_figure(show)
        self.next_episode(None)
        if session.examples:
            self.message = f"resumed {len(session.examples)} examples"
            if session.log_path is not None:
                self.message += f" from {session.log_path}"
        self.refresh()

    @classmethod
    def from_lesson(
        cls, lesson: Lesson, *, out: str | Path, seed: int = 0, **kwargs: Any
    ) -> Trainer:
        """A trainer for a lesson of :mod:`hfa_marl.envs.demonstrators`: its session
        and its endless stream of episodes (seeded by ``seed``)."""
        rng = np.random.default_rng([seed, 7])
        return cls(
            lesson.session, out=out, episodes=endless(lesson.episodes, rng), **kwargs
        )

    # -- properties -------------------------------------------------------------------

    @property
    def world(self) -> ForagingWorld:
        """The world of the current episode."""
        return self.situation.world

    @property
    def mode(self) -> str:
        """One of paused, autonomous (the learned HFA runs; keys correct) and
        demonstrating."""
        if self.paused:
            return "paused"
        return "autonomous" if self.session.learned is not None else "demonstrating"

    def path(self) -> list[str]:
        """The active states from the session's HFA down to the atomic level."""
        s = self.session
        child = getattr(s, "_children", {}).get(s.state)
        return [s.current, *(child.path() if child is not None else [])]

    # -- episodes ---------------------------------------------------------------------

    def next_episode(self, reason: str | None = "ended by you") -> None:
        """End the episode (if one is open) and start the next situation."""
        s = self.session
        was = s.episode
        s.end_episode()
        self.keyboard.reset()
        ep = next(self._episodes)
        #: the current situation (an Episode: world, seed, bind, setup, stop)
        self.situation = ep
        world = ep.world
        self._obs = world.reset(ep.seed)
        if ep.setup is not None:
            ep.setup(world)
            self._obs = world.observe()
        bind = dict(ep.bind) if ep.bind is not None else self.bind
        s.start(world, self.agent, bind=bind)
        self._idle = world.actions.index("idle")
        self._actions = np.full(world.n_agents, self._idle, dtype=np.int64)
        self._trail.clear()
        self._trail.append(self._agent_xy())
        self._draw_static()
        if reason is not None:
            self.message = (
                f"episode {was} {reason}; episode {s.episode}: agent re-placed"
            )
        self.refresh()

    def place(
        self,
        position: Sequence[float] | None = None,
        heading: float | None = None,
        stored: int | None = None,
    ) -> None:
        """Put the agent under training into a situation (mid-episode)."""
        self.world.place(self.agent, position=position, heading=heading, stored=stored)
        self._obs = self.world.observe()
        self._trail.append((math.nan, math.nan))  # a jump, not a path
        self._trail.append(self._agent_xy())
        self.refresh()

    # -- ticking ----------------------------------------------------------------------

    def tick(self) -> bool:
        """One tick unless paused or quit; returns whether it ran."""
        if not self.running or self.paused:
            return False
        self._advance()
        return True

    def _advance(self) -> None:
        s = self.session
        row = self._obs[self.agent]
        named = dict(zip(self.world.columns, row.tolist(), strict=True))

        def choice(done: bool) -> str | None:
            current = s.upcoming if s.upcoming is not None else s.current
            return self.keyboard.choose(named, current, done)

        self._actions[self.agent] = s.act(row, choice)
        self._obs, _, _, trunc = self.world.step(self._actions)
        self._trail.append(self._agent_xy())
        if len(s.corrections) > self._seen_corrections:
            self._seen_corrections = len(s.corrections)
            self.message = _correction_text(s)
        ep = self.situation
        if ep.stop_on_done and s.current == START and s.done:
            self.next_episode("done")
        elif ep.stop is not None and ep.stop(self.world):
            self.next_episode("reached its goal")
        elif bool(trunc[self.agent]):
            self.next_episode("hit the world's time limit")
        elif self.max_ticks is not None and s.tick >= self.max_ticks:
            self.next_episode(f"ran {self.max_ticks} ticks")
        else:
            self.refresh()

    def _on_timer(self) -> None:
        if not self.running:  # a tick queued before the window closed
            return
        try:
            self.tick()
        except (HFAError, ValueError) as err:  # no traceback per tick: say it, pause
            self.paused = True
            self.message = f"error: {err}"
            self.refresh()

    # -- keys -------------------------------------------------------------------------

    def press(self, key: str | None) -> str:
        """Handle one key as the window does; returns what it did ("" if nothing)."""
        if not key or not self.running:
            return ""
        key = _ALIASES.get(key, key)
        if key not in self.keys and key not in CONTROL_KEYS:
            key = key.lower()
        s = self.session
        if key in self.keys:
            state = self.keys[key]
            self.keyboard.press(state)
            verb = "correct to" if s.learned is not None else "pressed"
            self.message = f"{verb} {state}"
        elif key == "space":
            self.paused = not self.paused
            self.message = "paused" if self.paused else "resumed"
        elif key == "n":
            self._advance()
            return "step"
        elif key == "e":
            self.next_episode()
        elif key == "t":
            self.train()
        elif key == "d":
            s.demonstrate()
            self.message = "demonstrating: keys choose the behavior"
        elif key == "u":
            ids = s.undo()
            self.message = (
                f"undo: restored examples {_ids(ids)}" if ids else "nothing to undo"
            )
        elif key == "s":
            self.save()
        elif key in ("+", "-"):
            factor = 0.5 if key == "+" else 2.0
            self.interval = int(min(2000, max(10, self.interval * factor)))
            if self._timer is not None:
                self._timer.interval = self.interval
            self.message = f"{1000 / self.interval:.0f} ticks/s"
        elif key == "q":
            self.quit()
            return "quit"
        else:
            return ""
        self.refresh()
        return key

    def _on_key(self, event: Any) -> None:
        try:
            self.press(event.key)
        except (HFAError, ValueError) as err:  # a message, never a traceback
            self.message = f"error: {err}"
            self.refresh()

    def _on_click(self, event: Any) -> None:
        if event.inaxes is not self.ax_world or event.xdata is None:
            return
        try:
            if event.button == 3:  # turn toward the click
                x, y = self._agent_xy()
                self.place(heading=math.atan2(event.ydata - y, event.xdata - x))
            elif event.button == 1:
                self.place(position=(event.xdata, event.ydata))
        except ValueError as err:  # inside an obstacle, outside the arena
            self.message = str(err)
            self.refresh()

    # -- actions ----------------------------------------------------------------------

    def train(self) -> HFA | None:
        """Train from the examples so far and let the learned HFA run (``t``)."""
        s = self.session
        if not s.examples:
            self.message = "nothing to train yet: demonstrate first (a state key)"
            return None
        try:
            hfa = s.autonomous()
        except HFAError as err:
            self.message = f"cannot train: {err}"
            return None
        self.message = (
            f"trained {hfa.name} on {len(s.examples)} examples "
            f"({len(hfa.states)} states): autonomous, keys now correct"
        )
        return hfa

    def save(self) -> Path | None:
        """Train and save the HFA with its children into ``out`` (``s``)."""
        s = self.session
        if not s.examples:
            self.message = "nothing to save yet: demonstrate first"
            return None
        try:
            lib = Library([s.train()])
            lib.save(self.out)
        except (HFAError, OSError) as err:
            self.message = f"cannot save: {err}"
            return None
        self.saved = self.out
        self.message = f"saved {', '.join(lib.order())} to {self.out}"
        return self.out

    def quit(self) -> None:
        """Stop ticking, close the episode and the window (``q``)."""
        self.running = False
        self.session.end_episode()
        if self._timer is not None:
            self._timer.stop()
        self.message = "quit"
        if self.live:
            import matplotlib.pyplot as plt

            plt.close(self.fig)
            self.live = False

    def run(self) -> None:
        """Open the window and tick on a timer until ``q`` or the window closes."""
        if not self.live:
            raise HFAError("Trainer.run needs show=True (a pyplot window)")
        import matplotlib.pyplot as plt

        assert self._timer is not None
        self._timer.start()
        plt.show(block=True)
        if self.running:  # the window was closed
            self.quit()

    # -- the figure -------------------------------------------------------------------

    def _build_figure(self, show: bool) -> None:
        s = self.session
        if show:
            import matplotlib.pyplot as plt

            try:
                fig = plt.figure(num=f"hfa-marl trainer: {s.name}", figsize=FIGSIZE)
            except Exception as err:  # a stale DISPLAY, a broken GUI toolkit
                raise HFAError(
                    f"cannot open the trainer window ({type(err).__name__}: "
                    f"{' '.join(str(err).split())})"
                ) from err
            # matplotlib's own key bindings (s: save dialog, q: close, ...) would
            # fight ours
            hid = getattr(fig.canvas.manager, "key_press_handler_id", None)
            if hid is not None:
                fig.canvas.mpl_disconnect(hid)
        else:
            from matplotlib.backends.backend_agg import FigureCanvasAgg

            fig = Figure(figsize=FIGSIZE, dpi=DPI)
            FigureCanvasAgg(fig)
        self.fig = fig
        fig.canvas.mpl_connect("key_press_event", self._on_key)
        fig.canvas.mpl_connect("button_press_event", self._on_click)
        fig.canvas.mpl_connect("close_event", lambda _e: self.running and self.quit())
        self._timer = None
        if show:
            self._timer = fig.canvas.new_timer(interval=self.interval)
            self._timer.add_callback(self._on_timer)

        ax = fig.add_axes((0.035, 0.06, 0.43, 0.86))
        self.ax_world = ax
        ax.set_facecolor("#fbfbf4")
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
        for side in ax.spines.values():
            side.set_linewidth(2.5)
        (self._trail_line,) = ax.plot(
            [], [], "-", color="#9467bd", lw=1.2, alpha=0.6, zorder=4
        )
        (self._others,) = ax.plot([], [], "o", color="#aaaaaa", ms=4, zorder=4)
        (self._heading_line,) = ax.plot([], [], "-", color=_AGENT, lw=2.5, zorder=6)
        (self._agent_dot,) = ax.plot(
            [], [], "o", color=_AGENT, ms=10, zorder=6, markeredgecolor="white"
        )
        self._title = ax.set_title("", fontsize=9)

        fig.text(0.5, 0.975, f"Training {s.name}", fontsize=16, weight="bold", va="top")
        self._mode_text = fig.text(0.5, 0.925, "", fontsize=13, weight="bold", va="top")
        mono = {"family": "monospace", "va": "top"}
        self._status_text = fig.text(0.5, 0.885, "", fontsize=9, **mono)
        self._keys_text = fig.text(0.5, 0.775, "", fontsize=9, **mono)
        self._message_text = fig.text(
            0.5, 0.405, "", fontsize=9, color="#8c2d04", va="top"
        )
        self._report_text = fig.text(0.5, 0.33, "", fontsize=7.5, **mono)
        # what changes every tick is blitted over a background of the rest
        self._animated = [
            self._trail_line,
            self._others,
            self._heading_line,
            self._agent_dot,
            self._title,
            self._status_text,
        ]
        self._bg: Any = None
        self._panels: tuple | None = None
        self._saving = False
        if show:
            for artist in self._animated:
                artist.set_animated(True)
            fig.canvas.mpl_connect("draw_event", self._on_draw)

        bx = fig.add_axes((0.8, 0.46, 0.17, 0.3))
        self.ax_counts = bx
        names = [n for n in s.state_names if n != DONE_BEHAVIOR]
        self._count_states = names
        y = np.arange(len(names))
        zeros = np.zeros(len(names))
        self._bars = bx.barh(y, zeros, color="#4c72b0", label="demonstrated")
        self._cbars = bx.barh(y, zeros, color="#dd8452", label="corrections")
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

    def _draw_static(self) -> None:
        """The parts of the world that change only between episodes."""
        for artist in self._static:
            artist.remove()
        self._static = []
        self._layout_version += 1
        ax, world = self.ax_world, self.world
        size = world.config.arena_size
        ax.set_xlim(0, size)
        ax.set_ylim(0, size)
        add = self._static.append
        circles = [Circle((x, y), world.patch_radius) for x, y in world.patch_centers]
        self._patches = PatchCollection(circles, edgecolor=_FOOD, linewidth=1, zorder=1)
        ax.add_collection(self._patches)
        add(self._patches)
        self._patch_labels = []
        if len(circles) <= 24:
            for x, y in world.patch_centers:
                t = ax.text(x, y, "", ha="center", va="center", fontsize=7, zorder=2)
                self._patch_labels.append(t)
                add(t)
        self._amounts_shown: np.ndarray | None = None
        sx, sy = world.station
        add(
            ax.add_patch(
                Circle(
                    (sx, sy),
                    world.station_radius,
                    facecolor=_STATION,
                    alpha=0.25,
                    edgecolor=_STATION,
                    lw=1.5,
                    zorder=1,
                )
            )
        )
        add(ax.plot([sx], [sy], "x", color=_STATION, ms=9, mew=2, zorder=2)[0])
        for x, y, r in world.obstacles:
            add(
                ax.add_patch(
                    Circle(
                        (x, y), r, facecolor=_OBSTACLE, edgecolor="#555555", zorder=1
                    )
                )
            )
        params = {v: k for k, v in self.session.binding.items()}
        where = {"station": (sx, sy)}
        for name, (x, y) in zip(world.waypoint_names, world.waypoints, strict=True):
            where[name] = (x, y)
            add(ax.plot([x], [y], "+", color=_WAYPOINT, ms=12, mew=2, zorder=2)[0])
            add(
                ax.annotate(
                    name,
                    (x, y),
                    xytext=(5, 5),
                    textcoords="offset points",
                    fontsize=7,
                    color=_WAYPOINT,
                )
            )
        for target, param in params.items():
            if target in where:
                add(
                    ax.annotate(
                        param,
                        where[target],
                        xytext=(-12, -14),
                        textcoords="offset points",
                        fontsize=12,
                        weight="bold",
                        color="#6a3d9a",
                    )
                )

    def refresh(self) -> None:
        """Update every artist from the session and the world; redraw if shown."""
        s, world = self.session, self.world
        # the world
        amounts = world.patch_amounts
        if self._amounts_shown is None or not np.array_equal(
            amounts, self._amounts_shown
        ):
            self._amounts_shown = np.array(amounts)
            share = amounts / np.maximum(world.initial_patch_amounts, 1)
            rgba = np.tile(np.array([0.227, 0.616, 0.137, 0.0]), (len(amounts), 1))
            rgba[:, 3] = np.where(amounts > 0, 0.15 + 0.75 * np.minimum(share, 1), 0)
            self._patches.set_facecolor(rgba)
            for label, a in zip(self._patch_labels, amounts, strict=False):
                label.set_text(str(int(a)))
        pos, h = world.positions, world.headings
        x, y = self._agent_xy()
        others = np.delete(pos, self.agent, axis=0)
        self._others.set_data(others[:, 0], others[:, 1])
        color = _LOADED if world.stored[self.agent] > 0 else _AGENT
        self._agent_dot.set_data([x], [y])
        self._agent_dot.set_color(color)
        tick = 0.045 * world.config.arena_size
        hd = float(h[self.agent])
        self._heading_line.set_data(
            [x, x + tick * math.cos(hd)], [y, y + tick * math.sin(hd)]
        )
        self._heading_line.set_color(color)
        trail = np.array(self._trail, dtype=np.float64).reshape(-1, 2)
        self._trail_line.set_data(trail[:, 0], trail[:, 1])
        ledger = world.food_ledger()
        self._title.set_text(
            f"episode {s.episode}   t={s.tick}   stored {int(world.stored[self.agent])}"
            f"   in patches {ledger['in_patches']}   deposited {ledger['deposited']}"
        )
        # the panels
        mode = self.mode
        self._mode_text.set_text(
            mode.upper()
            + {
                "demonstrating": ": keys choose the behavior",
                "autonomous": ": the learned HFA runs; keys correct it",
                "paused": ": space resumes, n steps",
            }[mode]
        )
        self._mode_text.set_color(_MODE_COLORS[mode])
        self._status_text.set_text(self._status())
        self._keys_text.set_text(self._key_map())
        self._message_text.set_text(textwrap.fill(self.message, 95))
        self._update_counts()
        key = (len(s.examples), len(s.removed), len(s.corrections))
        if key != self._report_key:
            self._report_key = key
            self._report_text.set_text(_clip(str(s.report()), _REPORT_LINES))
        panels = (
            mode,
            self._keys_text.get_text(),
            self.message,
            self._count_key,
            key,
            self._amounts_shown.tobytes(),
            self._layout_version,
        )
        full = panels != self._panels
        self._panels = panels
        self._render(full)

    def _render(self, full: bool) -> None:
        """Redraw the window: everything when a panel changed, else only the moving
        artists over the saved background (a full draw of the text panels costs
        tens of milliseconds; a blit, a few)."""
        canvas = self.fig.canvas
        if not self.live or not hasattr(canvas, "restore_region"):  # closed
            return
        if full or self._bg is None:
            self._bg = None  # until the draw below has happened
            canvas.draw_idle()
            return
        canvas.restore_region(self._bg)
        for artist in self._animated:
            self.fig.draw_artist(artist)
        canvas.blit(self.fig.bbox)

    def _on_draw(self, _event: Any) -> None:
        if self._saving:
            return
        self._bg = self.fig.canvas.copy_from_bbox(self.fig.bbox)
        for artist in self._animated:
            self.fig.draw_artist(artist)

    def _status(self) -> str:
        s = self.session
        lines = [f"state     {' > '.join(self.path())}"]
        if s.upcoming is not None:
            lines[0] += f"   (the HFA chose {s.upcoming})"
        bind = ", ".join(f"{k}={v}" for k, v in s.binding.items()) or "-"
        lines.append(f"bind      {bind}")
        feats = []
        for f, v in zip(
            s.features or (), s.selected(self._obs[self.agent]), strict=True
        ):
            if f.kind is FeatureKind.TOROIDAL:
                feats.append(f"{f.name}={math.degrees(v):.0f}°")
            else:
                feats.append(f"{f.name}={v:.4g}")
        lines.append(f"features  {'  '.join(feats) or '(only done)'}")
        queued = list(self.keyboard.pending)
        lines.append(f"queued    {', '.join(queued) if queued else '-'}")
        if self.saved is not None:
            lines.append(f"saved to  {self.saved}")
        return "\n".join(lines)

    def _key_map(self) -> str:
        s = self.session
        current = s.current
        lines = ["keys"]
        by_name = {st.name: st for st in s.states}
        for key, name in self.keys.items():
            st = by_name[name]
            label = name
            if st.bindings:
                label += f"({', '.join(f'{k}={v}' for k, v in st.bindings.items())})"
            mark = ">" if name == current else " "
            lines.append(f"{mark} {key:<5} {label}")
        lines.append("")
        lines.extend(f"  {k:<5} {what}" for k, what in CONTROL_KEYS.items())
        lines.append("  click: place agent; right click: face")
        return "\n".join(lines)

    def _update_counts(self) -> None:
        s = self.session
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
        for bar, d in zip(self._bars, demo, strict=True):
            bar.set_width(d)
        for bar, d, c in zip(self._cbars, demo, corr, strict=True):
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

    def _agent_xy(self) -> tuple[float, float]:
        p = self.world.positions[self.agent]
        return float(p[0]), float(p[1])

    # -- images -----------------------------------------------------------------------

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


def _count() -> Iterator[int]:
    k = 0
    while True:
        yield k
        k += 1


def _ids(ids: Sequence[int]) -> str:
    ids = list(ids)
    return str(ids) if len(ids) <= 12 else f"{ids[:12]} ... ({len(ids)} in all)"


def _clip(text: str, n: int) -> str:
    lines = text.splitlines()
    if len(lines) <= n:
        return text
    return "\n".join([*lines[: n - 1], f"  ... ({len(lines) - n + 1} more lines)"])


def _correction_text(s: TrainingSession) -> str:
    c = s.corrections[-1]
    head = f"correction in {c.state}: the HFA chose {c.wrong}, you said {c.right}"
    if c.kind == "noise":
        return (
            f"{head}. noise: removed examples {_ids([e.id for e in c.removed])} "
            "(u puts them back)"
        )
    return f"{head}. undersampling: nothing nearby to blame; the correction was added"


# ------------------------------------------------------------------------- main


def lesson(
    behavior: str,
    library: Mapping[str, HFA] | None = None,
    *,
    seed: int = 0,
    log_dir: str | Path | None = None,
) -> Lesson:
    """The lesson of ``behavior`` (its states, features, grounding and situations)
    from :mod:`hfa_marl.envs.demonstrators`."""
    from hfa_marl.envs import demonstrators as d

    if behavior not in LESSONS:
        raise HFAError(
            f"the interactive trainer has no lesson for {behavior!r}; it teaches "
            f"{list(LESSONS)}"
        )
    needs = LESSONS[behavior]
    if needs:
        missing = [n for n in needs if library is None or n not in library]
        if missing:
            raise HFAError(
                f"{behavior} is trained on {', '.join(needs)}; the library lacks "
                f"{', '.join(missing)} (train it first, or pass --library)"
            )
    kw: dict[str, Any] = {"seed": seed, "log_dir": log_dir}
    if behavior == "go-to":
        return d.go_to_lesson(**kw)
    maker = {
        "harvest": d.harvest_lesson,
        "deposit": d.deposit_lesson,
        "forage": d.forage_lesson,
    }[behavior]
    assert library is not None
    return maker(library, **kw)


def main(
    behavior: str,
    *,
    out: str | Path,
    seed: int = 0,
    library: str | Path | None = None,
    show: bool | None = None,
    script: Iterable[str] = (),
    snapshot: str | Path | None = None,
    interval: int = 100,
) -> int:
    """Train ``behavior`` interactively; ``s`` in the window saves it, with its
    children, into the library folder ``out``. Returns the exit status (0).

    The children come from ``library`` (a folder; None: the shipped library): to build
    on behaviors you trained, pass the folder you saved them to. The demonstration is
    logged to ``out/logs/interactive/<behavior>.jsonl`` as it is made, and a later
    run resumes from that log (delete it to start over).

    ``show``: None opens a window if a display and an interactive matplotlib backend
    exist, and otherwise raises :class:`HFAError` (one line from the command line,
    exit status 2: a person at the keys needs a window). ``show=False`` runs
    headless: it presses the keys of ``script`` with one tick after each, writes
    ``snapshot`` (an image of the window) if given and returns; nothing is saved to
    the library unless the script presses ``s``.
    """
    if behavior not in LESSONS:
        lesson(behavior)  # raises, naming the lessons
    if show is None:
        # importing pyplot settles the backend: Agg when the display can't be reached
        import matplotlib.pyplot  # noqa: F401

        from hfa_marl.envs.render import display_available

        if not display_available():
            raise HFAError(
                "the interactive trainer needs a display and an interactive "
                "matplotlib backend (none found: is DISPLAY set and reachable? is "
                "MPLBACKEND a GUI backend?); train by script instead: drop "
                "--interactive"
            )
        show = True
    lib = load_library(library) if LESSONS[behavior] or library is not None else None
    out = Path(out)
    les = lesson(behavior, lib, seed=seed, log_dir=out / "logs" / "interactive")
    trainer = Trainer.from_lesson(les, out=out, seed=seed, show=show, interval=interval)
    if show:
        print(
            f"training {behavior}: keys are shown in the window; s saves to {out}, "
            "q quits"
        )
        trainer.run()
    else:
        for key in script:
            if trainer.press(key) == "quit":
                break
            trainer.tick()
    if snapshot is not None:
        trainer.snapshot(snapshot)
    if trainer.running:
        trainer.quit()
    s = trainer.session
    where = (
        f"saved to {trainer.saved}"
        if trainer.saved is not None
        else "not saved (s saves)"
    )
    print(
        f"{behavior}: {len(s.examples)} examples, {len(s.corrections)} corrections; "
        f"{where}; log {s.log_path}"
    )
    return 0
