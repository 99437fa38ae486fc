"""The compiled tick (``envs/_world_kernels.py``) against the numpy tick it
replaced, bit for bit.

The reference below is the previous implementation of ``ForagingWorld.step`` and
its observation pass (and ``ArenaWorld``'s per-arena overrides), verbatim but for
the module globals it reads (here: ``_BATCH_*``, ``_nearest``) and two shims (the
per-agent patch tables ``_apx``/``_apy`` the compiled arenas no longer keep, and
``_cs`` for the inherited ``relative``): ``NumpyWorld`` / ``NumpyArenaWorld`` are
the shipped worlds with that code put back. Its two variants (all patches and rays
in one pass of 2-d arrays up to ``_BATCH_*`` agents, one patch or ray at a time
beyond) are both run.

The comparisons are of bits (``view(np.uint32)``), not values, with one exception
numpy forces: ``np.fmin`` of +0.0 and -0.0 returns either operand depending on the
element's position in the array, so a ray of an agent exactly in a corner may read
-0.0 in one and +0.0 in the other (``assert_same_bits(..., zero_sign_cols=...)``;
the two numpy variants disagree there too: ``test_a_corner_ray_reads_one_zero_at_
every_index``).
"""

from __future__ import annotations

import math
import subprocess
import sys
from typing import Any

import numpy as np
import pytest

from hfa_marl.envs.arenas import ArenaWorld
from hfa_marl.envs.config import Layout
from hfa_marl.envs.forager import HandCodedForager
from hfa_marl.envs.world import (
    _BELOW_PI32,
    _EPS,
    _TWO_PI32,
    LOAD_FOOD,
    PI32,
    RAYS,
    UNLOAD_FOOD,
    ForagingWorld,
    _clip,
    _target,
)

# ---------------------------------------------------------------- reference
#: Up to this many agents, the observation pass works on (patches, n) and (rays, n)
#: arrays, a handful of numpy calls in all; beyond, one patch or ray at a time
#: over n-long buffers that stay in cache (same float32 operations, same bits).
_BATCH_PATCHES = 4096
_BATCH_RAYS = 4096
#: The rows of [c, s, a, b, -c, -s, -a, -b] (a = (c - s) r, b = (c + s) r, r =
#: sqrt(1/2)) that are each ray's direction (x and y), in RAYS order.
_RAY_UX = np.array([0, 2, 3, 5, 1], dtype=np.intp)
_RAY_UY = np.array([1, 3, 6, 0, 4], dtype=np.intp)
#: The lowest set bit of each byte (0 for 0): the first patch at the minimum.
_LOW_BIT = np.array([0] + [(b & -b).bit_length() - 1 for b in range(1, 256)],
                    dtype=np.intp)


