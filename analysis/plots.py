"""Offscreen plots: yield curves, sample efficiency, world snapshots and heat maps,
HFA state diagrams, decision trees and animated runs.

Every function takes data (records, a world, an HFA) and an optional ``ax``, draws
on a :class:`matplotlib.figure.Figure` with the Agg canvas, and returns the Figure;
nothing here imports pyplot, opens a window or calls ``show()`` (scikit-learn's
``plot_tree(ax=...)`` is the pattern). Save with ``fig.savefig(path)``.
"""

from __future__ import annotations

import math
import sys
import textwrap
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection
from matplotlib.figure import Figure
from matplotlib.lines import Line2D
from matplotlib.patches import Circle, FancyArrowPatch, FancyBboxPatch

from hfa_marl.display import TreeNode, hierarchy, transition_edges, tree_outline
from hfa_marl.model import DONE_BEHAVIOR, HFA, START

__all__ = [
    "RunRecord",
    "animate_run",
    "new_figure",
    "plot_heatmap",
    "plot_hfa",
    "plot_sample_efficiency",
    "plot_snapshot",
    "plot_tree",
    "plot_yield",
    "record_run",
]

_COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b",
           "#e377c2", "#7f7f7f", "#bcbd22", "#17becf")
_FOOD, _STATION, _OBSTACLE = "#3a9d23", "#d62728", "#7f7f7f"
_AGENT, _LOADED = "#222222", "#ff8c00"


