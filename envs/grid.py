"""A uniform neighbour grid over the arena: who is near whom, all in numpy.

:class:`Grid` bins points into square cells (a sort by cell id: one ``argsort``),
and :meth:`Grid.query` lists, for each query point, every binned point within a
radius ``R``. It visits only the cells the disk of radius ``R`` touches: for each
row of cells the disk crosses, one contiguous run of the sorted points (cells are
numbered row by row), so the work per query point is a few ranges plus the points
in them. Nothing loops over points in Python; the loops run over rows of the disk
and over chunks of candidate pairs.

Crowding does not blow up memory: candidate pairs are produced in chunks of at most
:data:`CHUNK` pairs (one query point whose own candidates exceed a chunk gets a chunk
of its own), so a jam of thousands of points in one cell costs time in proportion
to the pairs it really holds, never a dense ``n x n`` array.

Crowds cost less than their pairs where it matters: a point in a full cell counts
its crowd from prefix sums over the cells wholly inside its disk and compares
points only in the cells the disk's edge crosses (:meth:`Grid.crowd_sums`). The
time of a dense cluster of points still grows faster than linearly (its edge cells
and its nearest-neighbour rings hold many points); bodies bound the density, so a
jam of bodies stays cheap.

The world uses it for collisions between bodies (:mod:`hfa_marl.envs.world`), the
nearest other agent (:func:`nearest`, searching rings outward until found, up to
the sight range) and the crowd columns (:func:`senses`).
"""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

#: Candidate pairs produced per chunk of :meth:`Grid.query`.
CHUNK = 1 << 17
#: Most cells a grid may have, per binned point (and at least 64).
CELLS_PER_POINT = 4


