"""Drawing the foraging world: :class:`WorldDrawing` draws it on matplotlib axes (the
one drawing of the world: the RGB frames and the interactive trainer's window both
use it); :class:`Renderer` makes an RGB frame through matplotlib's Agg canvas (no
display needed); :class:`HumanWindow` is a window for ``render_mode="human"`` when a
display exists.

The frame shows the arena and its walls, the station (red disk, "x" at its centre),
food patches shaded by the share of their food left (empty patches as dashed rings),
obstacles (grey), waypoints (blue "+", named), agents (dots, orange when carrying
food) with heading ticks, and a legend with the tick and the food ledger.
"""

from __future__ import annotations

import os
import sys
import warnings
from typing import Any

import numpy as np
from matplotlib.collections import EllipseCollection, LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

__all__ = [
    "ARENA",
    "EMPTY_AGENT",
    "FOOD",
    "LOADED_AGENT",
    "OBSTACLE",
    "STATION",
    "WAYPOINT",
    "HumanWindow",
    "Renderer",
    "WorldDrawing",
    "render_frame",
]

# The colours of the world, for every picture of it (frames, the trainer's window).
FOOD = "#3a9d23"
STATION = "#d62728"
OBSTACLE = "#7f7f7f"
OBSTACLE_EDGE = "#555555"
WAYPOINT = "#1f77b4"
EMPTY_AGENT = "#222222"
LOADED_AGENT = "#ff8c00"
ARENA = "#fbfbf4"


