"""A uniform neighbour grid over the arena: who is near whom.

:class:`Grid` bins points into square cells at least as wide as the radius asked
for (a stable counting sort by cell), so every point within that radius of a point
lies in the 3 x 3 block of cells around it, and each such block is three
contiguous runs of the sorted points. The world uses it for collisions between
bodies (:func:`close_pairs`, :mod:`hfa_marl.envs.world`), the nearest other agent
(:func:`nearest`) and the crowd columns (:func:`senses`, :func:`crowd`).

The loops are compiled with numba (:mod:`hfa_marl.envs._grid_kernels`): a pair
pass is a loop over candidates with a test per pair, which numpy can only do as
~30 whole-array passes over index arrays it first has to build (the previous
version of this module did exactly that: ~70 ms a step for the crowd senses of
100,000 agents, ~20 ms for their bodies; compiled, ~11 and ~5 ms, with the same
bits; now ~7 ms for the senses with the world's five agent columns
(:func:`agent_columns`) and ~4.5 ms for the bodies, binning included). The
kernels module is imported the first time a grid is built; numba itself is
loaded by every world anyway (its step and observation are compiled too,
:mod:`hfa_marl.envs._world_kernels`).

Crowding costs time, never memory: a jam of k points in one cell is k**2 / 2
distance checks in a loop (no candidate arrays), and bodies bound the density.
"""

from __future__ import annotations

import math
from types import ModuleType

import numpy as np

#: Most cells a grid may have, per binned point (and at least 64).
CELLS_PER_POINT = 4

_kernels: ModuleType | None = None
_NOTHING = (np.empty(0, np.float32), np.empty(0, np.float32))


def _k() -> ModuleType:
    """The compiled kernels, loaded (and numba imported) on first use."""
    global _kernels
    if _kernels is None:
        from hfa_marl.envs import _grid_kernels

        _kernels = _grid_kernels
    return _kernels


class Grid:
    """Points ``(x, y)`` (float32, inside ``[0, size]^2``) binned into square cells
    of side at least ``cell``.

    The grid may use larger cells than asked (so that there are at most
    ``CELLS_PER_POINT`` cells per point, and at most ``2**15`` a side): results
    never depend on the cell size, only the work does. ``order`` lists the points
    by cell (row-major, then by index); ``xs``/``ys`` are their coordinates in that
    order and ``bounds[c]`` is where cell ``c``'s run starts. ``carry``: two more
    per-point arrays (float32, original order) to sort along, as ``carried``.
    """

    def __init__(
        self,
        x: np.ndarray,
        y: np.ndarray,
        size: float,
        cell: float,
        with_rank: bool = False,
        carry: tuple[np.ndarray, np.ndarray] | None = None,
    ):
        x = np.ascontiguousarray(x, dtype=np.float32)
        y = np.ascontiguousarray(y, dtype=np.float32)
        n = len(x)
        max_cells = max(64, CELLS_PER_POINT * n)
        # a hair wider than asked: binning in float64 may put a point a rounding
        # error across an edge, and a pair exactly ``cell`` apart must stay adjacent
        nc = int(min(size / (cell * (1 + 1e-6)), 1 << 15)) if cell > 0 else 1 << 15
        nc = max(1, min(nc, math.isqrt(max_cells)))
        self.n = n
        self.size = float(size)
        self.nc = nc
        self.cell = self.size / nc
        self.x = x
        self.y = y
        u, v = (
            _NOTHING
            if carry is None
            else (np.ascontiguousarray(a, dtype=np.float32) for a in carry)
        )
        self.order, rank, self.xs, self.ys, self.bounds, us, vs = _k().bin_cells(
            x, y, self.size, nc, with_rank, u, v
        )
        self._rank: np.ndarray | None = rank if with_rank else None
        #: ``carry``'s two arrays in ``order`` (empty without ``carry``)
        self.carried: tuple[np.ndarray, np.ndarray] = (us, vs)

    @property
    def rank(self) -> np.ndarray:
        """(n,) int32: the position of each point (original index) in ``order``
        (written by the binning itself with ``with_rank``, a sequential write;
        else scattered from ``order`` when first asked)."""
        if self._rank is None:
            self._rank = np.empty(self.n, dtype=np.int32)
            self._rank[self.order] = np.arange(self.n, dtype=np.int32)
        return self._rank

    def occupancy(self) -> np.ndarray:
        """(n,) int64: how many points share each point's cell (itself included)."""
        per_cell = np.diff(self.bounds)
        out = np.empty(self.n, dtype=np.int64)
        out[self.order] = np.repeat(per_cell, per_cell)
        return out


def _covers(grid: Grid, radius: float) -> None:
    """Refuse a radius the 3 x 3 block of cells may not hold (with one or two
    cells a side the block is the whole grid)."""
    if radius > grid.cell and grid.nc > 2:
        raise ValueError(
            f"radius {radius:g} is wider than the grid's cells ({grid.cell:g}): "
            "build the Grid with cell >= radius"
        )


