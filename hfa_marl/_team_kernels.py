"""The team target's compiled loops (numba), imported by :mod:`hfa_marl.controllers`
the first time a team builds a target: teams without targets never load numba.

:meth:`hfa_marl.controllers.Team._team_target` picks, per team, of the targets its
agents sense the one nearest to the team's centroid, by ``np.hypot`` of the float64
offsets (first in team order on ties). Done with numpy that is some twenty passes
over all agents; here it is two loops around one small ``np.hypot``:

1. :func:`near_indexed` (:func:`near_candidates` for (n, 2) positions), one team
   at a time: one pass over its agents for the centroid (float64 sums in the
   agents' order from 0.0, as ``np.bincount`` with weights adds them, divided by
   the count) and the agents that sense a target; then, of those, with the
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

:func:`done_fraction` counts the members' done flags per team (the teams' first
column) in one pass.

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

    One team at a time. One pass over its agents: the centroid's sums (from 0.0
    in the agents' order, as ``np.bincount`` with weights adds them, then divided
    by the count) and, branch-free (for the branch predictor, whether an agent
    senses one is a coin toss), the agents that sense one, each written at
    ``k``, which advances only for those that do. Then one pass over those: with
    an index, only the first of the team to sense a row of ``table`` counts (its
    offsets are the others'; of equal offsets only the first can win a tie);
    each one's squared distance, kept only while within the prune's bound of the
    least so far (the least only falls, so whatever the final bound keeps is
    kept). Last, the final bound over the few kept, and of equal offsets the
    first. ``stamp`` (with an index; int64, ``len(table) + 1``, zeros at first,
    kept across calls): ``stamp[0]`` a counter, ``stamp[1 + w]`` the last tag
    that counted row ``w``, one fresh tag per team and call (never cleared).
    ``dx``, ``dy``, ``cand``, ``team``: scratch of ``len(a)`` each (a team keeps
    its own: fresh ones a tick cost page faults)."""
    nt = starts.shape[0]
    indexed = which.shape[0] > 0
    nrows = table.shape[0]
    rows = nrows > 0
    base = stamp[0] if indexed else 0
    if indexed:
        stamp[0] = base + nt  # this call's tags: base + 1 ... base + nt
    k = 0
    for g in range(nt):
        lo = starts[g]
        hi = lo + count[g]
        first = k
        sx = 0.0
        sy = 0.0
        if direct:
            for j in range(lo, hi):
                sx += np.float64(me[j, 0])
                sy += np.float64(me[j, 1])
                cand[k] = j
                # read in order here (the prefetcher's pace), not gathered later
                team[k] = which[j] if indexed else j
                k += 1 if ok[j] and rows else 0
        else:
            for q in range(lo, hi):
                i = order[q]
                j = a[i]
                sx += np.float64(me[j, 0])
                sy += np.float64(me[j, 1])
                cand[k] = i
                team[k] = which[j] if indexed else j
                k += 1 if ok[j] and rows else 0
        cxg = sx / np.float64(count[g])
        cyg = sy / np.float64(count[g])
        tag = base + g + 1
        least = np.inf
        kept = first
        for c in range(first, k):
            w = team[c]
            if w < 0 or w >= nrows:
                return -1
            if indexed:
                if stamp[1 + w] == tag:
                    continue
                stamp[1 + w] = tag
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
def _same(x, y):  # pragma: no cover
    """``x`` and ``y`` are the same float, bit for bit (signed zeros apart; NaN is
    never the same, so it is always written again)."""
    return x == y and (x != 0 or math.copysign(1.0, x) == math.copysign(1.0, y))


@_jit
def done_fraction(done, starts, sizes, out):  # pragma: no cover
    """``out[g, 0]``: the fraction of team ``g``'s flags ``done[starts[g]:
    starts[g] + sizes[g]]`` that are raised, an integer count divided by the size
    (as ``np.add.reduceat(done, starts, dtype=np.intp) / sizes``: float64 of
    both, one division)."""
    for g in range(starts.shape[0]):
        lo = starts[g]
        c = 0
        for q in range(lo, lo + sizes[g]):
            c += 1 if done[q] else 0
        out[g, 0] = np.float64(c) / np.float64(sizes[g])
