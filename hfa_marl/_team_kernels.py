"""The team target's compiled loops (numba), imported by :mod:`hfa_marl.controllers`
the first time a team builds a target: teams without targets never load numba.

:meth:`hfa_marl.controllers.Team._team_target` picks, per team, of the targets its
agents sense the one nearest to the team's centroid, by ``np.hypot`` of the float64
offsets (first in team order on ties). Done with numpy that is some twenty passes
over all agents; here it is two loops around one small ``np.hypot``:

1. :func:`near_indexed` (:func:`near_candidates` for (n, 2) positions): one pass
   over each team's agents for the centroid (float64 sums in the agents' order
   from 0.0, as ``np.bincount`` with weights adds them, divided by the count;
   teams in order go four at a time in step, each still summed in its own
   order) and the agents that sense a target; then, of those, with the
   world's index only the first to sense each row of the table (the others
   have its offsets), each one's offset from the centroid and its squared
   distance ``s = dx*dx + dy*dy``, used only to *prune*: a candidate whose ``s``
   exceeds its team's least by more than a relative ``2**-40`` is farther by far
   more than ``np.hypot``'s error (under an ulp) and its rounding of ``s``, so it
   can neither be nor tie the nearest. Candidates are kept while within that
   bound of the least so far (which only falls), then the final bound is applied
   to the few kept. The survivors (usually one a team), in team order, keep
   their exact float64 offsets; of equal offsets only the first survives, as
   only it can win a tie.
2. the caller takes ``np.hypot`` of the survivors' offsets (numpy's, so distances
   are bit for bit the reference's: no libm call is compiled here);
3. :func:`spread_indexed` (:func:`spread`): the first least distance per team,
   and every agent's copy of its team's target (position, validity), written
   only for the teams whose target changed since the last call on the same
   buffers (patches seldom move: most ticks write nothing).

:func:`target_indexed` does 1 and, when no team keeps more than one survivor
(its nearest is then known without a distance), 3 in the same call: one call a
tick, no ``np.hypot``; with several survivors in some team the caller does 2
and 3 as above.

:func:`aggregates` writes a team world's rows from its members' rows, one call
per aggregated column: the done fractions (integer counts of the members' flags
divided by the team sizes) and the column's statistics, numpy's operations in
numpy's order (the mean a copy of ``np.add.reduceat``'s pairwise sum,
:func:`_pairwise`), so the same bits as :meth:`Team._aggregates`; a min or max
that meets a NaN or a -0.0 declines (numpy then decides which bits win).

The loops index with unsigned integers where they can: numba wraps negative
indices, and that test in every iteration keeps LLVM from vectorizing (the
done count ran 5x slower with signed indices).

The indexed forms read what each agent senses through the world's own index
(``table[which[j]]``: the patches and each agent's nearest) instead of an (n, 2)
table built a tick (the world's ``relative`` for many agents is compiled beside
the neighbour grid, in ``envs/_grid_kernels.py``). Only ``+ - * /``, ``sqrt`` and
comparisons are compiled (fastmath off; ``copysign`` only to tell signed zeros
apart), so the centroids and offsets are the numpy formulas' bits. A non-finite
``s`` (a position or centroid that is not finite, or an overflow) or an index out
of the table makes :func:`near_indexed` return -1: the caller then takes the
numpy path (``Team._team_target_numpy``, also the reference the tests hold this
to), whose NaN rules apply. Positions must be float32 or float64 (else the caller
takes numpy).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)

#: survivors of the prune: ``s <= least * (1 + MARGIN) + FLOOR`` (FLOOR keeps
#: every candidate whose ``s`` is too small for relative error bounds: underflow)
MARGIN = 2.0**-40
FLOOR = 1e-290
#: ``which`` of positions given one per agent (row ``j`` senses ``table[j]``)
_NO_INDEX = np.zeros(0, np.intp)


@_jit
def near_candidates(pos, ok, me, a, order, starts, count, direct):  # pragma: no cover
    """:func:`near_indexed` of (n, 2) sensed positions ``pos``: ``(k, dx, dy,
    cand, team)``, the scratch fresh."""
    m = a.shape[0]
    dx = np.empty(m)
    dy = np.empty(m)
    cand = np.empty(m, np.int64)
    team = np.empty(m, np.int64)
    k = near_indexed(pos, _NO_INDEX, ok, me, a, order, starts, count, direct, dx, dy,
                     cand, team, np.empty(0, np.int64))  # no index: no stamp
    return k, dx, dy, cand, team


@_jit
def spread(
    h, cand, team, k, pos, a, order, starts, count, n, direct, every
):  # pragma: no cover
    """:func:`spread_indexed` of (n, 2) sensed positions ``pos``: ``(xy, valid,
    sees)``, the buffers fresh."""
    xy = np.empty((2, n), pos.dtype).T
    valid = np.empty(n, np.bool_)
    nt = starts.shape[0]
    seen = spread_indexed(h, cand, team, k, pos, _NO_INDEX, a, order, starts, count,
                          n, direct, every, xy, valid, np.zeros((nt, 2), pos.dtype),
                          np.full(nt, -1, np.int8))
    return xy, valid, seen


@_jit
def near_indexed(
    table, which, ok, me, a, order, starts, count, direct, dx, dy, cand, team, stamp
):  # pragma: no cover
    """``k``: of the agents ``a`` that sense a target (``ok``, by bottom row; row
    ``j`` senses ``table[which[j]]``, the world's own index of what it senses, so
    no (n, 2) table is built; ``which`` empty: ``table[j]``), the ``k`` that may
    be nearest to their team's centroid, in team order: their float64 offsets
    from it (``pos - centre``) in ``dx``, ``dy``, their index into ``a`` in
    ``cand`` and their team in ``team``. Team ``g``'s agents are
    ``a[order[starts[g]:starts[g] + count[g]]]``, in the order they are summed and
    tie-broken (``direct``: ``a`` and ``order`` are the identity, skip them).
    ``k == -1``: a squared distance is not finite, or an index of ``which`` is
    out of ``table`` (take the numpy path).

    First, per team, one pass over its agents: the centroid's sums (from 0.0
    in the agents' order, as ``np.bincount`` with weights adds them, then divided
    by the count; with ``direct``, four teams in step, :func:`_sweep4`, so that
    eight chains of additions are in flight, each team's in its own order) and,
    branch-free (for the branch predictor, whether an agent senses one is a
    coin toss; with cold caches a branch there costs more than the store), the
    agents that sense one, written from ``team[starts[g]]`` on (the team's own
    stretch). Then team by team, written from ``k`` on (never past the stretch
    being read): of those, with an index, only the first of the team to sense a
    row of ``table`` counts (its offsets are the others'; of equal offsets only
    the first can win a tie; branch-free too). Then one pass over the rows
    counted: each one's squared distance, kept only while within the prune's
    bound of the least so far (the least only falls, so whatever the final
    bound keeps is kept). Last, the final bound over the few kept, and of equal
    offsets the
    first. ``stamp`` (with an index; int64, ``len(table) + 1``, zeros at first,
    kept across calls): ``stamp[0]`` a counter, ``stamp[1 + w]`` the last tag
    that counted row ``w``, one fresh tag per team and call (never cleared).
    ``dx``, ``dy``, ``cand``, ``team``: scratch of ``len(a)`` each (a team keeps
    its own: fresh ones a tick cost page faults)."""
    nt = starts.shape[0]
    indexed = which.shape[0] > 0
    nrows = table.shape[0]
    base = stamp[0] if indexed else 0
    if indexed:
        stamp[0] = base + nt  # this call's tags: base + 1 ... base + nt
    # 1. per team its sums and its agents that sense one, written from
    # ``team[starts[g]]`` on (its own stretch: the teams' stretches are disjoint)
    sums = np.empty((nt, 2))
    ends = np.empty(nt, np.int64)
    if direct:
        g = 0
        while g + 4 <= nt:  # four teams in step: eight sums in flight, not two
            lo0, lo1, lo2, lo3 = starts[g], starts[g + 1], starts[g + 2], starts[g + 3]
            both = min(min(count[g], count[g + 1]), min(count[g + 2], count[g + 3]))
            _sweep4(me, ok, lo0, lo1, lo2, lo3, both, team, sums, ends, g)
            for e in range(4):  # the rest of each, in order
                lo = starts[g + e]
                sx, sy, m = _sweep(me, ok, lo + both, count[g + e] - both, team,
                                   sums[g + e, 0], sums[g + e, 1], ends[g + e])
                sums[g + e, 0] = sx
                sums[g + e, 1] = sy
                ends[g + e] = m
            g += 4
        while g < nt:
            sx, sy, m = _sweep(me, ok, starts[g], count[g], team, 0.0, 0.0,
                               starts[g])
            sums[g, 0] = sx
            sums[g, 1] = sy
            ends[g] = m
            g += 1
    else:
        for g in range(nt):
            lo = starts[g]
            m = lo
            sx = 0.0
            sy = 0.0
            for q in range(lo, lo + count[g]):
                i = order[q]
                j = a[i]
                sx += np.float64(me[j, 0])
                sy += np.float64(me[j, 1])
                team[m] = i  # branch-free: kept only if it senses one
                m += np.int64(ok[j])
            sums[g, 0] = sx
            sums[g, 1] = sy
            ends[g] = m
    # 2. per team, in team order, written from ``k`` on (``k`` never passes the
    # stretch being read): the rows it senses, then the prune
    k = 0
    for g in range(nt):
        first = k
        tag = base + g + 1
        if nrows > 0:
            u = np.uint64(k)  # unsigned indices: no negative-index wrap
            for c in range(np.uint64(starts[g]), np.uint64(ends[g])):
                i = team[c]
                j = i if direct else a[i]
                w = which[j] if indexed else j
                if w < 0 or w >= nrows:
                    return -1
                cand[u] = i
                team[u] = w
                if indexed:  # branch-free too: kept if the team has not counted w
                    r = np.uint64(w) + _U1
                    fresh = stamp[r] != tag
                    stamp[r] = tag
                    u += np.uint64(fresh)
                else:
                    u += _U1
            k = np.int64(u)
        cxg = sums[g, 0] / np.float64(count[g])
        cyg = sums[g, 1] / np.float64(count[g])
        least = np.inf
        kept = first
        for c in range(first, k):
            w = team[c]
            ox = np.float64(table[w, 0]) - cxg
            oy = np.float64(table[w, 1]) - cyg
            s = ox * ox + oy * oy
            if not s <= 1.7e308:  # NaN or inf
                return -1
            if s < least:
                least = s
            if s <= least * (1.0 + MARGIN) + FLOOR:
                dx[kept] = ox
                dy[kept] = oy
                cand[kept] = cand[c]
                kept += 1
        bound = least * (1.0 + MARGIN) + FLOOR
        k = first
        for c in range(first, kept):
            ox = dx[c]
            oy = dy[c]
            if ox * ox + oy * oy <= bound:
                twin = False  # the offset of an earlier survivor: never nearer
                for e in range(first, k):
                    if dx[e] == ox and dy[e] == oy:
                        twin = True
                        break
                if not twin:
                    dx[k] = ox
                    dy[k] = oy
                    cand[k] = cand[c]
                    team[k] = g
                    k += 1
    return k


@_jit
def _sweep(me, ok, lo, n, team, sx, sy, m):  # pragma: no cover
    """``(sx, sy, m)``: the sums of ``me[lo:lo + n]`` added in order to ``sx``,
    ``sy``, and the rows of those that sense one (``ok``) written at
    ``team[m]`` on, branch-free (for the branch predictor, whether an agent
    senses one is a coin toss), ``m`` their end. Unsigned indices: no
    negative-index wrap in the loop."""
    u = np.uint64(m)
    for j in range(np.uint64(lo), np.uint64(lo + n)):
        sx += np.float64(me[j, 0])
        sy += np.float64(me[j, 1])
        team[u] = j
        u += np.uint64(ok[j])
    return sx, sy, np.int64(u)


@_jit
def _sweep4(me, ok, lo0, lo1, lo2, lo3, n, team, sums, ends, g):  # pragma: no cover
    """:func:`_sweep` of four teams in step over their first ``n`` agents (from
    0.0, each team's stretch of ``team`` from its ``lo``): each team's sums
    are added in its own order, so the same bits, but eight chains of additions
    are in flight instead of two. Written to ``sums[g:g + 4]`` and
    ``ends[g:g + 4]``."""
    x0 = y0 = x1 = y1 = x2 = y2 = x3 = y3 = 0.0
    u0, u1, u2, u3 = np.uint64(lo0), np.uint64(lo1), np.uint64(lo2), np.uint64(lo3)
    m0, m1, m2, m3 = u0, u1, u2, u3
    for q in range(np.uint64(n)):
        j0 = u0 + q
        j1 = u1 + q
        j2 = u2 + q
        j3 = u3 + q
        x0 += np.float64(me[j0, 0])
        y0 += np.float64(me[j0, 1])
        x1 += np.float64(me[j1, 0])
        y1 += np.float64(me[j1, 1])
        x2 += np.float64(me[j2, 0])
        y2 += np.float64(me[j2, 1])
        x3 += np.float64(me[j3, 0])
        y3 += np.float64(me[j3, 1])
        team[m0] = j0
        team[m1] = j1
        team[m2] = j2
        team[m3] = j3
        m0 += np.uint64(ok[j0])
        m1 += np.uint64(ok[j1])
        m2 += np.uint64(ok[j2])
        m3 += np.uint64(ok[j3])
    sums[g, 0] = x0
    sums[g, 1] = y0
    sums[g + 1, 0] = x1
    sums[g + 1, 1] = y1
    sums[g + 2, 0] = x2
    sums[g + 2, 1] = y2
    sums[g + 3, 0] = x3
    sums[g + 3, 1] = y3
    ends[g] = np.int64(m0)
    ends[g + 1] = np.int64(m1)
    ends[g + 2] = np.int64(m2)
    ends[g + 3] = np.int64(m3)


@_jit
def spread_indexed(
    h, cand, team, k, table, which, a, order, starts, count, n, direct, every, xy,
    valid, held, state
):  # pragma: no cover
    """``sees``: per team the candidate first in order with the least
    distance ``h`` (finite), its sensed position ``table[which[j]]`` given to every
    agent of the team (``xy`` (n, 2) by bottom row, column-major: ``relative``
    reads columns; zero and not ``valid`` for agents of teams that see none, and
    for rows of no team unless ``every``: all rows are some team's), written
    into ``xy`` and ``valid`` (the caller's, kept across ticks); ``sees``: whether
    each team sees one.

    ``held`` ((teams, 2), the table's dtype) and ``state`` ((teams,) int8: -1
    not yet written, else whether the team saw one) say what ``xy`` and
    ``valid`` hold from the last call on the same buffers: a team whose target
    is the same, bit for bit, is not written again (targets seldom move, so most
    ticks write nothing). All -1: everything is written."""
    nt = starts.shape[0]
    seen = np.zeros(nt, np.bool_)
    near = np.zeros(nt)
    pick = np.zeros(nt, np.int64)
    for c in range(k):
        g = team[c]
        if not seen[g] or h[c] < near[g]:
            seen[g] = True
            near[g] = h[c]
            pick[g] = cand[c]
    best = np.zeros((nt, 2), table.dtype)
    for g in range(nt):
        if seen[g]:
            w = a[pick[g]]
            if which.shape[0]:
                w = which[w]
            best[g, 0] = table[w, 0]
            best[g, 1] = table[w, 1]
    fresh = False
    for g in range(nt):
        fresh |= state[g] < 0
    if fresh and not every:
        xy[:, :] = 0
        valid[:] = False
    for g in range(nt):
        bx = best[g, 0]
        by = best[g, 1]
        if state[g] == (1 if seen[g] else 0) and _same(bx, held[g, 0]) and _same(
                by, held[g, 1]):
            continue  # already there
        held[g, 0] = bx
        held[g, 1] = by
        state[g] = 1 if seen[g] else 0
        lo = starts[g]
        hi = lo + count[g]
        if direct:
            xy[lo:hi, 0] = bx
            xy[lo:hi, 1] = by
            valid[lo:hi] = seen[g]
        else:
            for q in range(lo, hi):
                j = a[order[q]]
                xy[j, 0] = bx
                xy[j, 1] = by
                valid[j] = seen[g]
    return seen


@_jit
def target_indexed(
    table, which, ok, me, a, order, starts, count, direct, every, dx, dy, cand,
    team, stamp, xy, valid, held, state
):  # pragma: no cover
    """:func:`near_indexed`, then :func:`spread_indexed` in the same call when no
    team keeps more than one candidate (the usual case: a team's nearest is far
    nearer than the rest, so ``np.hypot`` could only confirm it): ``(0, sees)``.
    ``(k, None)`` with ``k >= 2``: some team keeps several, the caller takes
    ``np.hypot`` of ``dx[:k]``, ``dy[:k]`` and calls :func:`spread_indexed`;
    ``(-1, None)``: take the numpy path (as :func:`near_indexed`). The
    arguments are those two functions' (``n`` is ``len(xy)``)."""
    k = near_indexed(table, which, ok, me, a, order, starts, count, direct, dx, dy,
                     cand, team, stamp)
    if k < 0:
        return -1, None
    for c in range(1, k):
        if team[c] == team[c - 1]:
            return k, None
    # one candidate a team at most: it is its team's nearest (``dx`` stands in
    # for the distances, which no comparison then reads)
    seen = spread_indexed(dx, cand, team, k, table, which, a, order, starts, count,
                          xy.shape[0], direct, every, xy, valid, held, state)
    return 0, seen


@_jit
def _same(x, y):  # pragma: no cover
    """``x`` and ``y`` are the same float, bit for bit (signed zeros apart; NaN is
    never the same, so it is always written again)."""
    return x == y and (x != 0 or math.copysign(1.0, x) == math.copysign(1.0, y))


@_jit
def _pairwise(x, lo, n):  # pragma: no cover
    """numpy's pairwise sum of the float64 of ``x[lo:lo + n]`` (its
    ``pairwise_sum``: fewer than 8 in order from -0.0, up to 128 in eight
    interleaved sums added as ``((0+1)+(2+3))+((4+5)+(6+7))`` then the rest in
    order, more split in two at a multiple of 8 below the half), the same
    additions in the same order: the same bits, NaN and signed zeros included.
    ``lo`` and ``n`` unsigned (no negative-index wrap: the loops vectorize)."""
    if n < 8:
        res = -0.0
        for i in range(n):
            res += np.float64(x[lo + i])
        return res
    if n <= 128:
        r0 = np.float64(x[lo])
        r1 = np.float64(x[lo + _U1])
        r2 = np.float64(x[lo + _U2])
        r3 = np.float64(x[lo + _U3])
        r4 = np.float64(x[lo + _U4])
        r5 = np.float64(x[lo + _U5])
        r6 = np.float64(x[lo + _U6])
        r7 = np.float64(x[lo + _U7])
        top = lo + n - n % _U8
        q = lo + _U8
        while q < top:
            r0 += np.float64(x[q])
            r1 += np.float64(x[q + _U1])
            r2 += np.float64(x[q + _U2])
            r3 += np.float64(x[q + _U3])
            r4 += np.float64(x[q + _U4])
            r5 += np.float64(x[q + _U5])
            r6 += np.float64(x[q + _U6])
            r7 += np.float64(x[q + _U7])
            q += _U8
        res = ((r0 + r1) + (r2 + r3)) + ((r4 + r5) + (r6 + r7))
        while q < lo + n:
            res += np.float64(x[q])
            q += _U1
        return res
    half = n // _U2
    half -= half % _U8
    return _pairwise(x, lo, half) + _pairwise(x, lo + half, n - half)


@_jit
def _extreme(x, lo, n, larger):  # pragma: no cover
    """``(value, clean)``: the max (``larger``) or min of ``x[lo:lo + n]`` as a
    float64, compared in ``x``'s own dtype (exact: float64 keeps the order),
    in eight interleaved runs, and whether that is numpy's
    (``np.maximum.reduceat``'s of the float64 values) whatever its order: no
    NaN among them, and no -0.0 when a zero wins (one of +0.0 and -0.0 would
    win by the order of comparisons)."""
    b0 = b1 = b2 = b3 = b4 = b5 = b6 = b7 = x[lo]
    odd = False
    top = lo + n - n % _U8
    q = lo
    while q < top:
        v0 = x[q]
        v1 = x[q + _U1]
        v2 = x[q + _U2]
        v3 = x[q + _U3]
        v4 = x[q + _U4]
        v5 = x[q + _U5]
        v6 = x[q + _U6]
        v7 = x[q + _U7]
        if larger:
            b0 = v0 if v0 > b0 else b0
            b1 = v1 if v1 > b1 else b1
            b2 = v2 if v2 > b2 else b2
            b3 = v3 if v3 > b3 else b3
            b4 = v4 if v4 > b4 else b4
            b5 = v5 if v5 > b5 else b5
            b6 = v6 if v6 > b6 else b6
            b7 = v7 if v7 > b7 else b7
        else:
            b0 = v0 if v0 < b0 else b0
            b1 = v1 if v1 < b1 else b1
            b2 = v2 if v2 < b2 else b2
            b3 = v3 if v3 < b3 else b3
            b4 = v4 if v4 < b4 else b4
            b5 = v5 if v5 < b5 else b5
            b6 = v6 if v6 < b6 else b6
            b7 = v7 if v7 < b7 else b7
        odd |= (v0 != v0) | (v1 != v1) | (v2 != v2) | (v3 != v3) | (v4 != v4) | (
            v5 != v5) | (v6 != v6) | (v7 != v7)  # NaN
        q += _U8
    while q < lo + n:
        v = x[q]
        if larger:
            b0 = v if v > b0 else b0
        else:
            b0 = v if v < b0 else b0
        odd |= v != v
        q += _U1
    if larger:
        b0 = b1 if b1 > b0 else b0
        b2 = b3 if b3 > b2 else b2
        b4 = b5 if b5 > b4 else b4
        b6 = b7 if b7 > b6 else b6
        b0 = b2 if b2 > b0 else b0
        b4 = b6 if b6 > b4 else b4
        b0 = b4 if b4 > b0 else b0
    else:
        b0 = b1 if b1 < b0 else b0
        b2 = b3 if b3 < b2 else b2
        b4 = b5 if b5 < b4 else b4
        b6 = b7 if b7 < b6 else b6
        b0 = b2 if b2 < b0 else b0
        b4 = b6 if b6 < b4 else b4
        b0 = b4 if b4 < b0 else b0
    odd |= b0 != b0  # the first value NaN
    if not odd and b0 == 0:  # a zero wins: is there a -0.0 among them?
        for i in range(n):
            v = x[lo + i]
            odd |= (v == 0) & (math.copysign(1.0, v) < 0)
    return np.float64(b0), not odd


_U1 = np.uint64(1)
_U2 = np.uint64(2)
_U3 = np.uint64(3)
_U4 = np.uint64(4)
_U5 = np.uint64(5)
_U6 = np.uint64(6)
_U7 = np.uint64(7)
_U8 = np.uint64(8)


@_jit
def _count_done(done, lo, n):  # pragma: no cover
    """The raised flags of ``done[lo:lo + n]`` (unsigned: vectorizes)."""
    c = 0
    for i in range(n):
        c += 1 if done[lo + i] else 0
    return c


@_jit
def aggregates(x, stats, at, starts, sizes, out, done):  # pragma: no cover
    """The teams' aggregates of one member column ``x`` (float32 or float64):
    statistic ``stats[i]`` (0 mean, 1 min, 2 max, 3 fraction) written to
    ``out[g, at[i]]`` for team ``g`` (rows ``starts[g]:starts[g] + sizes[g]``),
    and, when ``done`` is not empty, the fraction of its raised flags to
    ``out[g, 0]`` (an integer count divided by the size). True, or False when a
    min or max met a NaN or a -0.0 (numpy's order of comparisons would then
    decide which bits come out: the caller takes numpy for the aggregates; the
    done fractions are written).

    The same operations as numpy's on the float64 of each value (exact): the
    mean ``np.add.reduceat``'s (the first value, then :func:`_pairwise` of the
    rest) divided by the size; min and max by comparisons (with neither NaN
    nor -0.0 any order gives the same bits); the fraction a count of ``x > 0``
    divided by the size (sums of 0.0 and 1.0 are exact in any order)."""
    nt = starts.shape[0]
    if done.shape[0]:
        for g in range(nt):
            c = _count_done(done, np.uint64(starts[g]), np.uint64(sizes[g]))
            out[g, 0] = np.float64(c) / np.float64(sizes[g])
    for g in range(nt):  # team by team: its rows stay in cache for each statistic
        lo = np.uint64(starts[g])
        n = np.uint64(sizes[g])
        size = np.float64(sizes[g])
        for i in range(stats.shape[0]):
            s = stats[i]
            col = at[i]
            if s == 0:
                out[g, col] = (np.float64(x[lo]) + _pairwise(x, lo + _U1, n - _U1)
                               ) / size
            elif s == 3:
                c = 0
                for q in range(n):
                    c += 1 if x[lo + q] > 0 else 0
                out[g, col] = np.float64(c) / size
            else:
                v, clean = _extreme(x, lo, n, s == 2)
                if not clean:
                    return False
                out[g, col] = v
    return True