def new_figure(figsize: tuple[float, float] = (6.4, 4.8), dpi: int = 100) -> Figure:
    """A Figure on the Agg canvas, outside pyplot's global state."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _axes(ax: Axes | None, figsize: tuple[float, float] = (6.4, 4.8)
          ) -> tuple[Figure, Axes]:
    if ax is not None:
        return ax.get_figure(), ax  # type: ignore[return-value]
    fig = new_figure(figsize)
    return fig, fig.add_subplot()


def _groups(records: Iterable[Mapping[str, Any]], by: str, x: str, y: str
            ) -> dict[Any, dict[Any, list[float]]]:
    out: dict[Any, dict[Any, list[float]]] = {}
    for r in records:
        for key in (by, x, y):
            if key not in r:
                raise ValueError(f"records have no {key!r} field; fields: {list(r)}")
        v, key, xv = r[y], r[by], r[x]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise ValueError(f"record {r!r:.80}: {y!r} must be a number, got {v!r}")
        if not isinstance(key, str | int | float) or not isinstance(xv, int | float):
            raise ValueError(f"record {r!r:.80}: {by!r} and {x!r} must be plain values")
        out.setdefault(key, {}).setdefault(xv, []).append(float(v))
    if not out:
        raise ValueError("no records to plot")
    return out


def _spread_plot(ax: Axes, groups: dict[Any, dict[Any, list[float]]], *, band: bool
                 ) -> None:
    """Per group: every record as a faint dot, the mean as a line, and the spread over
    seeds as error bars (or a band)."""
    for k, (name, by_x) in enumerate(groups.items()):
        color = _COLORS[k % len(_COLORS)]
        xs = sorted(by_x)
        means = np.array([np.mean(by_x[v]) for v in xs])
        stds = np.array([np.std(by_x[v], ddof=1) if len(by_x[v]) > 1 else 0.0
                         for v in xs])
        px = [v for v in xs for _ in by_x[v]]
        py = [y for v in xs for y in by_x[v]]
        ax.scatter(px, py, s=14, color=color, alpha=0.35, linewidths=0,
                   label=f"_{name} (episodes)")
        ax.plot(xs, means, marker="o", color=color, label=str(name))
        if band:
            ax.fill_between(xs, means - stds, means + stds, color=color, alpha=0.15,
                            linewidth=0)
        else:
            ax.errorbar(xs, means, yerr=stds, fmt="none", ecolor=color, capsize=3,
                        label=f"_{name} (spread)")


def plot_yield(
    records: Iterable[Mapping[str, Any]],
    ax: Axes | None = None,
    *,
    value: str = "yield",
    by: str = "behavior",
    x: str = "n_agents",
) -> Figure:
    """Yield against agent count, one line per behavior (the mean over seeds), with
    the spread over seeds (standard deviation) and every episode as a dot."""
    fig, ax = _axes(ax)
    groups = _groups(records, by, x, value)
    _spread_plot(ax, groups, band=False)
    xs = sorted({v for g in groups.values() for v in g})
    if len(xs) > 1 and min(xs) > 0 and max(xs) / min(xs) >= 10:
        ax.set_xscale("log")
    ax.set_xticks(xs)
    ax.set_xticklabels([str(v) for v in xs])
    ax.set_xlabel("agents" if x == "n_agents" else x)
    ax.set_ylabel({"yield": "food deposited (yield)",
                   "yield_per_agent": "yield per agent"}.get(value, value))
    seeds = max(len(v) for g in groups.values() for v in g.values())
    ax.set_title(f"{value.replace('_', ' ')} over {seeds} seed(s): mean ± s.d.")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


def plot_sample_efficiency(
    records: Iterable[Mapping[str, Any]],
    ax: Axes | None = None,
    *,
    x: str = "examples",
    y: str = "relative_yield",
    by: str = "method",
) -> Figure:
    """Sample-efficiency curves: performance (``y``, e.g. yield relative to the
    hand-coded forager) against training effort (``x``: examples or episodes), one
    curve per ``method`` (the hierarchy against flat baselines), mean with a ±s.d.
    band over repeats."""
    fig, ax = _axes(ax)
    groups = _groups(records, by, x, y)
    _spread_plot(ax, groups, band=True)
    xs = sorted({v for g in groups.values() for v in g})
    if len(xs) > 2 and min(xs) > 0 and max(xs) / min(xs) >= 20:
        ax.set_xscale("log")
    ax.set_xlabel(x.replace("_", " "))
    ax.set_ylabel(y.replace("_", " "))
    if y.startswith("relative"):
        ax.axhline(1.0, color="#888888", linestyle=":", linewidth=1)
    ax.set_title("sample efficiency")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return fig


# ------------------------------------------------------------------ the world


@dataclass
class RunRecord:
    """What :func:`record_run` saw: positions over time and frames, if asked."""

    positions: np.ndarray  # (T + 1, n, 2): at reset, then after every tick
    rewards: np.ndarray  # (T,) food deposited at each tick, all agents
    arena_size: float
    frames: list[np.ndarray] = field(default_factory=list)

    @property
    def total_yield(self) -> float:
        return float(self.rewards.sum())


def _actor(policy: Any) -> Callable[[np.ndarray], np.ndarray]:
    for name in ("act_array", "act"):
        fn = getattr(policy, name, None)
        if callable(fn):
            return fn
    if callable(policy):
        return policy
    raise TypeError(
        f"policy must be a Group, an object with act(obs), or a callable; "
        f"got {type(policy).__name__}"
    )


def record_run(
    world: Any,
    policy: Any,
    ticks: int,
    *,
    seed: int | None = 0,
    frame_every: int = 0,
    frame_size: int = 360,
    progress: bool = False,
    track: bool = True,
) -> RunRecord:
    """Run ``policy`` on the batched ``world`` for ``ticks`` and keep every agent's
    positions (for trails and heat maps) and, every ``frame_every`` ticks, a rendered
    frame (for :func:`animate_run`).

    With ``seed`` (not None) the world is reset with it and so is the policy: a
    :class:`~hfa_marl.Group` by ``reset(seed)``, a scripted policy by
    ``reset(n_agents)``; with None the run continues from the world's current state.
    ``policy`` is a Group (``act_array``), an object with ``act(obs)`` or a callable.
    ``progress`` shows a tqdm bar on stderr. ``track=False`` keeps only the last
    positions (for runs too large to keep ``(T + 1) x n`` of them).
    """
    act = _actor(policy)
    if seed is not None:
        obs = world.reset(seed)
        reset = getattr(policy, "reset", None)
        if callable(reset):
            if hasattr(policy, "act_array"):
                reset(seed)
            else:
                reset(world.n_agents)
    else:
        obs = world.observe()
    renderer = None
    if frame_every:
        from hfa_marl.envs.render import Renderer

        renderer = Renderer(size=frame_size)
    n = world.n_agents
    pos = np.empty((ticks + 1 if track else 1, n, 2), dtype=np.float32)
    rewards = np.zeros(ticks, dtype=np.float64)
    pos[0] = world.positions
    frames = []
    if renderer is not None:
        frames.append(renderer.draw(world))
    from tqdm.auto import tqdm

    for t in tqdm(range(ticks), desc="run", unit="tick", file=sys.stderr,
                  disable=not progress, leave=False, mininterval=0.5):
        obs, r, _, _ = world.step(act(obs))
        rewards[t] = float(np.sum(r))
        pos[t + 1 if track else 0] = world.positions
        if renderer is not None and (t + 1) % frame_every == 0:
            frames.append(renderer.draw(world))
    if renderer is not None:
        renderer.close()
    return RunRecord(pos, rewards, float(world.config.arena_size), frames)


def plot_snapshot(
    world: Any,
    trails: np.ndarray | RunRecord | None = None,
    ax: Axes | None = None,
    *,
    max_trails: int = 60,
    trail_length: int | None = 200,
    title: str | None = None,
) -> Figure:
    """The world now: station, food patches (shaded by what is left), obstacles,
    waypoints, agents (orange when carrying food) and, given positions over time
    ``(T, n, 2)`` or a :class:`RunRecord`, the last ``trail_length`` steps of up to
    ``max_trails`` agents' trails."""
    fig, ax = _axes(ax, (6.0, 6.0))
    size = float(world.config.arena_size)
    ax.set_xlim(0, size)
    ax.set_ylim(0, size)
    ax.set_aspect("equal")
    ax.set_facecolor("#fbfbf4")
    full = np.maximum(world.initial_patch_amounts, 1)
    for (x, y), amount, top in zip(world.patch_centers, world.patch_amounts, full,
                                   strict=True):
        share = min(float(amount) / float(top), 1.0)
        if amount > 0:
            ax.add_patch(Circle((x, y), world.patch_radius, facecolor=_FOOD,
                                alpha=0.15 + 0.75 * share, edgecolor="none"))
        else:
            ax.add_patch(Circle((x, y), world.patch_radius, facecolor="none",
                                edgecolor=_FOOD, linestyle="--", linewidth=1))
    sx, sy = world.station
    ax.add_patch(Circle((sx, sy), world.station_radius, facecolor=_STATION, alpha=0.25,
                        edgecolor=_STATION, linewidth=1.5))
    for x, y, r in world.obstacles:
        ax.add_patch(Circle((x, y), r, facecolor=_OBSTACLE, edgecolor="#555555"))
    for name, (x, y) in zip(world.waypoint_names, world.waypoints, strict=True):
        ax.plot([x], [y], marker="+", color="#1f77b4", markersize=9, mew=2)
        ax.annotate(name, (x, y), xytext=(4, 4), textcoords="offset points", fontsize=7)
    if trails is not None:
        path = trails.positions if isinstance(trails, RunRecord) else np.asarray(trails)
        if path.ndim != 3 or path.shape[2] != 2:
            raise ValueError(f"trails must have shape (T, n, 2); got {path.shape}")
        if trail_length is not None:
            path = path[-trail_length:]
        who = np.linspace(0, path.shape[1] - 1, min(max_trails, path.shape[1]))
        segs = [path[:, int(i), :] for i in np.unique(who.astype(int))]
        ax.add_collection(LineCollection(segs, colors="#4466aa", linewidths=0.7,
                                         alpha=0.45, label="trails"))
    pos = world.positions
    loaded = world.stored > 0
    dot = float(np.clip(900.0 / np.sqrt(max(len(pos), 1)), 1.0, 30.0))
    ax.scatter(pos[:, 0], pos[:, 1], s=dot, c=np.where(loaded, _LOADED, _AGENT),
               linewidths=0, zorder=3)
    ledger = world.food_ledger()
    ax.set_title(title or (
        f"t={world.t}: {len(pos)} agents, deposited {ledger['deposited']}, "
        f"carried {ledger['carried']}, left {ledger['in_patches']}"), fontsize=9)
    ax.legend(handles=[
        Line2D([], [], marker="o", color="none", markerfacecolor=_AGENT, label="agent"),
        Line2D([], [], marker="o", color="none", markerfacecolor=_LOADED,
               label="agent carrying food"),
        Line2D([], [], color=_STATION, marker="o", alpha=0.5, linestyle="none",
               label="station"),
        Line2D([], [], color=_FOOD, marker="o", linestyle="none", label="food"),
    ], fontsize=7, loc="upper right", framealpha=0.8)
    return fig