class Grid:
    """Points ``(x, y)`` (float32, inside ``[0, size]^2``) binned into square cells.

    ``cell`` is the smallest cell side wanted; the grid may use larger cells (so the
    number of cells stays below ``CELLS_PER_POINT`` per point): results never
    depend on the cell size, only the work does. ``order`` lists the points by
    cell; ``xs``/``ys`` are their coordinates in that order.
    """

    def __init__(self, x: np.ndarray, y: np.ndarray, size: float, cell: float):
        n = len(x)
        max_cells = max(64, CELLS_PER_POINT * n)
        nc = int(size / cell) if cell > 0 else 1
        nc = max(1, min(nc, math.isqrt(max_cells), 1 << 15))
        self.n = n
        self.size = float(size)
        self.nc = nc
        self.cell = self.size / nc
        scale = nc / self.size
        cx = (x * np.float32(scale)).astype(np.intp)
        np.clip(cx, 0, nc - 1, out=cx)
        cy = (y * np.float32(scale)).astype(np.intp)
        np.clip(cy, 0, nc - 1, out=cy)
        cid = cy * nc
        cid += cx
        self.x = x
        self.y = y
        self.order = np.argsort(cid)
        self.xs = x.take(self.order)
        self.ys = y.take(self.order)
        self._cx = cx
        self._cy = cy
        counts = np.bincount(cid, minlength=nc * nc)
        self.bounds = np.zeros(nc * nc + 1, dtype=np.intp)
        np.cumsum(counts, out=self.bounds[1:])
        self._rank: np.ndarray | None = None
        self._prefix: tuple[np.ndarray, np.ndarray] | None = None

    @property
    def rank(self) -> np.ndarray:
        """(n,) intp: the position of each point (original index) in ``order``."""
        if self._rank is None:
            self._rank = np.empty(self.n, dtype=np.intp)
            self._rank[self.order] = np.arange(self.n)
        return self._rank

    def stencil(self, radius: float) -> list[tuple[int, int]]:
        """``(row offset, half width)`` of the cells that may hold a point within
        ``radius`` of some point of a cell: row ``t`` is in when its nearest edge is
        closer than ``radius``, and spans the cells ``|dx| <= w`` whose nearest
        edge is too."""
        c = self.cell
        # (a point farther than the edge by a 1e-7 part of the radius may be missed)
        k = min(math.ceil(radius / c - 1e-7), self.nc)
        out = []
        for t in range(-k, k + 1):
            gap = max(abs(t) - 1, 0) * c
            if gap > radius:
                continue
            h = math.sqrt(max(radius * radius - gap * gap, 0.0))
            w = min(max(math.ceil(h / c - 1e-7), 0), self.nc)
            out.append((t, w))
        return out

    def query(
        self,
        qidx: np.ndarray,
        radius: float,
        at: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Yield chunks ``(owner, j, d2)`` for the binned points ``qidx`` (original
        indices): query point ``owner`` (an index into ``qidx``) has the other
        binned point ``j`` (an index into ``order``) at squared distance ``d2 <=
        radius**2`` (float32, ``dx*dx + dy*dy`` of the float32 coordinates: the same
        bits whichever end asks). Owners are non-decreasing over the chunks.

        ``at=(x, y)`` measures distances between other positions of the same points
        (original order) than the binned ones; the candidates are still those
        binned within ``radius``, so every pair closer than ``radius - 2 * D`` is
        found when no point is farther than ``D`` from where it was binned."""
        m = len(qidx)
        if m == 0 or self.n < 2:
            return
        nc = self.nc
        qcx = self._cx.take(qidx)
        qcy = self._cy.take(qidx)
        rows = self.stencil(float(radius))
        me = self.rank.take(qidx)
        # one more range: the own row is split around the point itself
        lo = np.empty((m, len(rows) + 1), dtype=np.intp)
        cnt = np.empty((m, len(rows) + 1), dtype=np.intp)
        xlo = np.empty(m, dtype=np.intp)
        xhi = np.empty(m, dtype=np.intp)
        for k, (t, w) in enumerate(rows):  # rows of the stencil, not points
            row = qcy + t
            ok = (row >= 0) & (row < nc)
            np.clip(row, 0, nc - 1, out=row)
            row *= nc
            np.subtract(qcx, w, out=xlo)
            np.clip(xlo, 0, nc - 1, out=xlo)
            xlo += row
            np.add(qcx, w + 1, out=xhi)
            np.clip(xhi, 1, nc, out=xhi)
            xhi += row
            a = self.bounds.take(xlo)
            lo[:, k] = a
            b = self.bounds.take(xhi)
            if t == 0:  # [a, me) here, (me, b) in the last column
                lo[:, -1] = me + 1
                cnt[:, -1] = b - me - 1
                b = me.copy()
            b -= a
            b *= ok
            cnt[:, k] = b
        yield from self._pairs(qidx, lo, cnt, radius, at)

    def _pairs(
        self,
        qidx: np.ndarray,
        lo: np.ndarray,
        cnt: np.ndarray,
        radius: float,
        at: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> Iterator[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        """Expand the candidate ranges ``lo[q, k] .. lo[q, k] + cnt[q, k]`` (sorted
        indices) of each query point into pairs within ``radius``, in chunks."""
        m = len(qidx)
        r2 = np.float32(float(radius) ** 2)
        per = cnt.sum(axis=1)
        total = int(per.sum())
        if total == 0:
            return
        if at is None:
            me = self.rank.take(qidx)
            xs, ys = self.xs, self.ys
            qx = xs.take(me)
            qy = ys.take(me)
        else:
            xs = at[0].take(self.order)
            ys = at[1].take(self.order)
            qx = at[0].take(qidx)
            qy = at[1].take(qidx)
        cum = np.cumsum(per)
        cuts = np.searchsorted(cum, np.arange(CHUNK, total, CHUNK), side="left") + 1
        edges = np.unique(np.concatenate([[0], cuts, [m]]))
        for a0, a1 in zip(edges[:-1].tolist(), edges[1:].tolist(), strict=True):
            l_ = lo[a0:a1].ravel()
            k_ = cnt[a0:a1].ravel()
            starts = np.cumsum(k_)
            tot = int(starts[-1])
            if tot == 0:
                continue
            starts -= k_
            l_ = l_ - starts
            j = np.repeat(l_, k_)
            j += np.arange(tot, dtype=np.intp)
            owner = np.repeat(np.arange(a0, a1, dtype=np.intp), per[a0:a1])
            dx = xs.take(j)
            dx -= qx.take(owner)
            dy = ys.take(j)
            dy -= qy.take(owner)
            dx *= dx
            dy *= dy
            dx += dy
            keep = dx <= r2
            sel = np.flatnonzero(keep)
            if sel.size:
                yield owner.take(sel), j.take(sel), dx.take(sel)

    def crowd_sums(
        self, qidx: np.ndarray, radius: float
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each binned point ``qidx``: how many other binned points lie within
        ``radius`` (inclusive) and the sums of their x and y (float64).

        Cells wholly inside the disk (every point of the cell closer than
        ``radius``, with a safety margin for float32 binning) are counted from
        prefix sums over the sorted points, one contiguous run per row; only the
        cells the disk's edge crosses are compared point by point. So a crowd of
        k points costs about k times the points in the edge cells of its disks,
        not k**2."""
        m = len(qidx)
        count = np.zeros(m)
        sx = np.zeros(m)
        sy = np.zeros(m)
        if m == 0:
            return count.astype(np.int64), sx, sy
        if self._prefix is None:
            self._prefix = (
                np.concatenate([[0.0], np.cumsum(self.xs, dtype=np.float64)]),
                np.concatenate([[0.0], np.cumsum(self.ys, dtype=np.float64)]),
            )
        cpx, cpy = self._prefix
        nc = self.nc
        c = self.cell
        R = float(radius)
        margin = 1e-5 * R + 16 * self.size * 2.0**-24
        me = self.rank.take(qidx)
        px = self.xs.take(me).astype(np.float64)
        py = self.ys.take(me).astype(np.float64)
        qcx = self._cx.take(qidx)
        qcy = self._cy.take(qidx)
        rows = self.stencil(R)
        lo = np.empty((m, 2 * len(rows)), dtype=np.intp)
        cnt = np.empty((m, 2 * len(rows)), dtype=np.intp)
        for k, (t, w) in enumerate(rows):
            row = qcy + t
            ok = (row >= 0) & (row < nc)
            np.clip(row, 0, nc - 1, out=row)
            base = row * nc
            xlo = np.clip(qcx - w, 0, nc - 1)
            xhi = np.clip(qcx + w, 0, nc - 1)
            # cells of this row wholly inside the disk around the point itself
            y0 = row * c
            dyf = np.maximum(np.abs(y0 - py), np.abs(y0 + c - py))
            hf = np.sqrt(np.maximum(R * R - dyf * dyf, 0.0)) - margin
            ilo = np.ceil((px - hf) / c).astype(np.intp)
            ihi = np.floor((px + hf) / c).astype(np.intp) - 1
            np.maximum(ilo, xlo, out=ilo)
            np.minimum(ihi, xhi, out=ihi)
            has = ok & (hf > 0) & (ilo <= ihi)
            ilo[~has] = (xhi + 1)[~has]
            ihi[~has] = xhi[~has]
            a_i = self.bounds.take(base + ilo)
            b_i = self.bounds.take(base + ihi + 1)
            inner = (b_i - a_i) * has
            count += inner
            sx += (cpx.take(b_i) - cpx.take(a_i)) * has
            sy += (cpy.take(b_i) - cpy.take(a_i)) * has
            # the edge cells left and right of the run, point by point
            a = self.bounds.take(base + xlo)
            lo[:, 2 * k] = a
            cnt[:, 2 * k] = (a_i - a) * ok
            b = self.bounds.take(base + xhi + 1)
            lo[:, 2 * k + 1] = b_i
            cnt[:, 2 * k + 1] = (b - b_i) * ok
        for owner, j, _ in self._pairs(qidx, lo, cnt, R):
            a0, a1 = int(owner[0]), int(owner[-1]) + 1
            o = owner - a0
            count[a0:a1] += np.bincount(o, minlength=a1 - a0)
            sx[a0:a1] += np.bincount(o, weights=self.xs.take(j), minlength=a1 - a0)
            sy[a0:a1] += np.bincount(o, weights=self.ys.take(j), minlength=a1 - a0)
        # the point itself was counted once, in its own cell (inside or edge)
        count -= 1
        sx -= px
        sy -= py
        return count.astype(np.int64), sx, sy


def nearest(
    grid: Grid,
    qidx: np.ndarray,
    limit: float,
    diag: float,
    start: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The nearest other binned point of each binned point ``qidx`` (original
    indices) within ``limit`` (``inf``: anywhere).

    Returns ``(j, d2)``: the original index of the nearest (-1 if none) and its
    squared distance (float32; inf if none). Rings grow outward from one cell (or
    ``start``), four-fold, over the points not yet answered, until the radius
    reaches ``limit`` (or the arena's diagonal ``diag`` when sight is unlimited):
    every point within the radius is a candidate, so the nearest found is the true
    nearest. Once a ring spans more than 8 cells, a coarser grid of the same points
    (cells of half the ring) keeps the work per point small: a lone agent in a
    sparse world costs a few grids, not a scan of every cell. Ties go to the
    candidate met first (lowest cell, then order within it).
    """
    m = len(qidx)
    best_j = np.full(m, -1, dtype=np.intp)
    best_d2 = np.full(m, np.inf, dtype=np.float32)
    cap = min(limit, diag)
    r = min(grid.cell if start is None else start, cap)
    todo = np.arange(m)
    g = grid
    while todo.size:
        if r > 8 * g.cell:  # far: a coarser grid of the same points, few rows
            g = Grid(grid.x, grid.y, grid.size, r / 2)
        for owner, j, d2 in g.query(qidx.take(todo), r):
            _argmin_into(todo.take(owner), g.order.take(j), d2, best_j, best_d2)
        if r >= cap:
            break
        todo = todo[best_j.take(todo) < 0]
        r = min((2 if r < 4 * grid.cell else 4) * r, cap)
    return best_j, best_d2


def _argmin_into(
    o: np.ndarray,
    j: np.ndarray,
    d2: np.ndarray,
    best_j: np.ndarray,
    best_d2: np.ndarray,
) -> None:
    """Fold the pairs (owner ``o`` non-decreasing, candidate ``j`` an original
    index, ``d2``) into the running per-owner minimum. A tie in distance goes to the
    lowest index: ``(d2, j)`` is packed into one int64 key (the bits of a float32
    >= 0 order as the float does), so one ``minimum.reduceat`` finds both."""
    key = d2.view(np.int32).astype(np.int64)
    key <<= 32
    key |= j
    starts = np.flatnonzero(np.concatenate([[True], o[1:] != o[:-1]]))
    mins = np.minimum.reduceat(key, starts)
    owners = o.take(starts)
    old = best_d2.take(owners).view(np.int32).astype(np.int64) << 32
    old |= np.maximum(best_j.take(owners), 0)
    better = mins < old
    w = owners[better]
    mins = mins[better]
    best_j[w] = mins & 0xFFFFFFFF
    best_d2[w] = (mins >> 32).astype(np.int32).view(np.float32)


def crowd(
    grid: Grid, qidx: np.ndarray, radius: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """How many other binned points lie within ``radius`` (inclusive) of each binned
    point ``qidx``, and their centroid: ``(count (m,) int64, cx (m,), cy (m,))``
    (float64; nan where the count is 0)."""
    count, sx, sy = grid.crowd_sums(qidx, radius)
    with np.errstate(invalid="ignore", divide="ignore"):
        return count, sx / count, sy / count


#: A point whose own cell holds at least this many points counts its crowd from
#: cell sums (:meth:`Grid.crowd_sums`); the others from their pairs.
DENSE_CELL = 3


def senses(
    grid: Grid, qidx: np.ndarray, radius: float, limit: float, diag: float
) -> tuple[np.ndarray, ...]:
    """The crowd within ``radius`` (a count and a centroid) and the nearest other
    point within ``limit`` of each binned point ``qidx``.

    Two exact ways, chosen per point by how full its own cell is: a point in a
    sparse cell takes both from the pairs within ``radius`` (the nearest comes free
    with the crowd; only points with no crowd search rings outward, from ``2 *
    radius``); a point in a cell of :data:`DENSE_CELL` or more (a crowd, a jam at
    the station) counts its crowd from cell sums (:meth:`Grid.crowd_sums`) and
    finds its nearest with rings from one cell, which a full cell answers at once.

    Returns ``(count, cx, cy, nearest_j, nearest_d2)``."""
    m = len(qidx)
    count = np.zeros(m, dtype=np.int64)
    sx = np.zeros(m)
    sy = np.zeros(m)
    best_j = np.full(m, -1, dtype=np.intp)
    best_d2 = np.full(m, np.inf, dtype=np.float32)
    cid = grid._cy.take(qidx) * grid.nc + grid._cx.take(qidx)
    occ = grid.bounds.take(cid + 1) - grid.bounds.take(cid)
    dense = np.flatnonzero(occ >= DENSE_CELL)
    sparse = np.flatnonzero(occ < DENSE_CELL)
    if dense.size:
        qd = qidx.take(dense)
        c, x_, y_ = grid.crowd_sums(qd, radius)
        count[dense], sx[dense], sy[dense] = c, x_, y_
        j, d2 = nearest(grid, qd, limit, diag)
        best_j[dense], best_d2[dense] = j, d2
    if sparse.size:
        qs = qidx.take(sparse)
        ms = qs.size
        c = np.zeros(ms)
        x_ = np.zeros(ms)
        y_ = np.zeros(ms)
        bj = np.full(ms, -1, dtype=np.intp)
        bd = np.full(ms, np.inf, dtype=np.float32)
        for owner, j, d2 in grid.query(qs, radius):
            a0, a1 = int(owner[0]), int(owner[-1]) + 1
            o = owner - a0
            c[a0:a1] += np.bincount(o, minlength=a1 - a0)
            x_[a0:a1] += np.bincount(o, weights=grid.xs.take(j), minlength=a1 - a0)
            y_[a0:a1] += np.bincount(o, weights=grid.ys.take(j), minlength=a1 - a0)
            _argmin_into(owner, grid.order.take(j), d2, bj, bd)
        if radius < min(limit, diag):
            rest = np.flatnonzero(bj < 0)
            if rest.size:
                j, d2 = nearest(grid, qs.take(rest), limit, diag, start=2 * radius)
                bj[rest] = j
                bd[rest] = d2
        count[sparse], sx[sparse], sy[sparse] = c.astype(np.int64), x_, y_
        best_j[sparse], best_d2[sparse] = bj, bd
    with np.errstate(invalid="ignore", divide="ignore"):
        return count, sx / count, sy / count, best_j, best_d2


def close_pairs(
    grid: Grid,
    qidx: np.ndarray,
    below: float,
    at: tuple[np.ndarray, np.ndarray] | None = None,
    reach: float | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pairs closer than ``below`` (strictly) among the binned points, at least one
    of them in ``qidx``: ``(i, j, d2)``, original indices, each unordered pair once
    (``i`` in ``qidx``; a pair with both ends in ``qidx`` is listed with ``i <
    j``). ``at`` and ``reach`` (the binned radius to search, default ``below``) as
    in :meth:`Grid.query`."""
    n = grid.n
    inq = np.zeros(n, dtype=bool)
    inq[qidx] = True
    lim = np.float32(below * below)
    out_i, out_j, out_d = [], [], []
    for owner, j, d2 in grid.query(qidx, below if reach is None else reach, at=at):
        keep = d2 < lim
        io = qidx.take(owner)
        jo = grid.order.take(j)
        keep &= ~inq.take(jo) | (io < jo)
        sel = np.flatnonzero(keep)
        out_i.append(io.take(sel))
        out_j.append(jo.take(sel))
        out_d.append(d2.take(sel))
    if not out_i:
        e = np.zeros(0, dtype=np.intp)
        return e, e.copy(), np.zeros(0, dtype=np.float32)
    return np.concatenate(out_i), np.concatenate(out_j), np.concatenate(out_d)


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
    i, j, _ = close_pairs(g, np.arange(len(x)), below)
    if i.size == 0:
        return None
    a = np.minimum(i, j)
    b = np.maximum(i, j)
    k = int(np.lexsort((b, a))[0])
    return int(a[k]), int(b[k])