class Renderer:
    """Draws frames of a world onto one reused Agg figure."""

    def __init__(self, size: int = 640, dpi: int = 100) -> None:
        self.size = size
        self.dpi = dpi
        self._fig: Figure | None = None

    def draw(self, world: Any) -> np.ndarray:
        """An (H, W, 3) uint8 frame of ``world`` (a reset :class:`ForagingWorld`)."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        if self._fig is None:
            inches = self.size / self.dpi
            self._fig = Figure(figsize=(inches, inches * 1.12), dpi=self.dpi)
            FigureCanvasAgg(self._fig)
        fig = self._fig
        fig.clear()
        ax = fig.add_axes((0.04, 0.13, 0.92, 0.82))
        WorldDrawing(ax, world)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def close(self) -> None:
        self._fig = None


def render_frame(world: Any, size: int = 640) -> np.ndarray:
    """One frame of ``world`` as an (H, W, 3) uint8 array."""
    return Renderer(size=size).draw(world)


class WorldDrawing:
    """The foraging world drawn on matplotlib axes: the arena and its walls, food
    patches (shaded by the share of their food left, empty ones as dashed rings,
    amounts written in them when there are few), the station, obstacles, waypoints
    (named) and the agents (dots, orange when carrying food, with heading ticks).

    Building it draws ``world`` as it is, with the title (the tick and the food
    ledger) and the legend unless ``title`` / ``legend`` is False;
    :meth:`update` redraws in place what moves (patch shading and amounts, agents,
    title), for a window that follows a running world. :attr:`moving` are the
    artists that change every tick (to blit), :meth:`remove` takes it all off the
    axes (a new world).
    """

    def __init__(
        self, ax: Any, world: Any, *, title: bool = True, legend: bool = True
    ) -> None:
        self.ax = ax
        self.artists: list[Any] = []
        size = world.config.arena_size
        ax.set_xlim(0, size)
        ax.set_ylim(0, size)
        ax.set_aspect("equal")
        ax.set_facecolor(ARENA)
        for side in ax.spines.values():
            side.set_linewidth(2.5)
        ax.tick_params(labelsize=7)
        self._draw_patches(world)
        self._draw_station(world)
        self._draw_obstacles(world)
        self._draw_waypoints(world)
        self._draw_agents(world)
        self._title = title
        if title:
            ax.set_title(_ledger_title(world), fontsize=8)
        if legend:
            self.artists.append(_legend(ax, world))

    # -- the parts ------------------------------------------------------------------

    def _add(self, artist: Any) -> Any:
        self.artists.append(artist)
        return artist

    def _draw_patches(self, world: Any) -> None:
        ax = self.ax
        self.amounts = np.array(world.patch_amounts)
        self._circles, self._labels = [], []
        few_patches = len(self.amounts) <= 24
        for (x, y), amount, share in zip(
            world.patch_centers, self.amounts, _shares(world), strict=True
        ):
            circle = self._add(
                ax.add_patch(
                    Circle((x, y), world.patch_radius, **_patch_style(amount, share))
                )
            )
            self._circles.append(circle)
            if few_patches:
                self._labels.append(
                    self._add(
                        ax.text(
                            x, y, str(int(amount)), ha="center", va="center", fontsize=7
                        )
                    )
                )

    def _draw_station(self, world: Any) -> None:
        sx, sy = world.station
        self._add(
            self.ax.add_patch(
                Circle(
                    (sx, sy),
                    world.station_radius,
                    facecolor=STATION,
                    alpha=0.25,
                    edgecolor=STATION,
                    linewidth=1.5,
                )
            )
        )
        self._add(
            self.ax.plot([sx], [sy], marker="x", color=STATION, markersize=9, mew=2)[0]
        )

    def _draw_obstacles(self, world: Any) -> None:
        for x, y, r in world.obstacles:
            self._add(
                self.ax.add_patch(
                    Circle((x, y), r, facecolor=OBSTACLE, edgecolor=OBSTACLE_EDGE)
                )
            )

    def _draw_waypoints(self, world: Any) -> None:
        for name, (x, y) in zip(world.waypoint_names, world.waypoints, strict=True):
            self._add(
                self.ax.plot(
                    [x], [y], marker="+", color=WAYPOINT, markersize=10, mew=2
                )[0]
            )
            self._add(
                self.ax.annotate(
                    name,
                    (x, y),
                    xytext=(4, 4),
                    textcoords="offset points",
                    fontsize=7,
                    color=WAYPOINT,
                )
            )

    def _draw_agents(self, world: Any) -> None:
        pos = world.positions
        n = len(pos)
        colors = _agent_colors(world)
        radius = float(getattr(world.config, "agent_radius", 0.0))
        if radius > 0:  # bodies: disks of their size, in data units
            self._dots = self._add(
                self.ax.add_collection(
                    EllipseCollection(
                        2 * radius,
                        2 * radius,
                        0.0,
                        units="xy",
                        offsets=pos,
                        offset_transform=self.ax.transData,
                        facecolors=colors,
                        edgecolors="#333333",
                        linewidths=0.3,
                        zorder=3,
                    )
                )
            )
        else:
            dot = float(np.clip(900.0 / np.sqrt(max(n, 1)), 0.5, 30.0))
            self._dots = self._add(
                self.ax.scatter(
                    pos[:, 0], pos[:, 1], s=dot, c=colors, linewidths=0, zorder=3
                )
            )
        self.moving: list[Any] = [self._dots]
        self._ticks: LineCollection | None = None
        if n <= 5000:  # heading ticks; beyond that they are a solid smear
            self._tick = world.config.arena_size * (0.03 if n <= 100 else 0.012)
            self._ticks = self._add(
                self.ax.add_collection(
                    LineCollection(
                        _heading_segments(world, self._tick),
                        colors=colors,
                        linewidths=1.0,
                        zorder=3,
                    )
                )
            )
            self.moving.append(self._ticks)

    # -- following the world --------------------------------------------------------

    def update(self, world: Any) -> bool:
        """Redraw what moved since the last draw; returns whether the patches
        changed (their shading is not among the :attr:`moving` artists)."""
        amounts = world.patch_amounts
        changed = not np.array_equal(amounts, self.amounts)
        if changed:
            self.amounts = np.array(amounts)
            for circle, amount, share in zip(
                self._circles, self.amounts, _shares(world), strict=True
            ):
                circle.update(_patch_style(amount, share))
            for label, amount in zip(self._labels, self.amounts, strict=False):
                label.set_text(str(int(amount)))
        colors = _agent_colors(world)
        self._dots.set_offsets(world.positions)
        self._dots.set_facecolor(colors)
        if self._ticks is not None:
            self._ticks.set_segments(_heading_segments(world, self._tick))
            self._ticks.set_color(colors)
        if self._title:
            self.ax.set_title(_ledger_title(world), fontsize=8)
        return changed

    def remove(self) -> None:
        """Take the drawing off its axes."""
        for artist in self.artists:
            artist.remove()
        self.artists = []


def _shares(world: Any) -> np.ndarray:
    """The share of each patch's food left."""
    full = np.maximum(world.initial_patch_amounts, 1)
    return np.asarray(world.patch_amounts, dtype=np.float64) / full