def plot_heatmap(
    visits: np.ndarray | RunRecord,
    arena_size: float | None = None,
    ax: Axes | None = None,
    *,
    bins: int = 50,
) -> Figure:
    """Where agents spent their time: ``visits`` is positions over time
    ``(T, n, 2)``, points ``(m, 2)``, a :class:`RunRecord`, or a ready grid of
    counts ``(bins_y, bins_x)``. Colour is log(1 + visits)."""
    if isinstance(visits, RunRecord):
        arena_size = arena_size or visits.arena_size
        visits = visits.positions
    v = np.asarray(visits, dtype=np.float64)
    if arena_size is None:
        raise ValueError("plot_heatmap needs arena_size (or a RunRecord)")
    if v.ndim == 3 and v.shape[2] == 2:
        v = v.reshape(-1, 2)
    if v.ndim == 2 and v.shape[1] == 2 and not (v.shape[0] == v.shape[1] == 2):
        edges = np.linspace(0.0, float(arena_size), bins + 1)
        grid, _, _ = np.histogram2d(v[:, 1], v[:, 0], bins=[edges, edges])
    elif v.ndim == 2:
        grid = v
    else:
        raise ValueError(
            f"visits must be (T, n, 2) positions, (m, 2) points or a 2-D grid; "
            f"got shape {v.shape}"
        )
    fig, ax = _axes(ax, (6.4, 5.4))
    im = ax.imshow(np.log1p(grid), origin="lower", cmap="magma",
                   extent=(0, arena_size, 0, arena_size), interpolation="nearest")
    fig.colorbar(im, ax=ax, label="log(1 + visits)")
    ax.set_title(f"visits ({int(grid.sum())} agent-ticks)", fontsize=9)
    ax.set_aspect("equal")
    return fig