def _nearest(d2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Each column's minimum of ``d2`` (k, n), k <= 8, and the first row holding it
    (as a loop keeping the earlier row on ties would): ``argmin`` along the short
    axis costs several times more than these four passes."""
    best = d2.min(axis=0)
    at = np.equal(d2, best).view(np.uint8)
    at *= _ROW_BITS[: len(d2)]
    return best, _LOW_BIT.take(np.bitwise_or.reduce(at, axis=0))


_ROW_BITS = (1 << np.arange(8, dtype=np.uint8))[:, None]


class _NumpyTick:
    """The numpy step and observation pass (the previous ``ForagingWorld``'s)."""

    # plain attributes here (the compiled world's are properties of its flags)
    _inside: Any = None
    _under: Any = None
    _seen: Any = None

    @property
    def _cs(self) -> np.ndarray:  # what relative() reads: this pass's cos, sin
        return np.stack([self._cos, self._sin])

    @_cs.setter
    def _cs(self, value: np.ndarray) -> None:  # the compiled world's __init__
        self._cos, self._sin = value.copy()

    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance one tick with one action per agent.

        Returns ``(obs (n, d) float32, rewards (n,) float32, terminations (n,) bool,
        truncations (n,) bool)``. Rewards are the food units each agent unloaded at
        the station this tick. No agent ever terminates; all truncate together when
        ``t`` reaches ``max_cycles`` (stepping on is allowed and keeps them truncated).
        """
        self._require_reset()
        a = self._check_actions(actions)
        if self._stale:
            self._observe()  # refresh the caches the step reads
        cfg = self._config
        n = cfg.n_agents
        x, y = self._pos
        # rotate
        h = self._h
        h += self._turn_table.take(a)
        h -= (h >= PI32) * _TWO_PI32
        h += (h < -PI32) * _TWO_PI32
        _clip(h, -PI32, _BELOW_PI32)
        # move forward (headings of movers did not change: cached cos/sin apply)
        mv = self._move_table.take(a)
        size = np.float32(cfg.arena_size)
        nx = self._cos * mv
        nx += x
        _clip(nx, np.float32(0), size)
        ny = self._sin * mv
        ny += y
        _clip(ny, np.float32(0), size)
        if self._n_obstacles:
            blocked = np.zeros(n, dtype=bool)
            d = np.empty(n, dtype=np.float32)
            t = np.empty(n, dtype=np.float32)
            for ox, oy, r in self._obstacles:
                np.subtract(nx, ox, out=d)
                d *= d
                np.subtract(ny, oy, out=t)
                t *= t
                d += t
                blocked |= d < r * r
            stay = np.flatnonzero(blocked)
            nx[stay] = x[stay]
            ny[stay] = y[stay]
        if cfg.agent_radius > 0:
            self._resolve_bodies(x, y, nx, ny)
        x[:] = nx
        y[:] = ny
        # load: the patch under the agent, if it has food and the agent has room
        stored = self._stored
        loaders = np.flatnonzero(
            (a == LOAD_FOOD) & self._under & (stored < cfg.capacity)
        )
        if loaders.size:
            self._load(loaders)
        # unload inside the station (most ticks nobody does: nothing to count)
        unload = (a == UNLOAD_FOOD) & self._inside
        if unload.any():
            unloaded = stored * unload
            stored -= unloaded
            self._add_deposits(unloaded)
            rewards = unloaded.astype(np.float32)
        else:
            rewards = np.zeros(n, dtype=np.float32)
        # regrowth
        if cfg.regrowth > 0:
            self._regrow_acc += cfg.regrowth
            units = math.floor(self._regrow_acc)
            if units:
                self._regrow_acc -= units
                np.minimum(self._amounts + units, self._amounts0, out=self._amounts)
        self._t += 1
        obs = self._observe()
        terminations = np.zeros(n, dtype=bool)
        truncations = np.full(n, self._t >= cfg.max_cycles, dtype=bool)
        return obs, rewards, terminations, truncations


    def _observe(self) -> np.ndarray:
        cfg = self._config
        n = cfg.n_agents
        x, y = self._pos
        buf = np.empty((self.n_columns, n), dtype=np.float32)
        c = np.cos(self._h)
        s = np.sin(self._h)
        self._cos, self._sin = c, s
        sx, sy = self._station_xy()
        dist = _target(sx, sy, x, y, c, s, buf[0], buf[1])
        self._inside = dist <= np.float32(cfg.station_radius)
        buf[2] = self._inside
        self._food_columns(x, y, c, s, buf[3], buf[4], buf[5])
        buf[6] = self._stored
        row = 7
        for wx, wy in self._waypoint_xys():
            _target(wx, wy, x, y, c, s, buf[row], buf[row + 1])
            row += 2
        self._ray_columns(x, y, c, s, buf[row : row + len(RAYS)])
        row += len(RAYS)
        if cfg.sense_agents:
            self._agent_columns(x, y, c, s, buf[row : row + 5])
            row += 5
        if math.isfinite(cfg.sight_range):
            buf[row] = self._seen
        self._stale = False
        return buf.T

    def _station_xy(self) -> Any:
        """The station's x and y for the observation pass (scalars here; one per
        agent in a world of several arenas)."""
        return self._station

    def _waypoint_xys(self) -> Any:
        """Each waypoint's x and y for the observation pass."""
        return self._waypoints

    def _food_columns(
        self,
        x: np.ndarray,
        y: np.ndarray,
        c: np.ndarray,
        s: np.ndarray,
        dist: np.ndarray,
        ang: np.ndarray,
        below: np.ndarray,
    ) -> None:
        """Nearest patch with food: distance and angle to its centre; its amount if
        the agent is inside it. Caches ``_near`` (patch index) and ``_under``."""
        n = len(x)
        active = np.flatnonzero(self._amounts > 0)
        if active.size == 0:
            dist.fill(self.no_food_distance)
            ang.fill(0.0)
            below.fill(0.0)
            self._near = np.zeros(n, dtype=np.intp)
            self._under = np.zeros(n, dtype=bool)
            self._seen = np.zeros(n, dtype=bool)
            return
        px, py = self._patch_xy
        if n <= _BATCH_PATCHES and len(active) <= 8:
            # few agents: all patches in one pass of (patches, n) arrays
            d2 = np.subtract(x, px.take(active)[:, None])
            d2 *= d2
            tmp = np.subtract(y, py.take(active)[:, None])
            tmp *= tmp
            d2 += tmp
            best, first = _nearest(d2)
            near = active.take(first)
        else:
            near, best = self._nearest_loop(x, y, active)
        self._near = near
        r = np.float32(self._config.patch_radius)
        self._under = best <= r * r
        np.multiply(self._amounts.astype(np.float32).take(near), self._under, out=below)
        _target(px.take(near), py.take(near), x, y, c, s, dist, ang)
        sight = self._config.sight_range
        if math.isfinite(sight):
            # the nearest patch with food is the nearest seen one, if it is seen
            self._seen = best <= np.float32(sight) ** 2
            unseen = ~self._seen
            dist[unseen] = self.no_food_distance
            ang[unseen] = 0.0

    def _nearest_loop(self, x: np.ndarray, y: np.ndarray, active: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
        """The nearest of the ``active`` patches and its squared distance, one
        patch at a time over n-long buffers (many agents: the arrays stay in
        cache); :func:`_nearest`'s answer, bit for bit."""
        n = len(x)
        px, py = self._patch_xy
        best = np.empty(n, dtype=np.float32)
        near_f = np.full(n, active[0], dtype=np.float32)  # float32: SIMD-fast blends
        d2 = np.empty(n, dtype=np.float32)
        tmp = np.empty(n, dtype=np.float32)
        for k, p in enumerate(active):
            np.subtract(x, px[p], out=d2)
            np.multiply(d2, d2, out=d2)
            np.subtract(y, py[p], out=tmp)
            np.multiply(tmp, tmp, out=tmp)
            np.add(d2, tmp, out=d2)
            if k == 0:
                best, d2 = d2, best
                continue
            # near_f += (d2 < best) * (p - near_f), in place
            np.subtract(np.float32(p), near_f, out=tmp)
            tmp *= d2 < best
            near_f += tmp
            np.minimum(best, d2, out=best)
        return near_f.astype(np.intp), best

    def _ray_columns(
        self,
        x: np.ndarray,
        y: np.ndarray,
        c: np.ndarray,
        s: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """Distance along each ray to the first wall or obstacle, capped at
        ``sensor_range``."""
        half = np.float32(self._config.arena_size / 2)
        cap = np.float32(self._config.sensor_range)
        hx = half - x
        hy = half - y
        r2 = np.float32(math.sqrt(0.5))
        if len(x) <= _BATCH_RAYS and len(out) == len(RAYS):
            # few agents: every ray in one pass of (rays, n) arrays, the same
            # float32 operations as the loop below (so the same bits)
            u = np.empty((8, len(x)), dtype=np.float32)
            u[0] = c
            u[1] = s
            np.subtract(c, s, out=u[2])
            np.add(c, s, out=u[3])
            u[2:4] *= r2
            np.negative(u[:4], out=u[4:])  # -(a * b) is (-a) * b, exactly
            ux = u.take(_RAY_UX, axis=0)
            uy = u.take(_RAY_UY, axis=0)
            with np.errstate(divide="ignore", invalid="ignore"):
                tx = np.copysign(half, ux)
                tx += hx
                tx /= ux
                ty = np.copysign(half, uy)
                ty += hy
                ty /= uy
                np.fmin(tx, ty, out=out)
                np.fmin(out, cap, out=out)
                if self._n_obstacles:
                    self._obstacle_rays(x, y, c, s, out)
            return
        tx = np.empty_like(x)
        ty = np.empty_like(x)
        with np.errstate(divide="ignore", invalid="ignore"):
            for k, (_, angle) in enumerate(RAYS):
                if angle == 0.0:
                    ux, uy = c, s
                elif angle == math.pi / 2:
                    ux, uy = -s, c
                elif angle == -math.pi / 2:
                    ux, uy = s, -c
                elif angle > 0:
                    ux, uy = (c - s) * r2, (s + c) * r2
                else:
                    ux, uy = (c + s) * r2, (s - c) * r2
                # distance to the wall the ray points at, per axis:
                # ((L/2) sign(u) + (L/2 - x)) / u ; nan/inf when parallel -> fmin skips
                np.copysign(half, ux, out=tx)
                tx += hx
                tx /= ux
                np.copysign(half, uy, out=ty)
                ty += hy
                ty /= uy
                o = out[k]
                np.fmin(tx, ty, out=o)
                np.fmin(o, cap, out=o)
            if self._n_obstacles:
                self._obstacle_rays(x, y, c, s, out)

    def _obstacle_rays(
        self,
        x: np.ndarray,
        y: np.ndarray,
        c: np.ndarray,
        s: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """Shorten the rays in ``out`` to the first obstacle they hit.

        Per obstacle, its centre in the agent's frame is (lx, ly); a ray of direction
        u hits at t = b - sqrt(r^2 - e^2), with b and e the centre's components along
        and across u. For the five rays these share terms (left and right have the
        same e^2; the diagonals' b and e swap). Since agents are outside obstacles,
        t >= 0 exactly for hits ahead; t < 0 (behind) and nan (miss) are dropped by
        keeping the largest 1/t, seeded with 1/sensor_range. (t is shifted by a tiny
        eps so an agent touching an obstacle reads 0, not a rounding-negative miss.)
        """
        r2 = np.float32(math.sqrt(0.5))
        eps = np.float32(_EPS)
        inv = np.full(
            (len(RAYS), len(x)), np.float32(1.0 / (self._config.sensor_range + _EPS))
        )
        lx = np.empty_like(x)
        ly = np.empty_like(x)
        t = np.empty_like(x)
        for ox, oy, r in self._obstacles:
            rr = r * r
            dx = ox - x
            dy = oy - y
            np.multiply(dx, c, out=lx)
            np.multiply(dy, s, out=t)
            lx += t
            np.multiply(dy, c, out=ly)
            dx *= s
            ly -= dx
            u = lx + ly
            u *= r2  # along ahead-left, across ahead-right
            v = lx - ly
            v *= r2  # along ahead-right, across ahead-left (sign irrelevant)
            # (b, e^2) per ray, in RAYS order
            sq_a = np.subtract(rr, ly * ly)
            sq_lr = np.subtract(rr, lx * lx)
            sq_al = np.subtract(rr, v * v)
            sq_ar = np.subtract(rr, u * u)
            for arr in (sq_a, sq_lr, sq_al, sq_ar):
                np.sqrt(arr, out=arr)  # nan where the line misses the disk
            for k, b, sq, sign in (
                (0, lx, sq_a, 1),
                (1, u, sq_al, 1),
                (2, v, sq_ar, 1),
                (3, ly, sq_lr, 1),
                (4, ly, sq_lr, -1),
            ):
                if sign > 0:
                    np.subtract(b, sq, out=t)
                else:
                    np.add(b, sq, out=t)
                    np.negative(t, out=t)  # b = -ly for the right ray
                t += eps
                np.divide(1.0, t, out=t)
                np.fmax(inv[k], t, out=inv[k])
        np.divide(1.0, inv, out=inv)
        inv -= eps
        np.maximum(inv, 0, out=inv)
        np.fmin(out, inv, out=out)


    def _add_deposits(self, unloaded: np.ndarray) -> None:
        """Count the units unloaded this tick (per agent) into the ledger."""
        self._deposited += int(unloaded.sum(dtype=np.int64))



class _NumpyArenaTick:
    """The previous ``ArenaWorld``'s observation overrides and ledger."""

    @property
    def _apx(self) -> np.ndarray:  # (P, N): each agent's arena's patches
        return np.ascontiguousarray(self._kpx[self.arena_of].T)

    @property
    def _apy(self) -> np.ndarray:
        return np.ascontiguousarray(self._kpy[self.arena_of].T)

    def _add_deposits(self, unloaded: np.ndarray) -> None:
        self._deposited += np.bincount(self.arena_of, weights=unloaded,
                                       minlength=self.n_arenas).astype(np.int64)


    # ---------------------------------------------------------------- observe
    def _station_xy(self) -> tuple[np.ndarray, np.ndarray]:
        return self._asx, self._asy  # each agent's own arena's station

    def _waypoint_xys(self) -> np.ndarray:
        return self._awp  # (W, 2, N): each agent's own arena's waypoints

    def _food_columns(self, x: np.ndarray, y: np.ndarray, c: np.ndarray,
                      s: np.ndarray, dist: np.ndarray, ang: np.ndarray,
                      below: np.ndarray) -> None:
        """As the single world's, each agent over its own arena's patches: the same
        float32 operations in the same order, so the same bits."""
        n = len(x)
        p = self._amounts.shape[1]
        has = self._amounts > 0  # (K, P)
        if n <= _BATCH_PATCHES and p <= 8:
            # all patches in one pass of (P, n) arrays
            d2 = np.subtract(x, self._apx)
            d2 *= d2
            tmp = np.subtract(y, self._apy)
            tmp *= tmp
            d2 += tmp
            if not has.all():
                d2 += self._empty_patches(has)
            best, near = _nearest(d2)
        else:
            near, best = self._nearest_loop_arenas(x, y, has)
        # an arena with no food left: every patch at inf, so near is 0 (an empty
        # patch: nothing below), best is inf (nothing under, nothing seen)
        self._near = near
        r = np.float32(self._config.patch_radius)
        self._under = best <= r * r
        flat = self._flat_base + near
        np.multiply(self._amounts.reshape(-1).take(flat), self._under, out=below,
                    casting="unsafe")  # exact: small ints, or 0
        kx, ky = self._kpxy
        _target(kx.take(flat), ky.take(flat), x, y, c, s, dist, ang)
        sight = self._config.sight_range
        if math.isfinite(sight):  # inf (no food in the arena) is never in sight
            self._seen = best <= np.float32(sight) ** 2
        else:  # every agent of an arena with food
            self._seen = has.any(axis=1).take(self.arena_of)
        if not self._seen.all():
            unseen = ~self._seen
            dist[unseen] = self.no_food_distance
            ang[unseen] = 0.0

    def _empty_patches(self, has: np.ndarray) -> np.ndarray:
        """(P, n) float32: +inf where the patch is empty in that agent's arena, else
        0 (added to the squared distances); remade only when a patch empties."""
        key = has.tobytes()
        got = getattr(self, "_empty_cache", None)
        if got is None or got[0] != key:
            inf = np.where(has.T.take(self.arena_of, axis=1), np.float32(0),
                           np.float32(np.inf)).astype(np.float32)
            got = self._empty_cache = (key, inf)
        return got[1]

    def _nearest_loop_arenas(self, x: np.ndarray, y: np.ndarray, has: np.ndarray
                             ) -> tuple[np.ndarray, np.ndarray]:
        """The nearest patch with food of each agent's arena and its squared
        distance (inf, patch 0 where none), one patch at a time over n-long
        buffers (many agents); :func:`~hfa_marl.envs.world._nearest`'s answer."""
        n = len(x)
        best = np.full(n, np.inf, dtype=np.float32)
        near_f = np.zeros(n, dtype=np.float32)
        d2 = np.empty(n, dtype=np.float32)
        tmp = np.empty(n, dtype=np.float32)
        a = self.arena_of
        for q in range(has.shape[1]):
            if not has[:, q].any():
                continue
            np.subtract(x, self._apx[q], out=d2)
            np.multiply(d2, d2, out=d2)
            np.subtract(y, self._apy[q], out=tmp)
            np.multiply(tmp, tmp, out=tmp)
            np.add(d2, tmp, out=d2)
            if not has[:, q].all():
                d2[~has[a, q]] = np.inf  # this patch is empty in that arena
            np.subtract(np.float32(q), near_f, out=tmp)
            tmp *= d2 < best
            near_f += tmp
            np.minimum(best, d2, out=best)
        return near_f.astype(np.intp), best



class NumpyWorld(_NumpyTick, ForagingWorld):
    pass


class NumpyArenaWorld(_NumpyArenaTick, _NumpyTick, ArenaWorld):
    pass


# ----------------------------------------------------------------- helpers
def _bits(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    if a.dtype == np.float32:
        return a.view(np.uint32)
    if a.dtype == np.float64:
        return a.view(np.uint64)
    return a


def assert_same_bits(got: Any, want: Any, msg: str = "",
                     zero_sign_cols: list[int] | None = None) -> None:
    """Equal bits (float32 +0.0 and -0.0 differ, NaNs compare by payload); in the
    columns ``zero_sign_cols`` of (n, d) arrays, a zero may be either zero (numpy's
    own fmin is not position-independent there; see the module doc)."""
    got = np.asarray(got)
    want = np.asarray(want)
    assert got.shape == want.shape and got.dtype == want.dtype, msg
    g, w = _bits(got), _bits(want)
    diff = g != w
    if zero_sign_cols and diff.any():
        zero = np.zeros_like(diff)
        zero[:, zero_sign_cols] = True
        both_zero = (got == 0) & (want == 0)
        diff &= ~(zero & both_zero)
    if diff.any():
        where = np.argwhere(diff)[:5]
        raise AssertionError(
            f"{msg}: {int(diff.sum())} values differ, first at {where.tolist()}: "
            f"got {got[tuple(where[0])]!r}, want {want[tuple(where[0])]!r}"
        )


def _ray_cols(world: ForagingWorld) -> list[int]:
    return [world.column_index[name] for name, _ in RAYS]


def assert_same_state(fast: ForagingWorld, ref: ForagingWorld, msg: str) -> None:
    assert_same_bits(fast.positions, ref.positions, f"{msg} positions")
    assert_same_bits(fast.headings, ref.headings, f"{msg} headings")
    assert_same_bits(fast.stored, ref.stored, f"{msg} stored")
    assert_same_bits(fast._amounts, ref._amounts, f"{msg} amounts")
    if isinstance(fast, ArenaWorld):
        assert fast.ledgers() == ref.ledgers(), msg
        for r1, r2 in zip(fast._rngs, ref._rngs, strict=True):
            assert r1.bit_generator.state == r2.bit_generator.state, msg
    else:
        assert fast.food_ledger() == ref.food_ledger(), msg
        assert fast._rng.bit_generator.state == ref._rng.bit_generator.state, msg
    assert_same_bits(fast._near, ref._near, f"{msg} near")
    assert_same_bits(fast._under, ref._under, f"{msg} under")
    assert_same_bits(fast._inside, ref._inside, f"{msg} inside")
    if math.isfinite(fast.config.sight_range) or isinstance(fast, ArenaWorld):
        assert_same_bits(fast._seen, ref._seen, f"{msg} seen")


def assert_same_step(got: tuple, want: tuple, world: ForagingWorld, msg: str) -> None:
    assert_same_bits(got[0], want[0], f"{msg} obs", _ray_cols(world))
    assert got[0].flags.f_contiguous, msg
    for g, w, what in zip(got[1:], want[1:], ("rewards", "terms", "truncs"),
                          strict=True):
        assert_same_bits(g, w, f"{msg} {what}")


def _actions(rng: np.random.Generator, n: int) -> np.ndarray:
    if rng.random() < 0.25:  # a tick of everybody loading: contested patches
        return np.full(n, LOAD_FOOD)
    return rng.choice(6, size=n, p=[0.4, 0.15, 0.15, 0.2, 0.07, 0.03])


@pytest.fixture(params=["batched", "loop"])
def reference_variant(request, monkeypatch):
    """Run the reference in each of its two variants."""
    big = 10**9 if request.param == "batched" else 0
    monkeypatch.setitem(globals(), "_BATCH_PATCHES", big)
    monkeypatch.setitem(globals(), "_BATCH_RAYS", big)
    return request.param


def _trajectory(fast: ForagingWorld, ref: ForagingWorld, reset: dict, ticks: int,
                seed: int, forager: bool = False) -> int:
    """Step both worlds with the same actions (random; or the hand-coded forager's,
    which crowds patches, with a few random ones); return the ticks on which some
    patch was contested."""
    obs = fast.reset(**reset)
    assert_same_bits(obs, ref.reset(**reset), "reset obs", _ray_cols(fast))
    assert_same_state(fast, ref, "reset")
    rng = np.random.default_rng(seed)
    policy = HandCodedForager(fast.columns, fast.actions, fast.config.capacity,
                              no_food_distance=fast.no_food_distance)
    policy.reset(fast.n_agents)
    contests = 0
    for t in range(ticks):
        if forager:
            a = policy.act(obs)
            mix = rng.random(len(a)) < 0.1
            a[mix] = rng.integers(0, 6, int(mix.sum()))
        else:
            a = _actions(rng, fast.n_agents)
        stored, amounts = fast.stored.copy(), fast._amounts.copy()
        got = fast.step(a)
        contests += int(_was_contested(a, stored, amounts, fast, ref))
        assert_same_step(got, ref.step(a), fast, f"tick {t}")
        assert_same_state(fast, ref, f"tick {t}")
        obs = got[0]
    return contests


def _was_contested(a, stored, amounts, fast, ref) -> bool:
    """Whether this tick had more loaders on some patch than it had units (from
    the reference's caches, still those of the tick's start)."""
    cap = fast.config.capacity
    loaders = np.flatnonzero((a == LOAD_FOOD) & ref._under & (stored < cap))
    if not loaders.size:
        return False
    arena = fast.arena_of[loaders] if isinstance(fast, ArenaWorld) else 0
    g = arena * amounts.shape[-1] + ref._near[loaders]
    return bool((np.bincount(g, minlength=amounts.size) > amounts.reshape(-1)).any())


# ------------------------------------------------------------------- tests
WORLDS = [
    {},
    {"n_agents": 1},
    {"n_agents": 17, "food_per_patch": 2},
    {"n_agents": 30, "n_obstacles": 3, "n_waypoints": 2, "food_per_patch": 3},
    {"n_agents": 40, "sight_range": 15.0, "regrowth": 0.2, "food_per_patch": 2,
     "n_food_patches": 8},
    {"n_agents": 20, "food_per_patch": 1, "arena_size": 40.0, "patch_radius": 6.0,
     "n_food_patches": 3},
    {"n_agents": 25, "n_food_patches": 12, "food_per_patch": 2, "patch_radius": 3.0},
    {"n_agents": 12, "n_food_patches": 0},
    {"n_agents": 30, "sense_agents": True, "sight_range": 12.0, "crowd_radius": 4.0},
    {"n_agents": 40, "agent_radius": 0.5, "arena_size": 30.0, "n_obstacles": 2,
     "obstacle_radius": 3.0, "n_food_patches": 3, "patch_radius": 3.0},
    {"n_agents": 50, "agent_radius": 0.4, "sense_agents": True, "sight_range": 10.0,
     "n_obstacles": 2, "n_waypoints": 3, "regrowth": 0.05, "n_food_patches": 5,
     "food_per_patch": 3, "arena_size": 60.0},
    {"n_agents": 33, "n_obstacles": 6, "obstacle_radius": 8.0, "sensor_range": 40.0,
     "arena_size": 120.0, "turn_rate": 0.5, "speed": 2.5},
]


@pytest.mark.parametrize("kw", WORLDS, ids=lambda kw: ",".join(
    f"{k}={v}" for k, v in kw.items()) or "defaults")
def test_random_trajectories_equal_the_numpy_tick(kw, reference_variant):
    for seed in (0, 7):
        _trajectory(ForagingWorld(**kw), NumpyWorld(**kw), {"seed": seed}, 150,
                    seed)


@pytest.mark.parametrize("kw", [
    {},
    {"n_agents": 6, "n_waypoints": 2, "sight_range": 15.0, "food_per_patch": 2},
    {"n_agents": 9, "n_food_patches": 12, "food_per_patch": 1, "patch_radius": 3.0,
     "regrowth": 0.1},
    {"n_agents": 4, "food_per_patch": 1, "arena_size": 40.0, "patch_radius": 6.0,
     "n_food_patches": 3},
])
@pytest.mark.parametrize("n_arenas", [1, 4])
def test_arenas_equal_the_numpy_tick(kw, n_arenas, reference_variant):
    seeds = [3 + 5 * k for k in range(n_arenas)]
    _trajectory(ArenaWorld(n_arenas=n_arenas, **kw),
                NumpyArenaWorld(n_arenas=n_arenas, **kw), {"seeds": seeds}, 200, 1)


@pytest.mark.parametrize("kw", [
    {"n_agents": 40, "food_per_patch": 3, "n_food_patches": 3, "arena_size": 50.0,
     "regrowth": 0.3},
    {"n_agents": 40, "food_per_patch": 3, "arena_size": 40.0, "n_food_patches": 3,
     "n_obstacles": 1, "obstacle_radius": 3.0, "sight_range": 25.0, "n_waypoints": 1,
     "regrowth": 0.3},
    {"n_agents": 40, "food_per_patch": 3, "agent_radius": 0.5, "sense_agents": True,
     "n_food_patches": 2, "arena_size": 40.0, "regrowth": 0.3},
])
def test_foragers_crowding_patches_equal_the_numpy_tick(kw, reference_variant):
    """The hand-coded forager drives agents onto few small, regrowing patches:
    many loads, patches contested (the numpy ``_load`` and its random priorities)
    and emptied."""
    contests = _trajectory(ForagingWorld(**kw), NumpyWorld(**kw), {"seed": 2}, 300, 2,
                           forager=True)
    assert contests >= 10


def test_arena_foragers_equal_the_numpy_tick(reference_variant):
    kw = {"n_agents": 12, "food_per_patch": 3, "n_food_patches": 2,
          "sight_range": 30.0, "arena_size": 40.0, "regrowth": 0.3}
    contests = _trajectory(ArenaWorld(n_arenas=5, **kw),
                           NumpyArenaWorld(n_arenas=5, **kw),
                           {"seeds": [9, 2, 7, 4, 1]}, 300, 4, forager=True)
    assert contests >= 10


def test_many_agents_equal_the_numpy_tick(reference_variant):
    """Past the reference's 4,096-agent switch (its loop variant either way)."""
    kw = {"n_agents": 5000, "n_obstacles": 2, "n_waypoints": 1, "sight_range": 30.0,
          "food_per_patch": 50}
    _trajectory(ForagingWorld(**kw), NumpyWorld(**kw), {"seed": 3}, 12, 3)


EDGE_LAYOUT = Layout(
    station=(50.0, 50.0),
    patches=((30.0, 50.0, 5), (70.0, 50.0, 5), (10.0, 10.0, 0), (90.0, 90.0, 3),
             (50.0, 20.0, 2), (58.0, 20.0, 2)),
    obstacles=((50.0, 80.0, 5.0), (5.0, 50.0, 5.0), (100.0, 70.0, 4.0)),
    waypoints={"corner": (0.0, 0.0), "wall": (100.0, 30.0)},
)
#: exact places: the station's centre (equidistant from two patches) and edge,
#: patch edges (d^2 == r^2) and two touching patches' common point, walls and
#: corners, touching obstacles (one at a wall), a waypoint's position, one step
#: (speed 1) from touching an obstacle
EDGE_POSITIONS = [
    (50.0, 50.0), (55.0, 50.0), (34.0, 50.0), (26.0, 50.0), (66.0, 50.0),
    (54.0, 20.0), (54.0, 24.0), (0.0, 0.0), (100.0, 100.0), (100.0, 0.0),
    (0.0, 100.0), (0.0, 50.0), (100.0, 50.0), (50.0, 0.0), (50.0, 100.0),
    (50.0, 75.0), (10.0, 50.0), (0.0, 45.0), (100.0, 66.0), (96.0, 70.0),
    (100.0, 30.0), (90.0, 94.0), (10.0, 14.0), (45.0, 80.0), (44.0, 80.0),
    (50.0, 74.0),
]
EDGE_HEADINGS = [0.0, math.pi / 2, -math.pi / 2, math.pi, -math.pi, math.pi / 4,
                 -math.pi / 4, 3 * math.pi / 4, -3 * math.pi / 4, 1e-7, -1e-7,
                 float(_BELOW_PI32), float(-PI32), 0.39269908169872414 / 2,
                 math.pi - 0.39269908169872414]


@pytest.mark.parametrize("kw", [
    {},
    {"sight_range": 20.0},
    {"sense_agents": True, "sight_range": 25.0},
    {"agent_radius": 0.5},
])
def test_exact_edges_equal_the_numpy_tick(kw, reference_variant):
    """Agents exactly on walls, corners, patch and station edges, touching
    obstacles, equidistant from two patches, with headings along the axes and
    diagonals (rays parallel to a wall: divisions by zero), stepped with every
    action."""
    n = len(EDGE_POSITIONS)
    cfg = {"n_agents": n, "layout": EDGE_LAYOUT, "capacity": 3, **kw}
    fast, ref = ForagingWorld(**cfg), NumpyWorld(**cfg)
    fast.reset(0)
    ref.reset(0)
    pos = np.array(EDGE_POSITIONS)
    if kw.get("agent_radius"):  # bodies: one agent per place, no overlaps
        pos[:, 1] = np.where(pos[:, 0] == 54.0, pos[:, 1] + 1e-3 * np.arange(n),
                             pos[:, 1])
    stored = np.arange(n) % 4
    for k in range(len(EDGE_HEADINGS)):
        heads = np.roll(np.array(EDGE_HEADINGS * 2)[:n], k)
        for w in (fast, ref):
            w.place(np.arange(n), position=pos, heading=heads, stored=stored)
        assert_same_bits(fast.observe(), ref.observe(), f"heading set {k}",
                         _ray_cols(fast))
        assert_same_state(fast, ref, f"heading set {k}")
        for action in range(6):
            a = np.full(n, action)
            a[::3] = (action + 1) % 6
            assert_same_step(fast.step(a), ref.step(a), fast, f"{k} {action}")
            assert_same_state(fast, ref, f"{k} {action}")


def test_a_corner_ray_reads_one_zero_at_every_index():
    """The one tie numpy does not settle (module doc): an agent in a corner facing
    it has a ray that meets both walls at distance 0 (+0.0 along x, -0.0 along
    y). The compiled pass reads -0.0 wherever the agent is in the arrays; numpy
    reads +0.0 at the first index of its SIMD loop's tail (agent 16 here, in the
    one-ray-at-a-time variant), -0.0 elsewhere."""
    n = 24
    fast, ref = ForagingWorld(n_agents=n), NumpyWorld(n_agents=n)
    fast.reset(0)
    ref.reset(0)
    ahead = fast.column_index["range-ahead"]
    got = []
    for i in range(n):  # agent i in the corner (100, 0), facing it
        pos = np.column_stack([np.full(n, 50.0), np.linspace(20, 80, n)])
        pos[i] = (100.0, 0.0)
        for w in (fast, ref):
            w.place(np.arange(n), position=pos, heading=-math.pi / 4)
        obs, want = fast.observe(), ref.observe()
        assert_same_bits(obs, want, f"agent {i}", _ray_cols(fast))
        got.append(obs[i, ahead])
        assert want[i, ahead] == 0.0
    assert np.array_equal(_bits(np.array(got)),
                          np.full(n, _bits(np.array([-0.0], np.float32))[0]))


def test_emptied_patches_and_no_food_left(reference_variant):
    """Loading empties patches one by one until no food is left (the no-food
    sentinel), with contests on the last units."""
    cfg = {"n_agents": 8, "layout": Layout(
        station=(50.0, 50.0),
        patches=((20.0, 20.0, 3), (20.0, 28.0, 1), (80.0, 80.0, 2)))}
    fast, ref = ForagingWorld(**cfg), NumpyWorld(**cfg)
    fast.reset(1)
    ref.reset(1)
    pos = np.array([(20, 20), (20, 21), (21, 20), (20, 28), (20, 26), (80, 80),
                    (81, 80), (50, 50)], dtype=float)
    for w in (fast, ref):
        w.place(np.arange(8), position=pos, heading=0.5)
    for t in range(6):
        a = np.full(8, LOAD_FOOD)
        a[7] = UNLOAD_FOOD
        assert_same_step(fast.step(a), ref.step(a), fast, f"tick {t}")
        assert_same_state(fast, ref, f"tick {t}")
    assert fast.food_ledger()["in_patches"] == 0
    assert (fast.observe()[:, fast.column_index["distance-to(nearest-food)"]]
            == np.float32(fast.no_food_distance)).all()


def test_min_max_rules_are_numpys():
    """The kernels' maximum, minimum, fmin and fmax against numpy's on special
    values (NaN, signed zeros, infinities), in arrays of whole SIMD blocks (where
    numpy gives the second operand of a +0.0/-0.0 tie at every position)."""
    from hfa_marl.envs import _world_kernels as k

    special = np.array([np.nan, -0.0, 0.0, 1.0, -1.0, np.inf, -np.inf, 3.5, PI32,
                        -PI32], dtype=np.float32)
    a, b = (g.ravel() for g in np.meshgrid(special, special))
    m = 64 * math.ceil(len(a) / 64)
    a, b = np.resize(a, m), np.resize(b, m)
    out = np.empty((4, m), dtype=np.float32)
    k.minmax(a, b, out)
    for row, ufunc in zip(out, (np.maximum, np.minimum, np.fmin, np.fmax),
                          strict=True):
        want = ufunc(a, b)
        nan = np.isnan(want)
        assert (np.isnan(row) == nan).all(), ufunc
        assert_same_bits(row[~nan], want[~nan], ufunc.__name__)


def test_clip_of_the_kernels_is_the_step_clip():
    """The step's clip (numpy's maximum then minimum) at the bounds: signed
    zeros and the headings' [-pi, pi) bounds."""
    from hfa_marl.envs import _world_kernels as k

    vals = np.array([-0.0, 0.0, -1e-30, 1e-30, 100.0, 100.00001, -PI32, PI32,
                     _BELOW_PI32, -3.2, 3.2], dtype=np.float32)
    for lo, hi in ((np.float32(0), np.float32(100)), (-PI32, _BELOW_PI32)):
        want = vals.copy()
        _clip(want, lo, hi)
        out = np.empty((4, len(vals)), dtype=np.float32)
        k.minmax(np.full_like(vals, lo), vals, out)  # maximum(lo, v)
        mid = out[0].copy()
        k.minmax(mid, np.full_like(vals, hi), out)  # minimum(v, hi)
        assert_same_bits(out[1], want, f"clip {lo} {hi}")


def test_headings_wrap_like_the_numpy_step():
    """Turning across +-pi, from the bounds themselves."""
    n = 64
    fast, ref = ForagingWorld(n_agents=n), NumpyWorld(n_agents=n)
    fast.reset(0)
    ref.reset(0)
    h = np.concatenate([np.linspace(-PI32, PI32, 32, dtype=np.float32),
                        np.array([_BELOW_PI32, -PI32, np.nextafter(-PI32, 0),
                                  PI32 - _TWO_PI32 / 16] * 8, dtype=np.float32)])
    for w in (fast, ref):
        w._h[:] = h  # exact float32 headings (place() wraps through float64)
        w._stale = True
    for t in range(40):
        a = np.where(np.arange(n) % 2 == t % 2, 1, 2)
        assert_same_step(fast.step(a), ref.step(a), fast, f"tick {t}")
        assert_same_state(fast, ref, f"tick {t}")


@pytest.mark.parametrize("bad", [
    np.array([0, 1, 6, 2]), np.array([0, -1, 0, 0]), np.array([0, 1, 2, 9], np.int8),
    np.array([0, 1, 2, 3.5]), np.array([0, 1, 2, True], dtype=object),
    np.array([True, False, True, False]), np.array([0, 1, 2, 2**40]),
])
def test_invalid_actions_raise_the_same_and_change_nothing(bad):
    fast, ref = ForagingWorld(n_agents=4), NumpyWorld(n_agents=4)
    fast.reset(2)
    ref.reset(2)
    with pytest.raises(ValueError) as got:
        fast.step(bad)
    with pytest.raises(ValueError) as want:
        ref.step(bad)
    assert str(got.value) == str(want.value)
    assert_same_state(fast, ref, "after the error")
    assert fast.t == 0
    a = np.array([0, 3, 4, 1])
    assert_same_step(fast.step(a), ref.step(a), fast, "next step")


@pytest.mark.parametrize("dtype", [np.int8, np.uint8, np.int32, np.uint64,
                                   np.float32, np.float64])
def test_other_action_dtypes_and_read_only_arrays(dtype):
    fast, ref = ForagingWorld(n_agents=7), NumpyWorld(n_agents=7)
    fast.reset(4)
    ref.reset(4)
    rng = np.random.default_rng(0)
    for t in range(20):
        a = rng.integers(0, 6, 7).astype(dtype)
        if t % 2:
            a.flags.writeable = False
        assert_same_step(fast.step(a), ref.step(a), fast, f"{dtype} {t}")
    assert_same_step(fast.step([0, 1, 2, 3, 4, 5, 0]),
                     ref.step([0, 1, 2, 3, 4, 5, 0]), fast, "a list")
    assert_same_state(fast, ref, str(dtype))


def test_place_and_relative_after_the_compiled_pass():
    """place() marks the caches stale; relative() and target_positions() read
    the pass's cosines, sines and nearest patches."""
    kw = {"n_agents": 20, "sight_range": 25.0, "n_waypoints": 1}
    fast, ref = ForagingWorld(**kw), NumpyWorld(**kw)
    fast.reset(5)
    ref.reset(5)
    rng = np.random.default_rng(1)
    for t in range(30):
        if t % 7 == 3:
            idx = rng.choice(20, 5, replace=False)
            pos = rng.uniform(0, 100, (5, 2))
            heading = rng.uniform(-4, 4, 5)
            for w in (fast, ref):
                w.place(idx, position=pos, heading=heading)
        a = _actions(rng, 20)
        assert_same_step(fast.step(a), ref.step(a), fast, f"tick {t}")
        for target in ("station", "nearest-food", "waypoint-1", "nearest-agent",
                       "crowd"):
            for got, want in zip(fast.target_positions(target),
                                 ref.target_positions(target), strict=True):
                assert_same_bits(got, want, target)
            pts, ok = fast.target_positions(target)
            for got, want in zip(fast.relative(pts, ok), ref.relative(pts, ok),
                                 strict=True):
                assert_same_bits(got, want, f"relative {target}")


def test_a_copied_world_steps_as_the_original():
    import copy

    kw = {"n_agents": 15, "n_obstacles": 2, "food_per_patch": 3}
    w = ForagingWorld(**kw)
    w.reset(3)
    rng = np.random.default_rng(0)
    for _ in range(5):
        w.step(_actions(rng, 15))
    twin = copy.deepcopy(w)
    for t in range(30):
        a = _actions(rng, 15)
        assert_same_step(twin.step(a), w.step(a), w, f"tick {t}")
        assert_same_state(twin, w, f"tick {t}")


def test_importing_the_world_does_not_load_numba():
    """numba is loaded by a world's first observation, not by the import."""
    code = (
        "import sys\n"
        "from hfa_marl.envs.world import ForagingWorld\n"
        "import hfa_marl.envs\n"
        "w = ForagingWorld(n_agents=3)\n"
        "assert 'numba' not in sys.modules, 'imported numba'\n"
        "w.reset(0)\n"
        "assert 'numba' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