def _patch_style(amount: float, share: float) -> dict[str, Any]:
    if amount > 0:
        return {
            "facecolor": FOOD,
            "alpha": 0.15 + 0.75 * min(float(share), 1.0),
            "edgecolor": "none",
            "linestyle": "-",
            "linewidth": None,
        }
    return {
        "facecolor": "none",
        "alpha": None,
        "edgecolor": FOOD,
        "linestyle": "--",
        "linewidth": 1,
    }


def _agent_colors(world: Any) -> np.ndarray:
    loaded = world.stored > 0
    return np.where(loaded[:, None], _rgb(LOADED_AGENT), _rgb(EMPTY_AGENT))


def _heading_segments(world: Any, length: float) -> np.ndarray:
    pos, h = world.positions, world.headings
    ends = pos + length * np.stack([np.cos(h), np.sin(h)], axis=1)
    return np.stack([pos, ends], axis=1)


def _ledger_title(world: Any) -> str:
    ledger = world.food_ledger()
    return (
        f"foraging_v0   t={world.t}   in patches {ledger['in_patches']}   "
        f"carried {ledger['carried']}   deposited {ledger['deposited']}"
    )


def _legend(ax: Any, world: Any) -> Any:
    handles = [
        Patch(facecolor=STATION, alpha=0.4, edgecolor=STATION, label="station"),
        Patch(facecolor=FOOD, alpha=0.7, label="food (shade = share left)"),
        Line2D(
            [],
            [],
            marker="o",
            color="none",
            markerfacecolor=EMPTY_AGENT,
            markeredgecolor="none",
            label="agent (tick = heading)",
        ),
        Line2D(
            [],
            [],
            marker="o",
            color="none",
            markerfacecolor=LOADED_AGENT,
            markeredgecolor="none",
            label="agent carrying food",
        ),
    ]
    if len(world.obstacles):
        handles.append(Patch(facecolor=OBSTACLE, label="obstacle"))
    if len(world.waypoint_names):
        handles.append(
            Line2D(
                [],
                [],
                marker="+",
                color="none",
                markeredgecolor=WAYPOINT,
                mew=2,
                label="waypoint",
            )
        )
    return ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.05),
        ncol=3,
        fontsize=7,
        frameon=False,
    )


def _rgb(color: str) -> np.ndarray:
    from matplotlib.colors import to_rgb

    return np.array(to_rgb(color))


_warned_no_display = False


def display_available() -> bool:
    """True when a window can be shown: a display exists and matplotlib's backend is
    interactive."""
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        return False
    try:
        import matplotlib
        from matplotlib.backends import BackendFilter, backend_registry

        backend = matplotlib.get_backend().lower()
        return backend in backend_registry.list_builtin(BackendFilter.INTERACTIVE)
    except Exception:  # an unusual matplotlib setup: do not risk opening a window
        return False


class HumanWindow:
    """A pyplot window that shows frames at ``fps``; a no-op (with one warning per
    process) when no display is available."""

    def __init__(self, title: str, fps: int) -> None:
        global _warned_no_display
        self.title = title
        self.fps = fps
        self.available = display_available()
        self._fig: Any = None
        self._image: Any = None
        if not self.available and not _warned_no_display:
            _warned_no_display = True
            warnings.warn(
                "foraging_v0: render_mode='human' needs a display and an interactive "
                "matplotlib backend; none found, so nothing is shown. Use "
                "render_mode='rgb_array' for frames.",
                RuntimeWarning,
                stacklevel=3,
            )

    def show(self, frame: np.ndarray) -> None:
        if not self.available:
            return
        import matplotlib.pyplot as plt

        if self._fig is None or not plt.fignum_exists(self._fig.number):
            self._fig = plt.figure(self.title)
            self._fig.add_axes((0, 0, 1, 1)).set_axis_off()
            self._image = self._fig.axes[0].imshow(frame)
        else:
            self._image.set_data(frame)
        plt.pause(1.0 / self.fps)

    def close(self) -> None:
        if self._fig is not None:
            import matplotlib.pyplot as plt

            plt.close(self._fig)
            self._fig = None