# -------------------------------------------------------------- state diagrams


def _wrap(text: str, width: int) -> str:
    return "\n".join(textwrap.wrap(text, width, break_long_words=False)) or text


def _layout(h: HFA) -> dict[str, tuple[float, float]]:
    """States on a circle: start on the left, the rest clockwise, done last."""
    names = list(h.state_names)
    done = [s.name for s in h.states if s.behavior == DONE_BEHAVIOR]
    ordered = [START] + [n for n in names if n not in (START, *done)] + done
    k = len(ordered)
    out = {}
    for i, n in enumerate(ordered):
        a = math.pi - 2 * math.pi * i / k
        out[n] = (math.cos(a), math.sin(a))
    return out


def _clip(x0: float, y0: float, x1: float, y1: float, half: tuple[float, float]
          ) -> tuple[float, float]:
    """The point where the ray from (x0, y0) toward (x1, y1) leaves a box of
    half-sizes ``half`` centred on (x0, y0)."""
    dx, dy = x1 - x0, y1 - y0
    d = math.hypot(dx, dy) or 1.0
    ux, uy = dx / d, dy / d
    a, b = half
    t = min(a / abs(ux) if ux else math.inf, b / abs(uy) if uy else math.inf)
    return x0 + ux * (t + 0.02), y0 + uy * (t + 0.02)


