"""The foraging world's tick, compiled (numba): ``ForagingWorld`` (and
``ArenaWorld``) call these for every step and observation, at every agent count.

A tick is three compiled passes with numpy's trigonometry between them:

1. :func:`step`: check the actions, rotate (wrap, clip), move (clip to the walls,
   obstacles block), load (when no patch is contested: else the caller's numpy
   ``_load`` with its random priorities does it) and unload;
2. ``np.cos`` and ``np.sin`` of the headings (numpy's), then :func:`observe`: every
   column of the observation but the angles, and each target's position in the
   agent's frame (``lx, ly``) for them: station, nearest patch with food (its
   amount below, and the caches ``near``, ``inside``, ``under``, ``seen``), the
   waypoints, the five rays (walls, then obstacles), the stored food and the food
   in sight;
3. one ``np.arctan2`` over all targets' ``(ly, lx)`` at once (numpy's), then
   :func:`fold_angles`: +pi made -pi (the world's half-open angles), into the
   observation's angle rows.

Each part is a branch-free loop over the agents (over blocks of ``BLOCK`` agents
in :func:`observe`, so that a block's arrays stay in the L1 cache across its
parts), which LLVM vectorizes: at 100,000 agents the pass is bound by the memory
it reads and writes, at 10 by the calls (about 55 ns an argument to enter a
kernel).

The formulas are the previous numpy implementation's (kept as the reference in
``tests/test_world_kernels.py``), operation for operation on the same float32
values: only ``+ - * /``, ``sqrt``, ``copysign``, comparisons and numpy's
min/max rules, fastmath off (no fused multiply-adds), every constant a float32
(a float literal would promote a float32 expression to float64), which IEEE 754
rounds the same way in LLVM and in numpy: the same bits. ``error_model="numpy"``:
a division by zero gives inf or nan as numpy's does (a ray parallel to a wall),
not an exception.

One tie numpy itself does not settle: ``np.fmin`` / ``np.fmax`` of +0.0 and -0.0
return either operand depending on the element's position in the array (the first
element of the SIMD loop's tail gets the first operand, every other the second).
:func:`_fmin` always returns the second, as numpy does at almost every position.
The only such tie in the world is a ray of an agent exactly in an arena corner
(or touching an obstacle at a wall), whose reading is then +0.0 or -0.0.

Tables are per arena (``K`` arenas: one for a single world, several for
:class:`hfa_marl.envs.arenas.ArenaWorld`), agent ``i`` reading arena
``arena[i]``'s rows: ``stations`` (K, 2), ``waypoints`` (K, W, 2), patch centres
``pxy`` (2, K * P) and ``amounts`` (K * P,) (arena ``k``'s patch ``q`` at
``k * P + q``), ``deposited`` (K,).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from hfa_marl.envs import world as _world

_jit = nb.njit(cache=True, nogil=True, error_model="numpy")

#: The world's constants these kernels are compiled with, written out in this file:
#: numba bakes globals into the machine code it caches, and its cache is keyed on
#: this file alone, so a change made only in ``world.py`` would run stale code.
#: Importing checks that they still are the world's (change both together).
_PARAM_NAMES = ("pi", "two_pi", "below_pi", "size", "station_r", "patch_r2",
                "sight2", "half", "cap", "r2", "eps", "inv0", "far")
ACTIONS = ("forward", "rotate-left", "rotate-right", "load-food", "unload-food", "idle")
RAYS = (("range-ahead", 0.0), ("range-ahead-left", math.pi / 4),
        ("range-ahead-right", -math.pi / 4), ("range-left", math.pi / 2),
        ("range-right", -math.pi / 2))
if (_world._PARAM_NAMES, _world.ACTIONS, _world.RAYS) != (_PARAM_NAMES, ACTIONS, RAYS):
    raise RuntimeError(
        "envs/_world_kernels.py: its copy of the world's parameter names, actions or "
        "rays differs from envs/world.py's; numba's cache sees only this file, so "
        "change both together")

#: Indices into the float32 parameter vector (``world._params``).
PI, TWO_PI, BELOW_PI, SIZE, STATION_R, PATCH_R2, SIGHT2, HALF, CAP, R2, EPS, INV0, \
    FAR = (_PARAM_NAMES.index(k) for k in (
        "pi", "two_pi", "below_pi", "size", "station_r", "patch_r2", "sight2",
        "half", "cap", "r2", "eps", "inv0", "far"))
N_ACTIONS = len(ACTIONS)
assert N_ACTIONS == 6  # _of_action's chain
TURN = len(_PARAM_NAMES)  # N_ACTIONS entries: each action's heading change
MOVE = TURN + N_ACTIONS  # N_ACTIONS entries: the distance moved by each action
LOAD_FOOD = ACTIONS.index("load-food")
UNLOAD_FOOD = ACTIONS.index("unload-food")
N_RAYS = len(RAYS)


# ------------------------------------------------ numpy's min/max rules
@_jit
def _max(a, b):  # pragma: no cover - compiled
    """``np.maximum(a, b)``: NaN propagates; ``b`` on ties (+0.0 and -0.0)."""
    return a if (a > b or a != a) else b


@_jit
def _min(a, b):  # pragma: no cover - compiled
    """``np.minimum(a, b)``: NaN propagates; ``b`` on ties."""
    return a if (a < b or a != a) else b


@_jit
def _fmin(a, b):  # pragma: no cover - compiled
    """``np.fmin(a, b)``: a NaN is ignored; ``b`` on ties (see the module doc)."""
    return a if (a < b or b != b) else b


@_jit
def _fmax(a, b):  # pragma: no cover - compiled
    """``np.fmax(a, b)``: a NaN is ignored; ``b`` on ties."""
    return a if (a > b or b != b) else b


@_jit
def _copysign(mag, sign):  # pragma: no cover - compiled
    """``np.copysign`` of float32 values, as a float32 (exact)."""
    return np.float32(math.copysign(mag, sign))


@_jit
def minmax(a, b, out):  # pragma: no cover - compiled
    """The four rules on arrays (rows of ``out``: maximum, minimum, fmin, fmax),
    for the tests."""
    for i in range(a.shape[0]):
        out[0, i] = _max(a[i], b[i])
        out[1, i] = _min(a[i], b[i])
        out[2, i] = _fmin(a[i], b[i])
        out[3, i] = _fmax(a[i], b[i])


# ------------------------------------------------------------------ step
@_jit
def _of_action(ai, table, at):  # pragma: no cover - compiled
    """``table[at + ai]`` for an action ``ai`` in 0..5, as a chain of selects (a
    loop of them vectorizes; a gather does not)."""
    v = table[at + 5]
    v = table[at + 4] if ai == 4 else v
    v = table[at + 3] if ai == 3 else v
    v = table[at + 2] if ai == 2 else v
    v = table[at + 1] if ai == 1 else v
    return table[at] if ai == 0 else v


@_jit
def step(a, pos, prop, h, cs, stored, flags, near, arena, amounts, deposited,
         obstacles, prm, capacity, rewards):  # pragma: no cover - compiled
    """One tick's actions ``a`` (n,) for every agent, in place.

    Returns ``-1 - i`` if ``a[i]`` is the first action outside ``0..5`` (nothing
    changed then), 1 if some patch has fewer units than loaders (the loads were
    not done: the caller's ``_load`` settles the contest), else 0.

    Rotates ``h`` (wrapped into [-pi, pi)), moves along the cached heading
    cosines and sines ``cs`` (2, n) (of the headings before the turn: movers do not
    turn), clipped to the arena and kept out of the obstacles ``(O, 3)``; the new
    positions go into ``pos`` (2, n), or into ``prop`` (2, n) when it has ``n``
    columns (bodies: the caller resolves collisions, then commits). Loaders
    (``load-food`` with a patch under them, ``flags[1]``, and room) get a unit of
    their nearest patch ``near``; unloaders inside the station (``flags[0]``)
    empty into ``rewards`` (float32) and their arena's ``deposited``."""
    n = h.shape[0]
    for i in range(n):
        ai = a[i]
        if ai < 0 or ai >= N_ACTIONS:
            return -1 - i
    pi = prm[PI]
    two_pi = prm[TWO_PI]
    below = prm[BELOW_PI]
    size = prm[SIZE]
    zero = np.float32(0.0)
    # rotate: h += turn; h -= (h >= pi) * 2pi; h += (h < -pi) * 2pi; clip
    for i in range(n):
        hi = h[i] + _of_action(a[i], prm, TURN)
        hi = hi - (two_pi if hi >= pi else zero)
        hi = hi + (two_pi if hi < -pi else zero)
        h[i] = _min(_max(-pi, hi), below)
    # move: x + cos * speed, clipped to [0, size]; blocked by obstacles (vector
    # loops: in place when nothing can block, else proposals, the obstacles' test
    # and the moves kept)
    xs = pos[0]
    ys = pos[1]
    cos = cs[0]
    sin = cs[1]
    n_obs = obstacles.shape[0]
    keep = prop.shape[1] == n  # bodies: the caller commits the proposals
    if not keep and n_obs == 0:
        for i in range(n):
            mv = _of_action(a[i], prm, MOVE)
            xs[i] = _min(_max(zero, cos[i] * mv + xs[i]), size)
            ys[i] = _min(_max(zero, sin[i] * mv + ys[i]), size)
    else:
        new = prop if keep else np.empty((2, n), np.float32)
        nxs = new[0]
        nys = new[1]
        for i in range(n):
            mv = _of_action(a[i], prm, MOVE)
            nxs[i] = _min(_max(zero, cos[i] * mv + xs[i]), size)
            nys[i] = _min(_max(zero, sin[i] * mv + ys[i]), size)
        blocked = np.zeros(n, np.bool_)
        for o in range(n_obs):
            ox = obstacles[o, 0]
            oy = obstacles[o, 1]
            r = obstacles[o, 2]
            rr = r * r
            for i in range(n):
                dx = nxs[i] - ox
                dy = nys[i] - oy
                blocked[i] = blocked[i] | (dx * dx + dy * dy < rr)
        if keep:
            for i in range(n):
                nxs[i] = xs[i] if blocked[i] else nxs[i]
                nys[i] = ys[i] if blocked[i] else nys[i]
        else:
            for i in range(n):
                xs[i] = xs[i] if blocked[i] else nxs[i]
                ys[i] = ys[i] if blocked[i] else nys[i]
    # load: one unit each, unless a patch has fewer units than loaders
    n_g = amounts.shape[0]
    n_p = n_g // deposited.shape[0]
    demand = np.zeros(n_g, np.int64)
    under = flags[1]
    loading = False
    for i in range(n):
        if under[i]:  # the rare condition first: a branch rarely taken
            if (a[i] == LOAD_FOOD) & (stored[i] < capacity):
                demand[arena[i] * n_p + near[i]] += 1
                loading = True
    contested = False
    if loading:
        for g in range(n_g):
            if demand[g] > amounts[g]:
                contested = True
                break
        if not contested:
            for i in range(n):
                if under[i]:
                    if (a[i] == LOAD_FOOD) & (stored[i] < capacity):
                        stored[i] += 1
            for g in range(n_g):
                amounts[g] -= demand[g]
    # unload inside the station
    inside = flags[0]
    for i in range(n):
        rewards[i] = zero
    for i in range(n):
        if inside[i]:
            if a[i] == UNLOAD_FOOD:
                u = stored[i]
                rewards[i] = np.float32(u)
                stored[i] = 0
                deposited[arena[i]] += u
    return 1 if contested else 0


# --------------------------------------------------------------- observe
@_jit
def _wall(ux, uy, hx, hy, half, cap):  # pragma: no cover - compiled
    """Distance along direction ``(ux, uy)`` to the wall it points at, capped:
    ``((L/2) sign(u) + (L/2 - x)) / u`` per axis, the nearer (nan or inf where
    the ray is parallel to an axis: fmin skips a nan)."""
    tx = (_copysign(half, ux) + hx) / ux
    ty = (_copysign(half, uy) + hy) / uy
    return _fmin(_fmin(tx, ty), cap)


@_jit
def _frames(table, arena, lo, hi, xs, ys, cos, sin, dist, lx, ly):  # pragma: no cover
    """Agents ``lo .. hi - 1``'s frames of their arena's point ``table[arena[i]]``
    (K, 2): the distance ``sqrt(dx*dx + dy*dy)`` and the rotated offsets ``lx =
    dx*c + dy*s``, ``ly = dy*c - dx*s`` (``dx = tx - x``), as ``world._target``
    computes them; with one arena the point is hoisted (a vector loop)."""
    if table.shape[0] == 1:
        tx = table[0, 0]
        ty = table[0, 1]
        for i in range(lo, hi):
            c = cos[i]
            s = sin[i]
            dx = tx - xs[i]
            dy = ty - ys[i]
            dist[i] = np.sqrt(dx * dx + dy * dy)
            lx[i] = dx * c + dy * s
            ly[i] = dy * c - dx * s
    else:
        for i in range(lo, hi):
            k = arena[i]
            c = cos[i]
            s = sin[i]
            dx = table[k, 0] - xs[i]
            dy = table[k, 1] - ys[i]
            dist[i] = np.sqrt(dx * dx + dy * dy)
            lx[i] = dx * c + dy * s
            ly[i] = dy * c - dx * s


#: Agents observed together: each part of the pass is a loop over a block, whose
#: inputs, outputs and scratch stay in the L1 cache across the parts.
BLOCK = 512


@_jit
def observe(pos, cs, stored, arena, stations, waypoints, pxy, amounts, obstacles,
            prm, sight_row, buf, lxy, near, flags):  # pragma: no cover - compiled
    """The observation of every agent into ``buf`` (d, n) float32 but its angle
    rows, which get :func:`fold_angles` of ``np.arctan2(lxy[1], lxy[0])``:
    ``lxy`` (2, 2 + W, n) receives each target's position in the agent's frame
    (station, nearest food, the waypoints). Rows: station distance 0, inside 2,
    food distance 3, food below 5, stored 6, waypoint ``w``'s distance
    ``7 + 2w``, the five rays from ``7 + 2W``, food in sight at ``sight_row``
    (if >= 0); the agent columns (if any) are the caller's.

    Also writes the caches the next step reads: ``near`` (n,) the nearest patch
    with food of each agent's arena (0 if none), ``flags`` (3, n): inside the
    station, inside that patch, that patch in sight (some food in the arena,
    within ``sight_range``).

    Block by block of agents, each part a branch-free loop over the block (LLVM
    vectorizes them): the same operations on the same values as one loop over
    the agents doing all parts."""
    n = pos.shape[1]
    n_k = stations.shape[0]
    n_w = waypoints.shape[1]
    n_p = amounts.shape[0] // n_k
    n_obs = obstacles.shape[0]
    station_r = prm[STATION_R]
    patch_r2 = prm[PATCH_R2]
    sight2 = prm[SIGHT2]
    half = prm[HALF]
    cap = prm[CAP]
    r2 = prm[R2]
    eps = prm[EPS]
    inv0 = prm[INV0]
    far = prm[FAR]
    zero = np.float32(0.0)
    one = np.float32(1.0)
    inf = np.float32(np.inf)
    ray0 = 7 + 2 * n_w
    xs = pos[0]
    ys = pos[1]
    cos = cs[0]
    sin = cs[1]
    inside = flags[0]
    under_f = flags[1]
    seen_f = flags[2]
    d_st = buf[0]
    in_st = buf[2]
    d_f = buf[3]
    below = buf[5]
    st_out = buf[6]
    lx1 = lxy[0, 1]
    ly1 = lxy[1, 1]
    r_a = buf[ray0]
    r_al = buf[ray0 + 1]
    r_ar = buf[ray0 + 2]
    r_l = buf[ray0 + 3]
    r_r = buf[ray0 + 4]
    m = min(n, BLOCK)
    best = np.empty(m, np.float32)  # per block: the nearest patch's d^2, offset
    bex = np.empty(m, np.float32)
    bey = np.empty(m, np.float32)
    inv = np.empty((N_RAYS, m if n_obs else 0), np.float32)
    has = np.zeros(n_k, np.bool_)  # some food in the arena
    for k in range(n_k):
        for q in range(n_p):
            if amounts[k * n_p + q] > 0:
                has[k] = True
    for lo in range(0, n, BLOCK):
        # unsigned indices: numba then checks for no negative index (a branch
        # that would keep LLVM from vectorizing the loops)
        ulo = np.uint64(lo)
        uhi = np.uint64(min(lo + BLOCK, n))
        # station, stored food, waypoints
        _frames(stations, arena, ulo, uhi, xs, ys, cos, sin, d_st, lxy[0, 0],
                lxy[1, 0])
        for i in range(ulo, uhi):
            ins = d_st[i] <= station_r
            inside[i] = ins
            in_st[i] = one if ins else zero
            st_out[i] = np.float32(stored[i])
        for w in range(n_w):
            _frames(waypoints[:, w], arena, ulo, uhi, xs, ys, cos, sin,
                    buf[7 + 2 * w], lxy[0, 2 + w], lxy[1, 2 + w])
        # the nearest patch with food (the first of equals), patch by patch, and
        # its offset (x - px, y - py): the food's (px - x, py - y) is 0 - (x - px)
        # exactly (-(x - px) would be -0.0 where x == px)
        for i in range(ulo, uhi):
            best[i - ulo] = inf
            bex[i - ulo] = zero
            bey[i - ulo] = zero
            near[i] = 0
        for q in range(n_p):
            if n_k == 1:
                if amounts[q] <= 0:
                    continue
                px = pxy[0, q]
                py = pxy[1, q]
                for i in range(ulo, uhi):
                    j = i - ulo
                    ex = xs[i] - px
                    ey = ys[i] - py
                    d2 = ex * ex + ey * ey
                    closer = d2 < best[j]
                    best[j] = d2 if closer else best[j]
                    bex[j] = ex if closer else bex[j]
                    bey[j] = ey if closer else bey[j]
                    near[i] = q if closer else near[i]
            else:
                for i in range(ulo, uhi):
                    j = i - ulo
                    g = arena[i] * n_p + q
                    ex = xs[i] - pxy[0, g]
                    ey = ys[i] - pxy[1, g]
                    d2 = ex * ex + ey * ey
                    closer = (amounts[g] > 0) & (d2 < best[j])
                    best[j] = d2 if closer else best[j]
                    bex[j] = ex if closer else bex[j]
                    bey[j] = ey if closer else bey[j]
                    near[i] = q if closer else near[i]
        # its distance (the sqrt of the same d^2), angle and food; in sight
        for i in range(ulo, uhi):
            j = i - ulo
            b = best[j]
            under = b <= patch_r2
            seen = (has[arena[i]] if n_k > 1 else has[0]) & (b <= sight2)
            under_f[i] = under
            seen_f[i] = seen
            c = cos[i]
            s = sin[i]
            dx = zero - bex[j]  # px - x: +0.0 (not -0.0) where x == px
            dy = zero - bey[j]
            d_f[i] = np.sqrt(b) if seen else far
            lx1[i] = (dx * c + dy * s) if seen else one
            ly1[i] = (dy * c - dx * s) if seen else zero  # arctan2(0, 1): 0.0
        for i in range(ulo, uhi):
            if under_f[i]:
                below[i] = np.float32(amounts[arena[i] * n_p + near[i]]) * one
            else:
                below[i] = zero
        if sight_row >= 0:
            in_sight = buf[sight_row]
            for i in range(ulo, uhi):
                in_sight[i] = one if seen_f[i] else zero
        # rays to the walls: ahead, ahead-left, ahead-right, left, right
        for i in range(ulo, uhi):
            c = cos[i]
            s = sin[i]
            hx = half - xs[i]
            hy = half - ys[i]
            ua = (c - s) * r2
            ub = (c + s) * r2
            r_a[i] = _wall(c, s, hx, hy, half, cap)
            r_al[i] = _wall(ua, ub, hx, hy, half, cap)
            r_ar[i] = _wall(ub, -ua, hx, hy, half, cap)
            r_l[i] = _wall(-s, c, hx, hy, half, cap)
            r_r[i] = _wall(s, -c, hx, hy, half, cap)
        if n_obs == 0:
            continue
        # rays to the obstacles. Per obstacle, its centre in the agent's frame is
        # (lx, ly); a ray of direction u hits at t = b - sqrt(r^2 - e^2), b and e
        # the centre's components along and across u (left and right share e^2;
        # the diagonals' b and e swap). Agents are outside obstacles, so t >= 0
        # exactly for hits ahead; t < 0 (behind) and nan (a miss) are dropped by
        # keeping the largest 1/t, seeded with 1/sensor_range. (t is shifted by a
        # tiny eps so that an agent touching an obstacle reads 0, not a
        # rounding-negative miss.)
        for ray in range(N_RAYS):
            for j in range(uhi - ulo):
                inv[ray, j] = inv0
        for o in range(n_obs):
            ox = obstacles[o, 0]
            oy = obstacles[o, 1]
            r = obstacles[o, 2]
            rr = r * r
            for i in range(ulo, uhi):
                j = i - ulo
                c = cos[i]
                s = sin[i]
                dx = ox - xs[i]
                dy = oy - ys[i]
                lx = dx * c + dy * s
                ly = dy * c - dx * s
                u = (lx + ly) * r2
                v = (lx - ly) * r2
                sq_a = np.sqrt(rr - ly * ly)
                sq_lr = np.sqrt(rr - lx * lx)
                sq_al = np.sqrt(rr - v * v)
                sq_ar = np.sqrt(rr - u * u)
                inv[0, j] = _fmax(inv[0, j], one / ((lx - sq_a) + eps))
                inv[1, j] = _fmax(inv[1, j], one / ((u - sq_al) + eps))
                inv[2, j] = _fmax(inv[2, j], one / ((v - sq_ar) + eps))
                inv[3, j] = _fmax(inv[3, j], one / ((ly - sq_lr) + eps))
                inv[4, j] = _fmax(inv[4, j], one / ((-(ly + sq_lr)) + eps))
        for ray in range(N_RAYS):
            out = buf[ray0 + ray]
            for i in range(ulo, uhi):
                out[i] = _fmin(out[i], _max(one / inv[ray, i - ulo] - eps, zero))


@_jit
def fold_angles(ang, buf, prm):  # pragma: no cover - compiled
    """``ang`` (2 + W, n), the arctangents of :func:`observe`'s targets, into their
    rows of ``buf`` (1, 4, then ``8 + 2w``), every value ``>= pi`` made ``-pi``
    (arctan2 gives +pi for a target straight behind: the angles are [-pi, pi))."""
    pi = prm[PI]
    for j in range(ang.shape[0]):
        row = 1 if j == 0 else (4 if j == 1 else 8 + 2 * (j - 2))
        for i in range(ang.shape[1]):
            v = ang[j, i]
            buf[row, i] = -pi if v >= pi else v
