"""The team target's compiled loops (numba), imported by :mod:`hfa_marl.controllers`
the first time a team builds a target: teams without targets never load numba.

:meth:`hfa_marl.controllers.Team._team_target` picks, per team, of the targets its
agents sense the one nearest to the team's centroid, by ``np.hypot`` of the float64
offsets (first in team order on ties). Done with numpy that is some twenty passes
over all agents; here it is two loops around one small ``np.hypot``:

1. :func:`near_candidates`: the centroids (float64 sums in the agents' order from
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
3. :func:`spread`: the first least distance per team, and every agent's copy of
   its team's target (position, validity).

Only ``+ - * /`` and comparisons are compiled (fastmath off), so the centroids and
offsets are the numpy formulas' bits. A non-finite ``s`` (a position or centroid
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


@_jit
def near_candidates(pos, ok, me, a, order, starts, count, direct):  # pragma: no cover
    """``(k, dx, dy, cand, team)``: of the agents ``a`` that sense a target
    (``ok``, by bottom row), the ``k`` that may be nearest to their team's
    centroid, in team order: their float64 offsets from it (``pos - centre``),
    their index into ``a`` and their team. Team ``g``'s agents are
    ``a[order[starts[g]:starts[g] + count[g]]]``, in the order they are summed and
    tie-broken (``direct``: ``a`` and ``order`` are the identity, skip them).
    ``k == -1``: a squared distance is not finite (take the numpy path).

    One team at a time, so that the sums and the least distance stay in registers
    (a running total in memory costs a store-to-load round trip an agent)."""
    m = a.shape[0]
    dx = np.empty(m)
    dy = np.empty(m)
    cand = np.empty(m, np.int64)
    team = np.empty(m, np.int64)
    k = 0
    for g in range(starts.shape[0]):
        lo = starts[g]
        hi = lo + count[g]
        sx = 0.0
        sy = 0.0
        for q in range(lo, hi):
            j = q if direct else a[order[q]]
            sx += np.float64(me[j, 0])
            sy += np.float64(me[j, 1])
        cx = sx / np.float64(count[g])
        cy = sy / np.float64(count[g])
        least = np.inf
        first = k
        for q in range(lo, hi):
            i = q if direct else order[q]
            j = q if direct else a[i]
            if ok[j]:
                ox = np.float64(pos[j, 0]) - cx
                oy = np.float64(pos[j, 1]) - cy
                s = ox * ox + oy * oy
                if not s <= 1.7e308:  # NaN or inf
                    return -1, dx, dy, cand, team
                least = min(least, s)
                dx[k] = ox
                dy[k] = oy
                cand[k] = i
                k += 1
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
def spread(h, cand, team, k, pos, a, order, starts, count, n, direct, every
           ):  # pragma: no cover
    """``(xy, valid, sees)``: per team the candidate first in order with the least
    distance ``h`` (finite), its sensed position given to every agent of the team
    (``xy`` (n, 2) by bottom row, column-major: ``relative`` reads columns; zero
    and not ``valid`` for agents of teams that see none, and for rows of no team
    unless ``every``: all rows are some team's)."""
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
    best = np.zeros((nt, 2), pos.dtype)
    for g in range(nt):
        if seen[g]:
            j = a[pick[g]]
            best[g, 0] = pos[j, 0]
            best[g, 1] = pos[j, 1]
    xy = np.empty((2, n), pos.dtype).T
    valid = np.empty(n, np.bool_)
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