def _draw_hfa(ax: Axes, h: HFA, colors: Mapping[str, str], *, self_loops: bool,
              label_width: int, fontsize: float, title_color: str = "black",
              inline: int = 28) -> int:
    """One HFA's states and edges on ``ax``; returns the number of arrows drawn."""
    pos = _layout(h)
    ax.set_xlim(-1.5, 1.5)
    ax.set_ylim(-1.4, 1.4)
    ax.set_aspect("equal")
    ax.set_axis_off()
    params = f"({', '.join(h.parameters)})" if h.parameters else ""
    ax.set_title(f"{h.name}{params}", color=title_color, fontsize=fontsize + 3,
                 fontweight="bold")
    char = 0.03 * fontsize / 8  # data units per character at this font size
    half: dict[str, tuple[float, float]] = {}
    for s in h.states:
        x, y = pos[s.name]
        if s.name == START or s.behavior == DONE_BEHAVIOR:
            r = max(0.13, char * len(s.name) / 2 + 0.04)
            ax.add_patch(Circle((x, y), r, facecolor="white", edgecolor="black",
                                linewidth=1.2, zorder=3))
            if s.behavior == DONE_BEHAVIOR:
                ax.add_patch(Circle((x, y), r - 0.03, facecolor="none",
                                    edgecolor="black", linewidth=1.0, zorder=3))
            text = s.name
            half[s.name] = (r, r)
        else:
            child = s.behavior.name if isinstance(s.behavior, HFA) else None
            text = s.name if s.name == s.label() else f"{s.name}\n{s.label()}"
            if child is not None:
                text += " ▸"
            lines = text.split("\n")
            a = char * max(len(t) for t in lines) / 2 + 0.05
            b = 0.045 * len(lines) * fontsize / 8 + 0.04
            face = colors.get(child, "#dde8f6") if child else "#f2f2f2"
            ax.add_patch(FancyBboxPatch(
                (x - a, y - b), 2 * a, 2 * b, boxstyle="round,pad=0.02",
                facecolor=face, edgecolor="black", linewidth=2.0 if child else 1.0,
                zorder=3))
            half[s.name] = (a + 0.02, b + 0.02)
        ax.text(x, y, text, ha="center", va="center", fontsize=fontsize, zorder=4)
    notes: list[str] = []
    merged: dict[tuple[str, str], list[str]] = {}
    for e in transition_edges(h, self_loops=self_loops):
        merged.setdefault((e.source, e.target), []).append(e.label)
    for (src, dst), labels in merged.items():
        (x0, y0), (x1, y1) = pos[src], pos[dst]
        if src == dst:
            a, b = half[src]
            arrow = FancyArrowPatch((x0 - a / 2, y0 + b), (x0 + a / 2, y0 + b),
                                    connectionstyle="arc3,rad=-1.4", arrowstyle="-|>",
                                    mutation_scale=10, color="#444444", zorder=2,
                                    gid=f"edge:{src}->{dst}")
            lx, ly = x0, y0 + b + 0.22
        else:
            rad = 0.22
            p0 = _clip(x0, y0, x1, y1, half[src])
            p1 = _clip(x1, y1, x0, y0, half[dst])
            arrow = FancyArrowPatch(p0, p1, connectionstyle=f"arc3,rad={rad}",
                                    arrowstyle="-|>", mutation_scale=12, shrinkA=0,
                                    shrinkB=0, color="#444444", zorder=5,
                                    gid=f"edge:{src}->{dst}")
            # a point of the quadratic Bezier that matplotlib's arc3 draws, a little
            # nearer the source so the labels of A->B and B->A do not meet
            (ax0, ay0), (ax1, ay1) = p0, p1
            cx = (ax0 + ax1) / 2 + rad * (ay1 - ay0)
            cy = (ay0 + ay1) / 2 - rad * (ax1 - ax0)
            t = 0.42
            lx = (1 - t) ** 2 * ax0 + 2 * t * (1 - t) * cx + t * t * ax1
            ly = (1 - t) ** 2 * ay0 + 2 * t * (1 - t) * cy + t * t * ay1
        ax.add_patch(arrow)
        label = "\nor ".join(labels)
        if label == "always":
            continue
        if len(label) <= inline:
            ax.text(lx, ly, label, ha="center", va="center", fontsize=fontsize - 1.5,
                    color="#223355", zorder=6, gid=f"label:{src}->{dst}",
                    bbox={"boxstyle": "round,pad=0.15", "facecolor": "white",
                          "edgecolor": "none", "alpha": 0.85})
            continue
        notes.append(f"({len(notes) + 1}) {src} → {dst}: " + " or ".join(labels))
        ax.text(lx, ly, str(len(notes)), ha="center", va="center",
                fontsize=fontsize - 1.5, color="white", fontweight="bold", zorder=6,
                gid=f"label:{src}->{dst}",
                bbox={"boxstyle": "circle,pad=0.2", "facecolor": "#223355",
                      "edgecolor": "none"})
    if notes:  # long conditions: numbered on the arrows, written out underneath
        body = "\n".join(textwrap.fill(n, label_width * 3, subsequent_indent="      ")
                         for n in notes)
        n_lines = body.count("\n") + 1
        bottom = -1.45 - n_lines * 0.075 * fontsize / 8
        ax.set_ylim(bottom, 1.4)
        ax.text(-1.5, -1.4, body, ha="left", va="top", fontsize=fontsize - 1.5,
                color="#223355", gid="notes", family="DejaVu Sans")
    return len(merged)


