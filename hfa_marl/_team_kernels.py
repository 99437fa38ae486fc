"""The team target's compiled loops (numba), imported by :mod:`hfa_marl.controllers`
the first time a team builds a target: teams without targets never load numba.

:meth:`hfa_marl.controllers.Team._team_target` picks, per team, of the targets its
agents sense the one nearest to the team's centroid, by ``np.hypot`` of the float64
offsets (first in team order on ties). Done with numpy that is some twenty passes
over all agents; here it is two loops around one small ``np.hypot``:

1. :func:`near_indexed` (:func:`near_candidates` for (n, 2) positions): the
   centroids (float64 sums in the agents' order from
   0.0, as ``np.bincount`` with weights adds them, divided by the counts), every
   sensing agent's offset from its team's centroid, and the squared distance
   ``s = dx*dx + dy*dy`` only to *prune*: a candidate whose ``s`` exceeds its
   team's least by more than a relative ``2**-40`` is farther by far more than
   ``np.hypot``'s error (under an ulp) and its rounding of ``s``, so it can neither
   be nor tie the nearest. The survivors (usually one a team), in team order, keep
   their exact float64 offsets; of equal offsets (members seeing the same patch)
   only the first survives, as only it can win a tie.
2. the caller takes ``np.hypot`` of the survivors' offsets (numpy's, so distances
   are bit for bit the reference's: no libm call is compiled here);
3. :func:`spread_indexed` (:func:`spread`): the first least distance per team,
   and every agent's copy of its team's target (position, validity).

The indexed forms read what each agent senses through the world's own index
(``table[which[j]]``: the patches and each agent's nearest) instead of an (n, 2)
table built a tick (the world's ``relative`` for many agents is compiled beside
the neighbour grid, in ``envs/_grid_kernels.py``). Only ``+ - * /``, ``sqrt`` and
comparisons are compiled (fastmath off), so the centroids and offsets are the
numpy formulas' bits. A non-finite ``s`` (a position or centroid
that is not finite, or an overflow) makes :func:`near_candidates` return -1: the
caller then takes the numpy path (``Team._team_target_numpy``, also the
reference the tests hold this to), whose NaN rules apply. Positions must be
float32 or float64 (else the caller takes numpy).
"""

from __future__ import annotations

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
    """:func:`near_indexed` of (n, 2) sensed positions ``pos``."""
    m = a.shape[0]
    return near_indexed(
        pos,
        _NO_INDEX,
        ok,
        me,
        a,
        order,
        starts,
        count,
        direct,
        np.empty(m),
        np.empty(m),
        np.empty(m, np.int64),
        np.empty(m, np.int64),
    )


@_jit
def spread(
    h, cand, team, k, pos, a, order, starts, count, n, direct, every
):  # pragma: no cover
    """:func:`spread_indexed` of (n, 2) sensed positions ``pos``."""
    return spread_indexed(
        h,
        cand,
        team,
        k,
        pos,
        _NO_INDEX,
        a,
        order,
        starts,
        count,
        n,
        direct,
        every,
        np.empty((2, n), pos.dtype).T,
        np.empty(n, np.bool_),
    )


