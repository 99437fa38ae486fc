"""Drawing the foraging world: an RGB frame through matplotlib's Agg canvas (no display
needed), and a window for ``render_mode="human"`` when a display exists.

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
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, Patch

__all__ = ["HumanWindow", "Renderer", "render_frame"]

_FOOD = "#3a9d23"
_STATION = "#d62728"
_OBSTACLE = "#7f7f7f"
_WAYPOINT = "#1f77b4"
_EMPTY_AGENT = "#222222"
_LOADED_AGENT = "#ff8c00"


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
        _draw_world(ax, world)
        fig.canvas.draw()
        buf = np.asarray(fig.canvas.buffer_rgba())
        return np.ascontiguousarray(buf[..., :3])

    def close(self) -> None:
        self._fig = None


def render_frame(world: Any, size: int = 640) -> np.ndarray:
    """One frame of ``world`` as an (H, W, 3) uint8 array."""
    return Renderer(size=size).draw(world)


def _draw_world(ax: Any, world: Any) -> None:
    size = world.config.arena_size
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_aspect("equal")
    ax.set_facecolor("#fbfbf4")
    for side in ax.spines.values():
        side.set_linewidth(2.5)
    ax.tick_params(labelsize=7)
    amounts = world.patch_amounts
    full = np.maximum(world.initial_patch_amounts, 1)
    few_patches = len(amounts) <= 24
    for (x, y), amount, top in zip(world.patch_centers, amounts, full, strict=True):
        share = float(amount) / float(top)
        if amount > 0:
            ax.add_patch(
                Circle(
                    (x, y),
                    world.patch_radius,
                    facecolor=_FOOD,
                    alpha=0.15 + 0.75 * min(share, 1.0),
                    edgecolor="none",
                )
            )
        else:
            ax.add_patch(
                Circle(
                    (x, y),
                    world.patch_radius,
                    facecolor="none",
                    edgecolor=_FOOD,
                    linestyle="--",
                    linewidth=1,
                )
            )
        if few_patches:
            ax.text(x, y, str(int(amount)), ha="center", va="center", fontsize=7)
    sx, sy = world.station
    ax.add_patch(
        Circle(
            (sx, sy),
            world.station_radius,
            facecolor=_STATION,
            alpha=0.25,
            edgecolor=_STATION,
            linewidth=1.5,
        )
    )
    ax.plot([sx], [sy], marker="x", color=_STATION, markersize=9, mew=2)
    for x, y, r in world.obstacles:
        ax.add_patch(Circle((x, y), r, facecolor=_OBSTACLE, edgecolor="#555555"))
    for name, (x, y) in zip(world.waypoint_names, world.waypoints, strict=True):
        ax.plot([x], [y], marker="+", color=_WAYPOINT, markersize=10, mew=2)
        ax.annotate(
            name,
            (x, y),
            xytext=(4, 4),
            textcoords="offset points",
            fontsize=7,
            color=_WAYPOINT,
        )
    pos = world.positions
    n = len(pos)
    loaded = world.stored > 0
    colors = np.where(loaded[:, None], _rgb(_LOADED_AGENT), _rgb(_EMPTY_AGENT))
    dot = float(np.clip(900.0 / np.sqrt(max(n, 1)), 0.5, 30.0))
    ax.scatter(pos[:, 0], pos[:, 1], s=dot, c=colors, linewidths=0, zorder=3)
    if n <= 5000:  # heading ticks; beyond that they are a solid smear
        tick = size * (0.03 if n <= 100 else 0.012)
        h = world.headings
        ends = pos + tick * np.stack([np.cos(h), np.sin(h)], axis=1)
        ax.add_collection(
            LineCollection(
                np.stack([pos, ends], axis=1), colors=colors, linewidths=1.0, zorder=3
            )
        )
    ledger = world.food_ledger()
    ax.set_title(
        f"foraging_v0   t={world.t}   in patches {ledger['in_patches']}   "
        f"carried {ledger['carried']}   deposited {ledger['deposited']}",
        fontsize=8,
    )
    handles = [
        Patch(facecolor=_STATION, alpha=0.4, edgecolor=_STATION, label="station"),
        Patch(facecolor=_FOOD, alpha=0.7, label="food (shade = share left)"),
        Line2D(
            [],
            [],
            marker="o",
            color="none",
            markerfacecolor=_EMPTY_AGENT,
            markeredgecolor="none",
            label="agent (tick = heading)",
        ),
        Line2D(
            [],
            [],
            marker="o",
            color="none",
            markerfacecolor=_LOADED_AGENT,
            markeredgecolor="none",
            label="agent carrying food",
        ),
    ]
    if len(world.obstacles):
        handles.append(Patch(facecolor=_OBSTACLE, label="obstacle"))
    if len(world.waypoint_names):
        handles.append(
            Line2D(
                [],
                [],
                marker="+",
                color="none",
                markeredgecolor=_WAYPOINT,
                mew=2,
                label="waypoint",
            )
        )
    ax.legend(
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