def plot_hfa(
    hfa: HFA,
    ax: Axes | None = None,
    *,
    children: bool = True,
    self_loops: bool = False,
    label_width: int = 30,
    fontsize: float = 9.0,
) -> Figure:
    """The state diagram of an HFA: states on a circle (start on the left), arrows
    labelled with the conditions that trigger them (read off the trees; unlabelled
    arrows are unconditional), self-loops ("stay") left out unless ``self_loops``.

    With ``children`` and no ``ax``, every distinct child HFA gets its own diagram
    beside the root, linked by colour: a state that runs a child (marked ▸) is filled
    with a pale shade of the colour the child's title is written in. With an ``ax``
    only ``hfa`` itself is drawn.
    """
    if ax is not None:
        _draw_hfa(ax, hfa, {}, self_loops=self_loops, label_width=label_width,
                  fontsize=fontsize)
        return ax.get_figure()  # type: ignore[return-value]
    levels = hierarchy(hfa) if children else [hfa]
    colors = {h.name: _COLORS[(i - 1) % len(_COLORS)] for i, h in enumerate(levels)
              if i > 0}
    pale = {k: _pale(v) for k, v in colors.items()}
    cols = 1 if len(levels) == 1 else 2
    rows = math.ceil(len(levels) / cols)
    fig = new_figure((7.0 * cols, 6.6 * rows))
    for i, h in enumerate(levels):
        _draw_hfa(fig.add_subplot(rows, cols, i + 1), h, pale, self_loops=self_loops,
                  label_width=label_width, fontsize=fontsize,
                  title_color=colors.get(h.name, "black"))
    return fig


def _pale(color: str) -> str:
    from matplotlib.colors import to_hex, to_rgb

    r, g, b = to_rgb(color)
    return to_hex((0.55 + 0.45 * r, 0.55 + 0.45 * g, 0.55 + 0.45 * b))


# --------------------------------------------------------------- decision trees