def senses(
    grid: Grid, radius: float, limit: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The crowd within ``radius`` (inclusive: float32 ``d2 <= radius**2``) and the
    nearest other point within ``limit`` (``inf``: anywhere) of every binned point,
    in one pass over the pairs within ``radius`` (the grid's cells must be at
    least that wide); only points with nobody within ``radius`` search rings
    outward for their nearest.

    Returns ``(count, cx, cy, nearest)``: int64 counts, float64 centroids (nan
    where the count is 0) and the nearest's original index (-1 if none within
    ``limit``; a tie in distance goes to the lower index)."""
    _covers(grid, radius)
    r2 = np.float32(float(radius) ** 2)
    rows = _k().crowd_nearest(grid.order, grid.xs, grid.ys, grid.bounds, grid.nc, r2)
    count = rows[:, 0].astype(np.int64)
    best_j = rows[:, 3].astype(np.int64)
    if radius < limit:
        rest = np.flatnonzero(best_j < 0)
        if rest.size:
            best_j[rest] = _rings(grid, rest, limit)[0]
    with np.errstate(invalid="ignore", divide="ignore"):
        return count, rows[:, 1] / count, rows[:, 2] / count, best_j


def agent_columns(
    grid: Grid,
    radius: float,
    limit: float,
    c: np.ndarray,
    s: np.ndarray,
    far: float,
    out: np.ndarray,
) -> tuple[np.ndarray, ...]:
    """:func:`senses` and the world's five agent columns from them in one compiled
    pass (``out`` (5, n) float32; see ``_grid_kernels.agent_columns``): the
    numpy version of the columns cost as much again as the crowd pass itself, in
    gathers, masks and casts of whole arrays.

    Returns ``(j, count, cx, cy, ly_near, ly_crowd)``: ``senses``' four and the
    heading-frame y of the two targets (``out[1]`` and ``out[4]`` hold their x),
    for the arctangents, which stay in numpy."""
    _covers(grid, radius)
    r2 = np.float32(float(radius) ** 2)
    l2 = np.float32(np.inf if math.isinf(limit) else float(limit) ** 2)
    return _k().agent_columns(
        grid.order,
        grid.rank,
        grid.xs,
        grid.ys,
        grid.bounds,
        grid.nc,
        grid.size,
        r2,
        radius < limit,
        l2,
        float(limit),
        grid.x,
        grid.y,
        np.ascontiguousarray(c, dtype=np.float32),
        np.ascontiguousarray(s, dtype=np.float32),
        np.float32(far),
        out,
    )


def distance2(grid: Grid, j: np.ndarray) -> np.ndarray:
    """float32 squared distance from each binned point to point ``j[i]`` (inf
    where ``j`` is -1): the same bits the kernels compare."""
    ok = j >= 0
    jj = np.where(ok, j, np.arange(grid.n))
    dx = grid.x.take(jj) - grid.x
    dy = grid.y.take(jj) - grid.y
    d2 = dx * dx + dy * dy
    d2[~ok] = np.inf
    return d2


def _rings(grid: Grid, queries: np.ndarray, limit: float) -> tuple[np.ndarray, ...]:
    l2 = np.float32(np.inf if math.isinf(limit) else float(limit) ** 2)
    return _k().ring_nearest(
        grid.order,
        grid.xs,
        grid.ys,
        grid.bounds,
        grid.nc,
        grid.size,
        grid.x,
        grid.y,
        np.ascontiguousarray(queries, dtype=np.int64),
        l2,
        float(limit),
    )


def nearest(
    grid: Grid, limit: float = math.inf, queries: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """The nearest other binned point of each point ``queries`` (original indices;
    default all) with float32 ``d2 <= limit**2``: ``(j, d2)``, the original index
    (-1 if none; a tie in distance goes to the lower index) and the squared
    distance (inf if none). Rings of cells grow outward until no unseen point can
    be nearer."""
    q = np.arange(grid.n) if queries is None else np.asarray(queries)
    return _rings(grid, q, limit)


def crowd(grid: Grid, radius: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How many other binned points lie within ``radius`` (inclusive) of each, and
    their centroid: ``(count (n,) int64, cx (n,), cy (n,))`` (float64; nan where
    the count is 0)."""
    count, cx, cy, _ = senses(grid, radius, radius)
    return count, cx, cy


def close_pairs(
    grid: Grid, below: float, among: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs of binned points closer than ``below`` (strictly: float32 ``d2 <
    below**2``), each unordered pair once, as ``(i, j, d2)`` (original indices).

    Without ``among``: ``i < j``. With ``among`` (original indices), only pairs
    with an end in it, oriented so that ``i`` is in it (``i < j`` when both are).
    The grid's cells must be at least ``below`` wide."""
    _covers(grid, below)
    lim = np.float32(float(below) ** 2)
    i, j = _k().pairs_within(
        grid.order, grid.xs, grid.ys, grid.bounds, grid.nc, lim, False
    )
    i = i.astype(np.int64)
    j = j.astype(np.int64)
    dx = grid.x.take(i) - grid.x.take(j)
    dy = grid.y.take(i) - grid.y.take(j)
    d2 = dx * dx + dy * dy
    if among is None:
        return i, j, d2
    inq = np.zeros(grid.n, dtype=bool)
    inq[among] = True
    qi = inq[i]
    qj = inq[j]
    keep = qi | qj
    swap = ~qi & qj  # only j is in: it leads
    a = np.where(swap, j, i)[keep]
    b = np.where(swap, i, j)[keep]
    return a, b, d2[keep]


def overlapping_pair(
    pos: np.ndarray, size: float, below: float
) -> tuple[int, int] | None:
    """The first pair ``(i, j)``, ``i < j``, of (k, 2) float32 positions closer than
    ``below``, or ``None``."""
    if len(pos) < 2 or below <= 0:
        return None
    x = np.ascontiguousarray(pos[:, 0], dtype=np.float32)
    y = np.ascontiguousarray(pos[:, 1], dtype=np.float32)
    g = Grid(x, y, size, below)
    i, j, _ = close_pairs(g, below)
    if i.size == 0:
        return None
    k = int(np.lexsort((j, i))[0])
    return int(i[k]), int(j[k])
