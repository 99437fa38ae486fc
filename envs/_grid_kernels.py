"""The neighbour grid's compiled loops (numba), imported when a world first needs
agents to meet (numba itself every world loads: its step and observation are
compiled, :mod:`hfa_marl.envs._world_kernels`).

Every kernel works on points sorted by cell (:func:`bin_cells`, a stable counting
sort: by cell row-major, then by index), so the candidates of a point are a few
contiguous runs of memory. Cells are at least as wide as the radius asked for, so
the 3 x 3 block of cells around a point holds every point within the radius; the
pair kernels visit each pair once (a point's own cell after it, the next cell of
its row, and three cells of the next row).

Only ``+ - * /``, ``sqrt`` and comparisons of float32 values are used, which IEEE
754 rounds the same way in numpy and in LLVM (fastmath is off, so no fused
multiply-adds): squared distances are bit for bit ``dx*dx + dy*dy`` of the float32
coordinates, whichever end of a pair asks.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

_jit = nb.njit(cache=True, nogil=True)


@_jit
def _cell(xi, yi, scale, nc):  # pragma: no cover - compiled
    """The cell (row-major) of a point; binned in float64, clamped to the grid."""
    cx = int(np.float64(xi) * scale)
    cy = int(np.float64(yi) * scale)
    cx = min(max(cx, 0), nc - 1)
    cy = min(max(cy, 0), nc - 1)
    return cy * nc + cx


@_jit
def bin_cells(x, y, size, nc, want_rank, u, v):  # pragma: no cover - compiled
    """``(order, rank, xs, ys, bounds, us, vs)``: the points sorted by cell
    (stable; int32), each point's position in that order (``want_rank``; else
    empty),
    their coordinates in that order, the start of each cell's run (``nc*nc +
    1``), and two more per-point arrays ``u, v`` carried into that order (empty
    if they are): a scatter in the same pass costs less than a gather after.

    The counts go two slots up, so that after their prefix sum ``b[c + 1]`` is
    cell ``c``'s start, which the scatter then advances to its end, the next
    cell's start: ``b[:-1]`` ends as the bounds, without a copy to fill from or
    a stored cell per point (recomputed: cheaper than the memory)."""
    n = x.shape[0]
    scale = nc / size
    ncell = nc * nc
    carry = u.shape[0] == n and n > 0
    # int32 (n < 2**31): the random accesses here cost by the cache line
    b = np.zeros(ncell + 2, np.int32)
    for i in range(n):
        b[_cell(x[i], y[i], scale, nc) + 2] += 1
    for c in range(ncell):
        b[c + 2] += b[c + 1]
    order = np.empty(n, np.int32)
    rank = np.empty(n if want_rank else 0, np.int32)
    xs = np.empty(n, np.float32)
    ys = np.empty(n, np.float32)
    us = np.empty(n if carry else 0, u.dtype)
    vs = np.empty(n if carry else 0, v.dtype)
    for i in range(n):
        xi = x[i]
        yi = y[i]
        c = _cell(xi, yi, scale, nc) + 1
        k = b[c]
        b[c] = k + 1
        order[k] = i
        if want_rank:
            rank[i] = k
        xs[k] = xi
        ys[k] = yi
        if carry:
            us[k] = u[i]
            vs[k] = v[i]
    return order, rank, xs, ys, b[: ncell + 1], us, vs


@_jit
def _forward_runs(bounds, nc, c):  # pragma: no cover - compiled
    """The two runs of cells a point of cell ``c`` pairs forward with: the rest
    of its row's next cell (to be joined to the own cell's tail) and the three
    cells of the next row. Returns ``(own_end, next_lo, next_hi)``."""
    qy = c // nc
    qx = c - qy * nc
    own_end = bounds[c + 2] if qx + 1 < nc else bounds[c + 1]
    if qy + 1 < nc:
        row = (qy + 1) * nc
        r0 = bounds[row + max(qx - 1, 0)]
        r1 = bounds[row + min(qx + 1, nc - 1) + 1]
    else:
        r0 = 0
        r1 = 0
    return own_end, r0, r1


@_jit
def _fold_hits(q, xi, yi, hp, bits, h, acc, key, xs, ys, order):  # pragma: no cover
    """Count point ``q``'s ``h`` hits ``hp`` (sorted positions, squared distances'
    bits ``bits``) for both ends: the counts, the sums of x and y, the nearest."""
    oq = np.int64(order[q])
    bq = key[q, 3]
    ax = 0.0
    ay = 0.0
    for t in range(h):
        p = hp[t]
        ax += xs[p]
        ay += ys[p]
        acc[p, 0] += 1.0
        acc[p, 1] += xi
        acc[p, 2] += yi
        kp = np.int64(bits[t]) << 32
        key[p, 3] = min(key[p, 3], kp | oq)
        bq = min(bq, kp | order[p])
    acc[q, 0] += h
    acc[q, 1] += ax
    acc[q, 2] += ay
    key[q, 3] = bq


@_jit
def _crowd_pass(order, xs, ys, bounds, nc, r2):  # pragma: no cover - compiled
    """The pair pass of the crowd senses: for every point (sorted order), one row
    of how many others lie within ``d2 <= r2``, the float64 sums of their x and y
    (added in the order the pairs are met), and the nearest of them, a key in the
    row's int64 view (``big`` if none). Returns the rows and that view.

    Each pair is met once and counts for both ends. A point's candidates are
    first only tested, the hits written to a scratch list without a branch (a
    branch per pair, taken a third of the time at random, cost a third of the
    pass); the updates then loop over the hits alone, one row (cache line) per
    hit. The nearest is a running minimum of one key per pair, ``d2``'s bits (a
    float32 >= 0 orders as its bits do) above the other end's index, so ties go
    to the lower index in the same comparison.

    Two points of a cell are tested together (the second's candidates are the
    first's but the second itself): one loop over the runs for both. Tests only
    read positions, so the updates, first point's then second's, come in the
    same order as one point at a time."""
    n = xs.shape[0]
    big = np.int64(0x7FFFFFFFFFFFFFFF)
    acc = np.empty((n, 4))
    key = acc.view(np.int64)
    for q in range(n):  # one pass: zeros, and no nearest yet
        acc[q, 0] = 0.0
        acc[q, 1] = 0.0
        acc[q, 2] = 0.0
        key[q, 3] = big
    m = max(n, 1)
    hp1 = np.empty(m, np.int32)
    hd1 = np.empty(m, np.float32)
    hp2 = np.empty(m, np.int32)
    hd2 = np.empty(m, np.float32)
    b1 = hd1.view(np.int32)
    b2 = hd2.view(np.int32)
    for c in range(nc * nc):
        a0 = bounds[c]
        a1 = bounds[c + 1]
        if a0 == a1:
            continue
        own_end, r0, r1 = _forward_runs(bounds, nc, c)
        q = a0
        while q < a1:
            x1 = xs[q]
            y1 = ys[q]
            if q + 1 < a1:
                q2 = q + 1
                x2 = xs[q2]
                y2 = ys[q2]
                dx = x2 - x1
                dy = y2 - y1
                d = dx * dx + dy * dy
                hp1[0] = q2
                hd1[0] = d
                h1 = 1 if d <= r2 else 0
                h2 = 0
                for seg in range(2):
                    lo = q2 + 1 if seg == 0 else r0
                    hi = own_end if seg == 0 else r1
                    for p in range(lo, hi):
                        xp = xs[p]
                        yp = ys[p]
                        ex = xp - x1
                        ey = yp - y1
                        e = ex * ex + ey * ey
                        fx = xp - x2
                        fy = yp - y2
                        f = fx * fx + fy * fy
                        hp1[h1] = p
                        hd1[h1] = e
                        h1 += e <= r2
                        hp2[h2] = p
                        hd2[h2] = f
                        h2 += f <= r2
                _fold_hits(q, x1, y1, hp1, b1, h1, acc, key, xs, ys, order)
                _fold_hits(q2, x2, y2, hp2, b2, h2, acc, key, xs, ys, order)
                q += 2
            else:
                h1 = 0
                for seg in range(2):
                    lo = q + 1 if seg == 0 else r0
                    hi = own_end if seg == 0 else r1
                    for p in range(lo, hi):
                        ex = xs[p] - x1
                        ey = ys[p] - y1
                        e = ex * ex + ey * ey
                        hp1[h1] = p
                        hd1[h1] = e
                        h1 += e <= r2
                _fold_hits(q, x1, y1, hp1, b1, h1, acc, key, xs, ys, order)
                q += 1
    return acc, key


@_jit
def crowd_nearest(order, xs, ys, bounds, nc, r2):  # pragma: no cover - compiled
    """For every point, one float64 row (original order): how many others lie
    within ``d2 <= r2``, the sums of their x and y, and the nearest of them
    (original index, -1 if none; a tie in distance goes to the lower index)."""
    n = xs.shape[0]
    big = np.int64(0x7FFFFFFFFFFFFFFF)
    acc, key = _crowd_pass(order, xs, ys, bounds, nc, r2)
    # one row per agent: a scatter to original order costs a miss per row,
    # not one per output array
    out = np.empty((n, 4))
    for q in range(n):
        i = order[q]
        out[i, 0] = acc[q, 0]
        out[i, 1] = acc[q, 1]
        out[i, 2] = acc[q, 2]
        out[i, 3] = -1 if key[q, 3] == big else key[q, 3] & 0xFFFFFFFF
    return out


@_jit
def agent_columns(
    order, rank, xs, ys, bounds, nc, size, r2, rings, l2, limit, x, y, c, s, far, out
):  # pragma: no cover - compiled
    """The crowd senses of :func:`_crowd_pass` (the points with nobody within
    ``r2`` search rings for their nearest within ``l2`` when ``rings``), and the
    world's five agent columns from them, written into ``out`` (5, n) float32:
    what ``ForagingWorld._agent_columns`` computed in numpy but the arctangents.
    ``out[1]`` and ``out[4]`` get the rotated x of the target (the heading's
    frame), and the returned ``ly_near``, ``ly_crowd`` its y, for ``arctan2``.

    Returns ``(j, count, cx, cy, ly_near, ly_crowd)``; ``j, count, cx, cy`` as
    :func:`hfa_marl.envs.grid.senses` gives them. The final pass runs in original
    order (``rank`` maps it to the sorted rows): one row gathered per agent,
    sequential reads and writes of everything else."""
    n = xs.shape[0]
    big = np.int64(0x7FFFFFFFFFFFFFFF)
    acc, key = _crowd_pass(order, xs, ys, bounds, nc, r2)
    lone = np.empty(1, np.int64)  # a point with nobody within r2 (rings: rare)
    j = np.empty(n, np.int64)
    count = np.empty(n, np.int64)
    cx = np.empty(n)
    cy = np.empty(n)
    ly_near = np.empty(n, np.float32)
    ly_crowd = np.empty(n, np.float32)
    one = np.float32(1.0)
    zero = np.float32(0.0)
    nan = np.nan
    for i in range(n):
        q = rank[i]
        xi = x[i]
        yi = y[i]
        ci = c[i]
        si = s[i]
        # nearest-agent: distance and heading-frame offset (as _target)
        kq = key[q, 3]
        if kq != big:
            ji = kq & 0xFFFFFFFF
        elif rings:
            lone[0] = i
            found, _ = ring_nearest(
                order, xs, ys, bounds, nc, size, x, y, lone, l2, limit
            )
            ji = found[0]
        else:
            ji = -1
        j[i] = ji
        if ji >= 0:
            dx = x[ji] - xi
            dy = y[ji] - yi
            out[0, i] = np.sqrt(dx * dx + dy * dy)
            out[1, i] = dx * ci + dy * si
            ly_near[i] = dy * ci - dx * si
        else:  # arctan2(0, 1) is the 0.0 of a target nothing senses
            out[0, i] = far
            out[1, i] = one
            ly_near[i] = zero
        # agents-near-me and the crowd's centroid
        k = np.int64(acc[q, 0])
        count[i] = k
        out[2, i] = np.float32(k)
        if k > 0:
            mx = acc[q, 1] / k
            my = acc[q, 2] / k
            cx[i] = mx
            cy[i] = my
            dx = np.float32(mx) - xi
            dy = np.float32(my) - yi
            out[3, i] = np.sqrt(dx * dx + dy * dy)
            out[4, i] = dx * ci + dy * si
            ly_crowd[i] = dy * ci - dx * si
        else:
            cx[i] = nan
            cy[i] = nan
            out[3, i] = far
            out[4, i] = one
            ly_crowd[i] = zero
    return j, count, cx, cy, ly_near, ly_crowd


@_jit
def _scan(p0, p1, me, xi, yi, xs, ys, order, l2, bd, bj):  # pragma: no cover
    """Fold the run ``p0 .. p1`` of sorted points (but point ``me``, an original
    index) into the nearest so far."""
    for p in range(p0, p1):
        dx = xs[p] - xi
        dy = ys[p] - yi
        d2 = dx * dx + dy * dy
        if d2 <= l2:
            op = order[p]
            if op == me:
                continue
            if d2 < bd or (d2 == bd and op < bj):
                bd = d2
                bj = op
    return bd, bj


@_jit
def ring_nearest(
    order, xs, ys, bounds, nc, size, x, y, queries, l2, limit
):  # pragma: no cover
    """The nearest other point of each point ``queries`` (original indices) with
    ``d2 <= l2``: rings of cells outward from the point's own, until every point
    not yet seen must be farther than the best found (or than ``limit``), or the
    grid ends. A tie in distance goes to the lower index."""
    m = queries.shape[0]
    inf = np.float32(np.inf)
    out_j = np.full(m, -1, np.int64)
    out_d = np.full(m, inf, np.float32)
    scale = nc / size
    cell = size / nc
    for t in range(m):
        q = queries[t]
        xi = x[q]
        yi = y[q]
        qx = min(max(int(np.float64(xi) * scale), 0), nc - 1)
        qy = min(max(int(np.float64(yi) * scale), 0), nc - 1)
        bd = inf
        bj = -1
        ring = 0
        while True:
            y_lo = qy - ring
            y_hi = qy + ring
            x_lo = max(qx - ring, 0)
            x_hi = min(qx + ring, nc - 1)
            for row in range(max(y_lo, 0), min(y_hi, nc - 1) + 1):
                base = row * nc
                if row == y_lo or row == y_hi:  # the ring's whole top or bottom
                    runs = ((x_lo, x_hi), (1, 0))
                else:  # only its two side cells
                    runs = ((qx - ring, qx - ring), (qx + ring, qx + ring))
                for c0, c1 in runs:
                    if c0 < 0 or c1 >= nc or c0 > c1:
                        continue
                    bd, bj = _scan(
                        bounds[base + c0],
                        bounds[base + c1 + 1],
                        q,
                        xi,
                        yi,
                        xs,
                        ys,
                        order,
                        l2,
                        bd,
                        bj,
                    )
            # every point outside the rings seen so far is at least this far
            beyond = ring * cell * (1.0 - 1e-6)
            if bj >= 0 and math.sqrt(np.float64(bd)) < beyond:
                break
            if beyond > limit or ring >= nc:
                break
            ring += 1
        out_j[t] = bj
        out_d[t] = bd
    return out_j, out_d


@_jit
def pairs_within(order, xs, ys, bounds, nc, lim2, by_rank):  # pragma: no cover
    """Every pair of points with ``d2 < lim2`` (strictly), once each: as original
    indices ``(i, j)`` with ``i < j``, or (``by_rank``) as positions in the sorted
    order (neighbours in memory, for the loops that follow). int32: a pair list
    is write-bound, and half the bytes is half the time."""
    n = xs.shape[0]
    cap = max(1024, 2 * n)
    pi = np.empty(cap, np.int32)
    pj = np.empty(cap, np.int32)
    k = 0
    for c in range(nc * nc):
        a0 = bounds[c]
        a1 = bounds[c + 1]
        if a0 == a1:
            continue
        own_end, r0, r1 = _forward_runs(bounds, nc, c)
        for q in range(a0, a1):
            xi = xs[q]
            yi = ys[q]
            room = (own_end - q) + (r1 - r0)
            if k + room > cap:  # room for all of q's candidates: no check per pair
                cap = 2 * cap + room
                pi = _grow(pi, k, cap)
                pj = _grow(pj, k, cap)
            for seg in range(2):
                lo = q + 1 if seg == 0 else r0
                hi = own_end if seg == 0 else r1
                for p in range(lo, hi):
                    dx = xs[p] - xi
                    dy = ys[p] - yi
                    pi[k] = q
                    pj[k] = p
                    k += (dx * dx + dy * dy) < lim2
    if not by_rank:
        for t in range(k):
            a = order[pi[t]]
            b = order[pj[t]]
            pi[t] = min(a, b)
            pj[t] = max(a, b)
    return pi[:k].copy(), pj[:k].copy()


@_jit
def _grow(a, k, cap):  # pragma: no cover - compiled
    out = np.empty(cap, a.dtype)
    out[:k] = a[:k]
    return out


@_jit
def _list_from(
    new, state, xb, yb, bounds, nc, size, reach2, pi, pj, k
):  # pragma: no cover
    """Append the pairs within ``reach2`` (at the binned positions ``xb, yb``) of
    each sorted point ``new`` whose other end is not listed yet (a pair of two new
    points once), then mark them listed (``state``: 0 not listed, 1 being listed,
    2 listed; one byte read per candidate). ``pi, pj`` (int32) grow when a point's
    candidates might not fit; returns them and the new count.

    The candidate loop has no branch: each candidate is written and the count
    advanced by its test (a branch per candidate, taken at random, cost more)."""
    scale = nc / size
    m = new.shape[0]
    for t in range(m):
        state[new[t]] = 1
    for t in range(m):
        q = new[t]
        xi = xb[q]
        yi = yb[q]
        qx = min(max(int(np.float64(xi) * scale), 0), nc - 1)
        qy = min(max(int(np.float64(yi) * scale), 0), nc - 1)
        c0 = max(qx - 1, 0)
        c1 = min(qx + 1, nc - 1)
        row0 = max(qy - 1, 0)
        row1 = min(qy + 1, nc - 1)
        room = 0  # every candidate of q may be kept
        for row in range(row0, row1 + 1):
            room += bounds[row * nc + c1 + 1] - bounds[row * nc + c0]
        if k + room > pi.shape[0]:
            cap = max(2 * pi.shape[0], k + room)
            pi = _grow(pi, k, cap)
            pj = _grow(pj, k, cap)
        for row in range(row0, row1 + 1):
            lo = bounds[row * nc + c0]
            hi = bounds[row * nc + c1 + 1]
            for p in range(lo, hi):
                dx = xb[p] - xi
                dy = yb[p] - yi
                st = state[p]
                keep = (st == 0) | ((st == 1) & (q < p))
                pi[k] = q
                pj[k] = p
                k += (dx * dx + dy * dy < reach2) & keep
    for t in range(m):
        state[new[t]] = 2
    return pi, pj, k


@_jit
def any_moved(x, y, x0, y0):  # pragma: no cover - compiled
    """Whether any point's ``(x, y)`` differs from its ``(x0, y0)``: stops at the
    first (in a tick of random actions, within the first few agents), where
    numpy's version makes three passes over all of them."""
    for i in range(x.shape[0]):
        if x[i] != x0[i] or y[i] != y0[i]:
            return True
    return False


@_jit
def _close_pairs(
    pi, pj, k, xs, ys, lim2, every, active, sparse, out
):  # pragma: no cover
    """Write into ``out`` the pairs ``t < k`` (in order) closer than ``lim2`` and,
    unless ``every``, with an ``active`` end; return how many. No branch per pair
    (a branch taken at random costs more than measuring every pair). ``sparse``
    (few agents active): the active pairs are listed first, a byte per end, and
    only they are measured."""
    h = 0
    if every or not sparse:
        for t in range(k):
            i = pi[t]
            j = pj[t]
            dx = xs[i] - xs[j]
            dy = ys[i] - ys[j]
            out[h] = t
            h += (dx * dx + dy * dy < lim2) & (every | active[i] | active[j])
        return h
    m = 0
    for t in range(k):
        out[m] = t
        m += active[pi[t]] | active[pj[t]]
    for u in range(m):
        t = out[u]
        i = pi[t]
        j = pj[t]
        dx = xs[i] - xs[j]
        dy = ys[i] - ys[j]
        out[h] = t
        h += dx * dx + dy * dy < lim2
    return h


@_jit
def _home(xs, ys, x0, y0, order, q):  # pragma: no cover - compiled
    """Whether sorted point ``q`` is where its agent started the tick."""
    o = order[q]
    return xs[q] == x0[o] and ys[q] == y0[o]


@_jit
def resolve_bodies(
    xb,
    yb,
    order,
    rank,
    x0,
    y0,
    bounds,
    nc,
    size,
    reach,
    r,
    obstacles,
    rounds,
    max_fix,
    lim2,
    x,
    y,
):  # pragma: no cover
    """Separate overlapping bodies (the rule is ``ForagingWorld._resolve_bodies``'s)
    on a grid's sorted copies: ``rounds`` rounds of pairwise pushes, then up to
    ``max_fix`` passes sending the displaced ends of pairs closer than
    ``sqrt(lim2)`` back to their start ``(x0, y0)`` (original order, read through
    ``order`` for the few agents that are tested or sent back: cheaper than
    carrying both arrays through the binning). Returns False when pairs were still
    too close after the last pass (the caller then sends every agent back); else
    True, the resolved positions written into ``x, y`` (original order; only the
    agents that changed are written).

    The grid is binned at the proposed positions ``xb, yb`` (left as they are;
    ``x, y`` hold them too; ``rank`` maps an agent to its sorted place) with cells
    of at least ``reach``. Only pairs with a displaced end can overlap, so an
    agent's pairs are listed when it is first displaced (moved, then pushed):
    with most agents standing still, most pairs are never looked at, and the
    rounds only visit the agents pushed."""
    n = xb.shape[0]
    xs = xb.copy()
    ys = yb.copy()
    m = np.float32(r)
    zero32 = np.float32(0.0)
    size32 = np.float32(size)
    two_r2 = np.float32((2.0 * r) ** 2)
    target = np.float32(2.0 * r * (1 + 1e-4))
    reach2 = np.float32(reach * reach)
    two = np.float32(2.0)
    state = np.zeros(n, np.uint8)
    # the movers in sorted order: flagged at their sorted place in one pass over
    # the agents (sequential reads), then collected in one pass over the flags
    flag = np.empty(n, np.bool_)
    for i in range(n):
        flag[rank[i]] = (x[i] != x0[i]) | (y[i] != y0[i])
    moved = np.empty(n, np.int32)
    nm = 0
    for q in range(n):
        moved[nm] = q
        nm += flag[q]
    pi = np.empty(max(1024, 4 * nm), np.int32)
    pj = np.empty(max(1024, 4 * nm), np.int32)
    pi, pj, k = _list_from(
        moved[:nm], state, xb, yb, bounds, nc, size, reach2, pi, pj, 0
    )
    nl = nm  # agents listed
    px = np.empty(n)  # an agent's sums start at 0.0 when it is first hit
    py = np.empty(n)
    hit = np.zeros(n, np.bool_)
    pushed = np.empty(n, np.int32)
    # pushed in the last round: after the first round a pair can only be on if
    # an end was (a pair on in a round has both ends pushed; the others keep
    # their positions), so only those pairs are measured again
    prev = np.zeros(n, np.bool_)
    # every agent the rounds or the fix passes may have moved off its binned
    # place, once each: the only ones to write back
    touched = np.zeros(n, np.bool_)
    tl = np.empty(n, np.int32)
    nt = 0
    npu = 0
    broke = False
    for rnd in range(rounds):
        ux_ = np.empty(k, np.float32)
        uy_ = np.empty(k, np.float32)
        on = np.empty(k, np.int32)
        # the pairs closer than 2r (with an end pushed by the last round, after
        # the first), listed without a branch (in pair order), then the rule
        sparse = 4 * npu < nl  # few pushed by the last round, of the listed
        nclose = _close_pairs(pi, pj, k, xs, ys, two_r2, rnd == 0, prev, sparse, on)
        h = 0
        for u in range(nclose):
            t = on[u]
            i = pi[t]
            j = pj[t]
            ux = xs[i] - xs[j]
            uy = ys[i] - ys[j]
            d2 = ux * ux + uy * uy
            if _home(xs, ys, x0, y0, order, i) and _home(xs, ys, x0, y0, order, j):
                continue
            d = np.float32(math.sqrt(d2))
            if d == zero32:  # coincident centres: part along the start positions
                oi = order[i]
                oj = order[j]
                ux = x0[oi] - x0[oj]
                uy = y0[oi] - y0[oj]
                d = np.float32(np.hypot(ux, uy))
            push = (target - d) / (two * d) if d > zero32 else zero32
            on[h] = t
            ux_[h] = ux * push
            uy_[h] = uy * push
            h += 1
        if not h:
            broke = True
            break
        for u in range(npu):
            prev[pushed[u]] = False
        # summed in float64 per agent, all first ends then all second ends (as a
        # bincount over the concatenated ends would)
        npu = 0
        for u in range(h):
            i = pi[on[u]]
            if not hit[i]:
                hit[i] = True
                pushed[npu] = i
                npu += 1
                px[i] = 0.0
                py[i] = 0.0
            px[i] += ux_[u]
            py[i] += uy_[u]
        for u in range(h):
            j = pj[on[u]]
            if not hit[j]:
                hit[j] = True
                pushed[npu] = j
                npu += 1
                px[j] = 0.0
                py[j] = 0.0
            px[j] += -ux_[u]
            py[j] += -uy_[u]
        fresh = np.empty(npu, np.int32)
        nf = 0
        for t in range(npu):  # each agent on its own: any order
            i = pushed[t]
            # the clamp box: the walls, and agent_radius around the binned place
            nx = min(
                max(xs[i] + np.float32(px[i]), max(xb[i] - m, zero32)),
                min(xb[i] + m, size32),
            )
            ny = min(
                max(ys[i] + np.float32(py[i]), max(yb[i] - m, zero32)),
                min(yb[i] + m, size32),
            )
            inside = False
            for o in range(obstacles.shape[0]):
                ddx = np.float64(nx) - obstacles[o, 0]
                ddy = np.float64(ny) - obstacles[o, 1]
                if ddx * ddx + ddy * ddy < obstacles[o, 2] * obstacles[o, 2]:
                    inside = True
                    break
            if not inside:  # a push into an obstacle is undone
                xs[i] = nx
                ys[i] = ny
            hit[i] = False
            prev[i] = True
            tl[nt] = i
            nt += not touched[i]
            touched[i] = True
            if state[i] != 2:
                fresh[nf] = i
                nf += 1
        if nf:
            # listed in sorted order: the pair order fixes the float64 sums' order
            new = np.sort(fresh[:nf])
            pi, pj, k = _list_from(
                new, state, xb, yb, bounds, nc, size, reach2, pi, pj, k
            )
            nl += nf
    # the fix passes: every displaced end of a pair closer than sqrt(lim2) goes
    # back to its start (all decided before any moves). A pair can only turn bad
    # when an end was sent back by the last pass (a pair bad in that pass had its
    # displaced ends sent back; the others did not move), so after the first
    # pass only those pairs are measured. The same holds for the first pass and
    # the last round, bad implying on (lim2 <= two_r2): only pairs with an end
    # pushed by it, and none if it pushed nobody.
    restrict = rounds > 0 and lim2 <= two_r2
    if restrict and broke:
        _write_back(xs, ys, xb, yb, order, tl[:nt], x, y)
        return True
    last = prev if restrict else np.zeros(n, np.bool_)
    back = np.zeros(n, np.bool_)
    sent = pushed
    fresh = np.empty(n, np.int32)
    ns = npu if restrict else 0
    close = np.empty(k, np.int32)
    for f in range(max_fix):
        bad = 0
        nb = 0
        every = not (f > 0 or restrict)
        sparse = 4 * ns < nl
        nclose = _close_pairs(pi, pj, k, xs, ys, lim2, every, last, sparse, close)
        for u in range(nclose):
            t = close[u]
            i = pi[t]
            j = pj[t]
            di = not _home(xs, ys, x0, y0, order, i)
            dj = not _home(xs, ys, x0, y0, order, j)
            if di or dj:
                bad += 1
                if di and not back[i]:
                    back[i] = True
                    fresh[nb] = i
                    nb += 1
                if dj and not back[j]:
                    back[j] = True
                    fresh[nb] = j
                    nb += 1
        if not bad:
            _write_back(xs, ys, xb, yb, order, tl[:nt], x, y)
            return True
        for t in range(ns):
            last[sent[t]] = False
        for t in range(nb):
            i = fresh[t]
            o = order[i]
            xs[i] = x0[o]
            ys[i] = y0[o]
            back[i] = False
            last[i] = True
            tl[nt] = i
            nt += not touched[i]
            touched[i] = True
        sent, fresh = fresh, sent
        ns = nb
    return False


@_jit
def _write_back(xs, ys, xb, yb, order, touched, x, y):  # pragma: no cover
    """Write the sorted positions ``touched`` that changed (bit for bit: -0.0 is
    not 0.0) back to their agents' places in ``x, y``."""
    xv = xs.view(np.int32)
    yv = ys.view(np.int32)
    xbv = xb.view(np.int32)
    ybv = yb.view(np.int32)
    for t in range(touched.shape[0]):
        q = touched[t]
        if xv[q] != xbv[q] or yv[q] != ybv[q]:
            o = order[q]
            x[o] = xs[q]
            y[o] = ys[q]


# ------------------------------------------------ the world's own frames
# (ForagingWorld.relative for many agents; here so that envs has one compiled module)


@_jit
def frames(tx, ty, x, y, c, s, dist, lx, ly):  # pragma: no cover
    """For every agent ``i`` the point ``(tx[i], ty[i])`` in its frame (position
    ``(x[i], y[i])``, heading cosine and sine ``c[i]``, ``s[i]``): its distance
    ``sqrt(dx*dx + dy*dy)`` and its rotated offsets ``lx = dx*c + dy*s``,
    ``ly = dy*c - dx*s`` (``dx = tx - x``, ``dy = ty - y``), all in the arrays'
    own precision and in that order of operations: the bits of the same numpy
    formulas (a world's ``relative`` takes ``arctan2(ly, lx)`` with numpy), in
    one pass instead of a dozen."""
    for i in range(x.shape[0]):
        dx = tx[i] - x[i]
        dy = ty[i] - y[i]
        dist[i] = np.sqrt(dx * dx + dy * dy)
        ci = c[i]
        si = s[i]
        lx[i] = dx * ci + dy * si
        ly[i] = dy * ci - dx * si


@_jit
def fold_pi(ang, pi):  # pragma: no cover
    """``ang`` (after ``np.arctan2``) with every value ``>= pi`` made ``-pi``: the
    world's angle convention (+pi is -pi), in place, one pass (numpy's
    ``putmask`` of a comparison is two and a mask)."""
    for i in range(ang.shape[0]):
        if ang[i] >= pi:
            ang[i] = -pi
