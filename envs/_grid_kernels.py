"""The neighbour grid's compiled loops (numba), imported only when a world first
needs agents to meet: a world without bodies or crowd senses never loads numba.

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
def bin_cells(x, y, size, nc):  # pragma: no cover - compiled
    """``(order, xs, ys, bounds)``: the points sorted by cell (stable), their
    coordinates in that order, and the start of each cell's run (``nc*nc + 1``)."""
    n = x.shape[0]
    scale = nc / size
    cid = np.empty(n, np.int64)
    bounds = np.zeros(nc * nc + 1, np.int64)
    for i in range(n):
        cx = int(np.float64(x[i]) * scale)
        cy = int(np.float64(y[i]) * scale)
        cx = min(max(cx, 0), nc - 1)
        cy = min(max(cy, 0), nc - 1)
        c = cy * nc + cx
        cid[i] = c
        bounds[c + 1] += 1
    for c in range(nc * nc):
        bounds[c + 1] += bounds[c]
    fill = bounds[:-1].copy()
    order = np.empty(n, np.int64)
    xs = np.empty(n, np.float32)
    ys = np.empty(n, np.float32)
    for i in range(n):
        c = cid[i]
        k = fill[c]
        fill[c] = k + 1
        order[k] = i
        xs[k] = x[i]
        ys[k] = y[i]
    return order, xs, ys, bounds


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
def crowd_nearest(order, xs, ys, bounds, nc, r2):  # pragma: no cover - compiled
    """For every point, one float64 row (original order): how many others lie
    within ``d2 <= r2``, the sums of their x and y, and the nearest of them
    (original index, -1 if none; a tie in distance goes to the lower index).

    Each pair is met once and counts for both ends. The nearest is a running
    minimum of one int64 key per pair, ``d2``'s bits (a float32 >= 0 orders as its
    bits do) above the other end's index, so ties resolve in the same comparison
    and the loops stay branch-free: a branch per pair, taken a third of the time
    at random, cost a third of the pass."""
    n = xs.shape[0]
    big = np.int64(0x7FFFFFFFFFFFFFFF)
    cnt = np.zeros(n, np.int64)
    sx = np.zeros(n)
    sy = np.zeros(n)
    best = np.full(n, big, np.int64)
    scratch = np.empty(max(n, 1), np.float32)
    bits = scratch.view(np.int32)
    zero = 0.0
    for c in range(nc * nc):
        a0 = bounds[c]
        a1 = bounds[c + 1]
        if a0 == a1:
            continue
        own_end, r0, r1 = _forward_runs(bounds, nc, c)
        for q in range(a0, a1):
            xi = xs[q]
            yi = ys[q]
            oq = np.int64(order[q])
            k = 0
            ax = zero
            ay = zero
            bq = best[q]
            for seg in range(2):
                lo = q + 1 if seg == 0 else r0
                hi = own_end if seg == 0 else r1
                for p in range(lo, hi):
                    xp = xs[p]
                    yp = ys[p]
                    dx = xp - xi
                    dy = yp - yi
                    d2 = dx * dx + dy * dy
                    scratch[p - lo] = d2
                    m = d2 <= r2
                    k += m
                    ax += xp if m else zero
                    ay += yp if m else zero
                    cnt[p] += m
                    sx[p] += xi if m else zero
                    sy[p] += yi if m else zero
                for p in range(lo, hi):
                    key = np.int64(bits[p - lo]) << 32
                    m = scratch[p - lo] <= r2
                    best[p] = min(best[p], (key | oq) if m else big)
                    bq = min(bq, (key | order[p]) if m else big)
            cnt[q] += k
            sx[q] += ax
            sy[q] += ay
            best[q] = bq
    # one row per agent: a scatter to original order costs a miss per row,
    # not one per output array
    out = np.empty((n, 4))
    for q in range(n):
        i = order[q]
        out[i, 0] = cnt[q]
        out[i, 1] = sx[q]
        out[i, 2] = sy[q]
        out[i, 3] = -1 if best[q] == big else best[q] & 0xFFFFFFFF
    return out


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
                    bd, bj = _scan(
                        bounds[base + x_lo],
                        bounds[base + x_hi + 1],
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
                else:  # only its two side cells
                    if qx - ring >= 0:
                        c = base + qx - ring
                        bd, bj = _scan(
                            bounds[c],
                            bounds[c + 1],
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
                    if qx + ring < nc:
                        c = base + qx + ring
                        bd, bj = _scan(
                            bounds[c],
                            bounds[c + 1],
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
    new, listed, is_new, xb, yb, bounds, nc, size, reach2, pi, pj, k
):  # pragma: no cover
    """Append the pairs within ``reach2`` (at the binned positions ``xb, yb``) of
    each sorted point ``new`` whose other end is not listed yet (a pair of two new
    points once), then mark them listed. Grows ``pi, pj`` as needed; returns them
    and the new count."""
    scale = nc / size
    for t in range(new.shape[0]):
        is_new[new[t]] = True
    for t in range(new.shape[0]):
        q = new[t]
        xi = xb[q]
        yi = yb[q]
        qx = min(max(int(np.float64(xi) * scale), 0), nc - 1)
        qy = min(max(int(np.float64(yi) * scale), 0), nc - 1)
        c0 = max(qx - 1, 0)
        c1 = min(qx + 1, nc - 1)
        for row in range(max(qy - 1, 0), min(qy + 1, nc - 1) + 1):
            lo = bounds[row * nc + c0]
            hi = bounds[row * nc + c1 + 1]
            if k + (hi - lo) > pi.shape[0]:
                cap = 2 * pi.shape[0] + (hi - lo)
                pi = _grow(pi, k, cap)
                pj = _grow(pj, k, cap)
            for p in range(lo, hi):
                dx = xb[p] - xi
                dy = yb[p] - yi
                near = dx * dx + dy * dy < reach2
                keep = near & ~listed[p] & (~is_new[p] | (q < p))
                pi[k] = q
                pj[k] = p
                k += keep
    for t in range(new.shape[0]):
        listed[new[t]] = True
        is_new[new[t]] = False
    return pi, pj, k


@_jit
def resolve_bodies(
    xb, yb, x0s, y0s, bounds, nc, size, reach, r, obstacles, rounds, max_fix, lim2
):  # pragma: no cover
    """Separate overlapping bodies in place, on a grid's sorted copies (the rule
    is ``ForagingWorld._resolve_bodies``'s): ``rounds`` rounds of pairwise pushes,
    then up to ``max_fix`` passes sending the displaced ends of pairs closer than
    ``sqrt(lim2)`` back to their start ``(x0s, y0s)``. Returns False when pairs
    were still too close after the last pass (the caller then sends every agent
    back), and the positions.

    The grid is binned at the proposed positions ``xb, yb`` (left as they are;
    the resolved positions are new arrays) with cells of at least ``reach``.
    Only pairs with a displaced end can overlap, so an agent's pairs are listed
    when it is first displaced (moved, then pushed): with most agents standing
    still, most pairs are never looked at."""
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
    listed = np.zeros(n, np.bool_)
    is_new = np.zeros(n, np.bool_)
    moved = np.empty(n, np.int64)
    nm = 0
    for i in range(n):
        if xs[i] != x0s[i] or ys[i] != y0s[i]:
            moved[nm] = i
            nm += 1
    pi = np.empty(max(1024, 4 * nm), np.int64)
    pj = np.empty(max(1024, 4 * nm), np.int64)
    pi, pj, k = _list_from(
        moved[:nm], listed, is_new, xb, yb, bounds, nc, size, reach2, pi, pj, 0
    )
    lo_x = np.empty(n, np.float32)
    hi_x = np.empty(n, np.float32)
    lo_y = np.empty(n, np.float32)
    hi_y = np.empty(n, np.float32)
    for i in range(n):
        lo_x[i] = max(xs[i] - m, zero32)
        hi_x[i] = min(xs[i] + m, size32)
        lo_y[i] = max(ys[i] - m, zero32)
        hi_y[i] = min(ys[i] + m, size32)
    px = np.zeros(n)
    py = np.zeros(n)
    hit = np.zeros(n, np.bool_)
    for _ in range(rounds):
        ux_ = np.zeros(k, np.float32)
        uy_ = np.zeros(k, np.float32)
        on = np.zeros(k, np.bool_)
        any_hit = False
        for t in range(k):
            i = pi[t]
            j = pj[t]
            ux = xs[i] - xs[j]
            uy = ys[i] - ys[j]
            d2 = ux * ux + uy * uy
            if not d2 < two_r2:
                continue
            if (
                xs[i] == x0s[i]
                and ys[i] == y0s[i]
                and xs[j] == x0s[j]
                and ys[j] == y0s[j]
            ):
                continue
            d = np.float32(math.sqrt(d2))
            if d == zero32:  # coincident centres: part along the start positions
                ux = x0s[i] - x0s[j]
                uy = y0s[i] - y0s[j]
                d = np.float32(np.hypot(ux, uy))
            push = (target - d) / (two * d) if d > zero32 else zero32
            ux_[t] = ux * push
            uy_[t] = uy * push
            on[t] = True
            any_hit = True
        if not any_hit:
            break
        # summed in float64 per agent, all first ends then all second ends (as a
        # bincount over the concatenated ends would)
        for t in range(k):
            if on[t]:
                i = pi[t]
                px[i] += ux_[t]
                py[i] += uy_[t]
                hit[i] = True
        for t in range(k):
            if on[t]:
                j = pj[t]
                px[j] += -ux_[t]
                py[j] += -uy_[t]
                hit[j] = True
        fresh = np.empty(n, np.int64)
        nf = 0
        for i in range(n):
            if not hit[i]:
                continue
            nx = min(max(xs[i] + np.float32(px[i]), lo_x[i]), hi_x[i])
            ny = min(max(ys[i] + np.float32(py[i]), lo_y[i]), hi_y[i])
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
            px[i] = 0.0
            py[i] = 0.0
            hit[i] = False
            if not listed[i]:
                fresh[nf] = i
                nf += 1
        if nf:
            pi, pj, k = _list_from(
                fresh[:nf], listed, is_new, xb, yb, bounds, nc, size, reach2, pi, pj, k
            )
    for _ in range(max_fix):
        if not send_back(pi[:k], pj[:k], xs, ys, x0s, y0s, lim2):
            return True, xs, ys
    return False, xs, ys


@_jit
def send_back(pi, pj, x, y, x0, y0, lim2):  # pragma: no cover - compiled
    """One fix pass: every displaced end of a pair closer than ``sqrt(lim2)`` goes
    back to where it started the tick (all decided before any moves). Returns how
    many pairs were too close."""
    m = pi.shape[0]
    n = x.shape[0]
    back = np.zeros(n, np.bool_)
    bad = 0
    for k in range(m):
        i = pi[k]
        j = pj[k]
        dx = x[i] - x[j]
        dy = y[i] - y[j]
        if dx * dx + dy * dy < lim2:
            di = x[i] != x0[i] or y[i] != y0[i]
            dj = x[j] != x0[j] or y[j] != y0[j]
            if di or dj:
                bad += 1
                if di:
                    back[i] = True
                if dj:
                    back[j] = True
    if bad:
        for i in range(n):
            if back[i]:
                x[i] = x0[i]
                y[i] = y0[i]
    return bad