@_jit
def near_indexed(
    table, which, ok, me, a, order, starts, count, direct, dx, dy, cand, team
):  # pragma: no cover
    """``(k, dx, dy, cand, team)``: of the agents ``a`` that sense a target
    (``ok``, by bottom row; row ``j`` senses ``table[which[j]]``, the world's own
    index of what it senses, so no (n, 2) table is built; ``which`` empty:
    ``table[j]``), the ``k`` that may be nearest to their team's centroid, in
    team order: their float64 offsets from it (``pos - centre``), their index
    into ``a`` and their team. Team ``g``'s agents are
    ``a[order[starts[g]:starts[g] + count[g]]]``, in the order they are summed and
    tie-broken (``direct``: ``a`` and ``order`` are the identity, skip them).
    ``k == -1``: a squared distance is not finite (take the numpy path).

    One team at a time, so that the least distance stays in a register.
    ``dx``, ``dy``, ``cand``, ``team``: scratch of ``len(a)`` each, written and
    returned (a team keeps its own: fresh ones a tick cost page faults)."""
    nt = starts.shape[0]
    cx, cy = _centroids(me, a, order, starts, count, direct)
    indexed = which.shape[0] > 0
    nrows = table.shape[0]
    rows = nrows > 0
    k = 0
    for g in range(nt):
        lo = starts[g]
        hi = lo + count[g]
        least = np.inf
        first = k
        bad = False
        cxg = cx[g]
        cyg = cy[g]
        # the agents that sense one, branch-free (for the branch predictor,
        # whether an agent senses one is a coin toss): each is written at ``k``,
        # which advances only for those that do; then their offsets
        for q in range(lo, hi):
            cand[k] = q if direct else order[q]
            k += 1 if ok[q if direct else a[order[q]]] and rows else 0
        for c in range(first, k):
            i = cand[c]
            j = i if direct else a[i]
            w = which[j] if indexed else j
            ox = np.float64(table[w, 0]) - cxg
            oy = np.float64(table[w, 1]) - cyg
            s = ox * ox + oy * oy
            bad |= not s <= 1.7e308  # NaN or inf
            least = min(least, s)
            dx[c] = ox
            dy[c] = oy
        if bad:
            return -1, dx, dy, cand, team
        bound = least * (1.0 + MARGIN) + FLOOR
        kept = first
        for c in range(first, k):
            ox = dx[c]
            oy = dy[c]
            if ox * ox + oy * oy <= bound:
                twin = False  # the offset of an earlier survivor: never nearer
                for e in range(first, kept):
                    if dx[e] == ox and dy[e] == oy:
                        twin = True
                        break
                if not twin:
                    dx[kept] = ox
                    dy[kept] = oy
                    cand[kept] = cand[c]
                    team[kept] = g
                    kept += 1
        k = kept
    return k, dx, dy, cand, team


@_jit
def _centroids(me, a, order, starts, count, direct):  # pragma: no cover
    """Each team's centroid: float64 sums from 0.0 in the agents' order (as
    ``np.bincount`` with weights adds them), divided by the count. Two teams at
    a time: each sum is a chain of dependent additions, and two chains overlap
    (the order within each team is kept, so the bits are the same)."""
    nt = starts.shape[0]
    cx = np.empty(nt)
    cy = np.empty(nt)
    for g in range(0, nt - 1, 2):
        lo0 = starts[g]
        lo1 = starts[g + 1]
        n0 = count[g]
        n1 = count[g + 1]
        both = min(n0, n1)
        x0 = 0.0
        y0 = 0.0
        x1 = 0.0
        y1 = 0.0
        for q in range(both):
            j0 = lo0 + q if direct else a[order[lo0 + q]]
            j1 = lo1 + q if direct else a[order[lo1 + q]]
            x0 += np.float64(me[j0, 0])
            y0 += np.float64(me[j0, 1])
            x1 += np.float64(me[j1, 0])
            y1 += np.float64(me[j1, 1])
        for q in range(both, n0):
            j0 = lo0 + q if direct else a[order[lo0 + q]]
            x0 += np.float64(me[j0, 0])
            y0 += np.float64(me[j0, 1])
        for q in range(both, n1):
            j1 = lo1 + q if direct else a[order[lo1 + q]]
            x1 += np.float64(me[j1, 0])
            y1 += np.float64(me[j1, 1])
        cx[g] = x0 / np.float64(n0)
        cy[g] = y0 / np.float64(n0)
        cx[g + 1] = x1 / np.float64(n1)
        cy[g + 1] = y1 / np.float64(n1)
    if nt % 2:
        g = nt - 1
        lo = starts[g]
        x0 = 0.0
        y0 = 0.0
        for q in range(lo, lo + count[g]):
            j = q if direct else a[order[q]]
            x0 += np.float64(me[j, 0])
            y0 += np.float64(me[j, 1])
        cx[g] = x0 / np.float64(count[g])
        cy[g] = y0 / np.float64(count[g])
    return cx, cy


@_jit
def spread_indexed(
    h, cand, team, k, table, which, a, order, starts, count, n, direct, every, xy, valid
):  # pragma: no cover
    """``(xy, valid, sees)``: per team the candidate first in order with the least
    distance ``h`` (finite), its sensed position ``table[which[j]]`` given to every
    agent of the team (``xy`` (n, 2) by bottom row, column-major: ``relative``
    reads columns; zero and not ``valid`` for agents of teams that see none, and
    for rows of no team unless ``every``: all rows are some team's), written
    into ``xy`` and ``valid`` (the caller's, kept across ticks)."""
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
    if not every:
        xy[:, :] = 0
        valid[:] = False
    for g in range(nt):
        bx = best[g, 0]
        by = best[g, 1]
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
    return xy, valid, seen