def _tree_positions(root: TreeNode) -> tuple[list[tuple[TreeNode, float, int]], int]:
    """(node, x, depth) in preorder; leaves on consecutive x, parents centred."""
    out: list[tuple[TreeNode, float, int]] = []
    counter = [0]

    def place(node: TreeNode, depth: int) -> float:
        slot = len(out)
        out.append((node, 0.0, depth))
        if node.is_leaf:
            x = float(counter[0])
            counter[0] += 1
        else:
            assert node.yes is not None and node.no is not None
            x = (place(node.yes, depth + 1) + place(node.no, depth + 1)) / 2
        out[slot] = (node, x, depth)
        return x

    place(root, 0)
    return out, counter[0]


def plot_tree(
    tree: Any,
    feature_names: Sequence[str] | None = None,
    ax: Axes | None = None,
    *,
    class_names: Sequence[str] | None = None,
    title: str | None = None,
    fontsize: float = 8.0,
) -> Figure:
    """One decision tree: each test in a box (the ``yes`` branch on the left), each
    leaf with the state it answers and its training counts, coloured by state."""
    root = tree_outline(tree, feature_names, class_names)
    nodes, n_leaves = _tree_positions(root)
    depth = max(d for _, _, d in nodes)
    fig, ax = _axes(ax, (max(4.0, 1.9 * n_leaves), max(2.5, 1.3 * (depth + 1))))
    ax.set_axis_off()
    ax.set_xlim(-0.7, n_leaves - 0.3)
    ax.set_ylim(-depth - 0.6, 0.6)
    classes = [str(c) for c in (tree.classes_ if class_names is None else class_names)]
    color = {c: _pale(_COLORS[k % len(_COLORS)]) for k, c in enumerate(classes)}
    where = {id(node): (x, -d) for node, x, d in nodes}
    for node, x, d in nodes:
        if node.is_leaf:
            shown = ", ".join(f"{classes[k]} {c:g}"
                              for k, c in enumerate(node.counts) if c)
            text = f"→ {node.label}\n{_wrap(shown, 22)}"
            face = color.get(node.label, "#eeeeee")
        else:
            text = _wrap(node.test or "", 24)
            face = "#ffffff"
            for child, word in ((node.yes, "yes"), (node.no, "no")):
                cx, cy = where[id(child)]
                ax.annotate("", xy=(cx, cy + 0.18), xytext=(x, -d - 0.18),
                            arrowprops={"arrowstyle": "-|>", "color": "#555555"})
                ax.text((x + cx) / 2, (-d + cy) / 2, word, fontsize=fontsize - 1,
                        ha="center", va="center", color="#555555",
                        bbox={"facecolor": "white", "edgecolor": "none", "pad": 0.5})
        ax.text(x, -d, text, ha="center", va="center", fontsize=fontsize,
                bbox={"boxstyle": "round,pad=0.3", "facecolor": face,
                      "edgecolor": "#333333"}, gid="tree-leaf" if node.is_leaf
                else "tree-test")
    if title:
        ax.set_title(title)
    return fig


# --------------------------------------------------------------------- GIFs


def animate_run(
    frames: Sequence[np.ndarray] | RunRecord,
    path: str | Path,
    fps: int = 10,
    *,
    dpi: int = 72,
) -> Path:
    """Write frames (``(H, W, 3)`` uint8 arrays, or a :class:`RunRecord` with frames)
    as an animated GIF with matplotlib's Pillow writer; returns the path."""
    from matplotlib.animation import PillowWriter

    seq = frames.frames if isinstance(frames, RunRecord) else list(frames)
    if not seq:
        raise ValueError("animate_run needs at least one frame (record_run with "
                         "frame_every > 0)")
    h, w = seq[0].shape[:2]
    fig = Figure(figsize=(w / dpi, h / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    ax = fig.add_axes((0, 0, 1, 1))
    ax.set_axis_off()
    image = ax.imshow(seq[0], interpolation="nearest")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer = PillowWriter(fps=fps)
    with writer.saving(fig, str(path), dpi):
        for frame in seq:
            image.set_data(frame)
            writer.grab_frame()
    return path
