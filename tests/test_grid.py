"""The neighbour grid against brute force: nearest (with and without a limit),
crowd counts and centroids, close pairs, on random, clustered and coincident
points, with cells of any size the grid allows (as wide as the radius, much
wider, and capped by the cells-per-point limit)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hfa_marl.envs import grid as G

SETTINGS = settings(
    max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def points(seed: int, n: int, size: float, layout: str) -> tuple[np.ndarray, ...]:
    rng = np.random.default_rng(seed)
    if layout == "uniform":
        p = rng.uniform(0, size, (n, 2))
    elif layout == "cluster":  # a jam: most points within a unit
        p = rng.uniform(0.5, 0.52, (n, 2)) * size
        p[: n // 10] = rng.uniform(0, size, (n // 10, 2))
    elif layout == "edges":  # on the walls and corners, exactly
        p = rng.choice([0.0, size], (n, 2))
        p[: n // 2, 0] = rng.uniform(0, size, n // 2)
    else:  # on a lattice: many exact ties, and coincident points
        p = rng.integers(0, 4, (n, 2)) * (size / 4)
    p = p.astype(np.float32)
    return np.ascontiguousarray(p[:, 0]), np.ascontiguousarray(p[:, 1])


def brute_d2(x, y):
    dx = x[None, :] - x[:, None]
    dy = y[None, :] - y[:, None]
    d2 = (dx * dx + dy * dy).astype(np.float32)
    np.fill_diagonal(d2, np.inf)
    return d2


def brute_nearest(d2, limit2):
    """Lowest index among the nearest within ``d2 <= limit2``; -1 if none."""
    n = len(d2)
    ok = (d2 <= limit2) & ~np.eye(n, dtype=bool)
    masked = np.where(ok, d2, np.inf)
    best = masked.min(axis=1) if n else np.zeros(0)
    j = np.array(
        [
            np.flatnonzero(masked[i] == best[i])[0] if ok[i].any() else -1
            for i in range(n)
        ],
        dtype=np.int64,
    )
    return j, best.astype(np.float32)


@SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 150),
    size=st.sampled_from([1.0, 10.0, 500.0]),
    layout=st.sampled_from(["uniform", "cluster", "lattice", "edges"]),
    radius=st.floats(0.0, 1.5),
    wider=st.sampled_from([1.0, 1.7, 40.0]),
)
def test_grid_agrees_with_brute_force(seed, n, size, layout, radius, wider):
    x, y = points(seed, n, size, layout)
    r = radius * size
    grid = G.Grid(x, y, size, r * wider)
    assert grid.cell >= r or grid.nc <= 2
    d2 = brute_d2(x, y)
    # nearest, unlimited and limited: the exact index (ties to the lower one)
    for limit in (np.inf, r, 0.3 * r):
        j, got = G.nearest(grid, limit)
        want_j, want = brute_nearest(d2, np.float32(limit * limit))
        np.testing.assert_array_equal(j, want_j)
        np.testing.assert_array_equal(got, want)
    # senses: crowd within r, nearest within a sight of 2r
    count, cx, cy, j = G.senses(grid, r, 2 * r)
    got = G.distance2(grid, j)
    r2 = np.float32(r * r)
    inside = d2 <= r2
    np.testing.assert_array_equal(count, inside.sum(axis=1))
    want_j, want = brute_nearest(d2, np.float32(4 * r * r))
    np.testing.assert_array_equal(j, want_j)
    np.testing.assert_array_equal(got, want)
    for i in range(n):
        k = np.flatnonzero(inside[i])
        if k.size:  # float64 sums of float32 values: exact, in any order
            assert cx[i] == x[k].astype(np.float64).sum() / k.size
            assert cy[i] == y[k].astype(np.float64).sum() / k.size
        else:
            assert np.isnan(cx[i]) and np.isnan(cy[i])
    c2, x2, _y2 = G.crowd(grid, r)
    np.testing.assert_array_equal(c2, count)
    np.testing.assert_array_equal(x2, cx)
    # close pairs (strict), each once, i < j
    i, jj, pd2 = G.close_pairs(grid, r)
    assert np.all(i < jj)
    got_pairs = set(zip(i.tolist(), jj.tolist(), strict=True))
    assert len(got_pairs) == i.size
    a, b = np.nonzero(np.triu(d2 < r2, 1))
    assert got_pairs == set(zip(a.tolist(), b.tolist(), strict=True))
    np.testing.assert_array_equal(pd2, d2[i, jj])


@SETTINGS
@given(
    seed=st.integers(0, 10**6),
    n=st.integers(1, 300),
    size=st.sampled_from([10.0, 100.0]),
    layout=st.sampled_from(["uniform", "cluster", "edges", "lattice"]),
    radius=st.sampled_from([0.01, 0.1, 0.3]),
    sight=st.sampled_from([1.0, 2.0, np.inf]),
)
def test_agent_columns_match_senses_and_the_numpy_columns(
    seed, n, size, layout, radius, sight
):
    """The fused pass of the world's agent columns: ``senses``' four arrays, and
    the columns as the world's numpy ``_target`` computes them, bit for bit."""
    from hfa_marl.envs.world import PI32, _target

    x, y = points(seed, n, size, layout)
    h = np.random.default_rng(seed).uniform(-np.pi, np.pi, n).astype(np.float32)
    c, s = np.cos(h), np.sin(h)
    r = radius * size
    limit = sight * r
    far = 7.5
    grid = G.Grid(x, y, size, r, with_rank=True)
    out = np.full((5, n), np.nan, np.float32)
    j, count, cx, cy, ly_n, ly_c = G.agent_columns(grid, r, limit, c, s, far, out)
    for ang, ly in ((out[1], ly_n), (out[4], ly_c)):
        np.arctan2(ly, ang, out=ang)
        np.putmask(ang, ang >= PI32, -PI32)
    want = G.senses(G.Grid(x, y, size, r), r, limit)
    for got, w in zip((count, cx, cy, j), want, strict=True):
        np.testing.assert_array_equal(got, w)
    # the columns as ForagingWorld._agent_columns computed them in numpy
    cols = np.empty((5, n), np.float32)
    found = j >= 0
    jj = np.where(found, j, np.arange(n))
    _target(x.take(jj), y.take(jj), x, y, c, s, cols[0], cols[1])
    cols[0][~found] = far
    cols[1][~found] = 0.0
    cols[2] = count
    some = count > 0
    tx = np.where(some, cx, x).astype(np.float32)
    ty = np.where(some, cy, y).astype(np.float32)
    _target(tx, ty, x, y, c, s, cols[3], cols[4])
    cols[3][~some] = far
    cols[4][~some] = 0.0
    np.testing.assert_array_equal(out.view(np.int32), cols.view(np.int32))


def test_close_pairs_among_a_subset_lead_with_the_subset():
    rng = np.random.default_rng(0)
    x, y = (rng.uniform(0, 50, 400).astype(np.float32) for _ in range(2))
    grid = G.Grid(x, y, 50.0, 3.0)
    q = np.flatnonzero(rng.random(400) < 0.3)
    i, j, _ = G.close_pairs(grid, 3.0, among=q)
    inq = np.isin(np.arange(400), q)
    assert inq[i].all()
    both = inq[j]
    assert np.all(i[both] < j[both])
    d2 = brute_d2(x, y)
    a, b = np.nonzero(np.triu(d2 < 9.0, 1))
    sel = inq[a] | inq[b]
    want = set(zip(a[sel].tolist(), b[sel].tolist(), strict=True))
    got = {(min(u, v), max(u, v)) for u, v in zip(i.tolist(), j.tolist(), strict=True)}
    assert got == want and len(got) == i.size


def test_a_radius_wider_than_the_cells_is_refused():
    x = np.zeros(1000, np.float32)
    grid = G.Grid(x, x, 100.0, 1.0)
    assert grid.cell < 5.0
    with pytest.raises(ValueError, match="wider than the grid's cells"):
        G.senses(grid, 5.0, 10.0)
    with pytest.raises(ValueError, match="wider than the grid's cells"):
        G.close_pairs(grid, 5.0)


def test_overlapping_pair_and_sparse_worlds():
    pos = np.array([[0, 0], [10, 10], [10.5, 10], [99, 99]], dtype=np.float32)
    assert G.overlapping_pair(pos, 100.0, 1.0) == (1, 2)
    assert G.overlapping_pair(pos, 100.0, 0.4) is None
    # two points in opposite corners of a big arena: still each other's nearest
    x = np.array([0.0, 1000.0], np.float32)
    grid = G.Grid(x, x.copy(), 1000.0, 0.5)
    j, d2 = G.nearest(grid)
    assert j.tolist() == [1, 0] and d2[0] == np.float32(2e6)
    # a lone point has no nearest and no crowd
    grid = G.Grid(x[:1], x[:1], 1000.0, 5.0)
    count, cx, _, j = G.senses(grid, 5.0, np.inf)
    assert count[0] == 0 and np.isnan(cx[0]) and j[0] == -1


def test_a_jam_in_one_cell():
    """10,000 points on two spots a hair apart: exact answers, no n x n memory."""
    n = 10_000
    x = np.full(n, 5.0, np.float32)
    x[::2] = 5.001
    y = np.full(n, 5.0, np.float32)
    grid = G.Grid(x, y, 10.0, 1.0)
    assert grid.occupancy().min() == n
    count, _cx, _, j = G.senses(grid, 0.5, np.inf)
    assert np.all(count == n - 1)
    assert np.all(G.distance2(grid, j) == 0)
    # the nearest of each point is the lowest other index on its own spot
    assert j[0] == 2 and j[1] == 3 and j[2] == 0 and j[3] == 1


def test_occupancy_and_rank():
    x, y = points(3, 300, 40.0, "cluster")
    grid = G.Grid(x, y, 40.0, 2.0)
    scale = grid.nc / grid.size
    cid = np.clip((y.astype(np.float64) * scale).astype(int), 0, grid.nc - 1) * grid.nc
    cid += np.clip((x.astype(np.float64) * scale).astype(int), 0, grid.nc - 1)
    np.testing.assert_array_equal(grid.occupancy(), np.bincount(cid)[cid])
    np.testing.assert_array_equal(grid.order[grid.rank], np.arange(300))
    # sorted by cell, then by index (a stable sort)
    np.testing.assert_array_equal(grid.order, np.argsort(cid, kind="stable"))


def reference_resolve(world, x0, y0, x, y):
    """The bodies rule of ``ForagingWorld._resolve_bodies`` written plainly: every
    pair of agents (no grid, no lists), numpy passes, the same float32 and float64
    steps. The compiled kernel must give the same bits."""
    from hfa_marl.envs.world import _MAX_FIX_PASSES, COLLISION_ROUNDS, min_distance

    cfg = world.config
    r = cfg.agent_radius
    x, y = x.copy(), y.copy()
    n = len(x)
    pi, pj = np.triu_indices(n, 1)
    m = np.float32(r)
    size = np.float32(cfg.arena_size)
    lo_x, hi_x = np.maximum(x - m, 0), np.minimum(x + m, size)
    lo_y, hi_y = np.maximum(y - m, 0), np.minimum(y + m, size)
    obstacles = world.obstacles.astype(np.float64)
    two_r2 = np.float32((2.0 * r) ** 2)
    target = np.float32(2.0 * r * (1 + 1e-4))
    for _ in range(COLLISION_ROUNDS):
        ux, uy = x[pi] - x[pj], y[pi] - y[pj]
        d2 = ux * ux + uy * uy
        disp = (x != x0) | (y != y0)
        k = np.flatnonzero((d2 < two_r2) & (disp[pi] | disp[pj]))
        if k.size == 0:
            break
        i, j, ux, uy = pi[k], pj[k], ux[k], uy[k]
        d = np.sqrt(d2[k])
        same = d == 0
        ux[same] = x0[i[same]] - x0[j[same]]
        uy[same] = y0[i[same]] - y0[j[same]]
        d[same] = np.hypot(ux[same], uy[same])
        with np.errstate(invalid="ignore", divide="ignore"):
            push = np.where(d > 0, (target - d) / (2 * d), 0).astype(np.float32)
        ends = np.concatenate([i, j])
        px = np.bincount(ends, np.concatenate([ux * push, -ux * push]), minlength=n)
        py = np.bincount(ends, np.concatenate([uy * push, -uy * push]), minlength=n)
        who = np.unique(ends)
        nx = np.clip(x[who] + px[who].astype(np.float32), lo_x[who], hi_x[who])
        ny = np.clip(y[who] + py[who].astype(np.float32), lo_y[who], hi_y[who])
        bad = np.zeros(who.size, bool)
        for ox, oy, orad in obstacles:
            bad |= (nx.astype(np.float64) - ox) ** 2 + (
                ny.astype(np.float64) - oy
            ) ** 2 < orad * orad
        x[who[~bad]] = nx[~bad]
        y[who[~bad]] = ny[~bad]
    lim = np.float32(min_distance(r) ** 2)
    for _ in range(_MAX_FIX_PASSES):
        dx, dy = x[pi] - x[pj], y[pi] - y[pj]
        disp = (x != x0) | (y != y0)
        k = np.flatnonzero((dx * dx + dy * dy < lim) & (disp[pi] | disp[pj]))
        if k.size == 0:
            return x, y
        back = np.concatenate([pi[k], pj[k]])
        back = back[disp[back]]
        x[back], y[back] = x0[back], y0[back]
    return x0.copy(), y0.copy()


@pytest.mark.parametrize(
    "n, size, radius, obstacles, spread",
    [
        (300, 30.0, 0.5, 0, 1.0),  # crowded: many pushes, some sent back
        (400, 40.0, 0.6, 2, 1.0),  # with obstacles
        (300, 30.0, 0.5, 0, 0.0),  # neighbours proposing the same spot
        (52, 12.0, 0.6, 0, 1.0),  # a jam: rounds leave overlaps, fix passes
        (1500, 110.0, 0.5, 3, 1.0),  # many cells: movers far apart in memory
    ],
)
def test_bodies_kernel_matches_the_plain_rule(n, size, radius, obstacles, spread):
    from hfa_marl.envs import ForagingWorld

    world = ForagingWorld(
        n_agents=n,
        arena_size=size,
        agent_radius=radius,
        n_obstacles=obstacles,
        n_food_patches=2,
        obstacle_radius=3.0,
        patch_radius=1.5,
        station_radius=2.0,
    )
    for seed in range(3):
        world.reset(seed)
        x0, y0 = (a.copy() for a in world.positions.T.astype(np.float32))
        rng = np.random.default_rng(seed)
        step = rng.uniform(-1, 1, (2, n)).astype(np.float32) * spread
        still = rng.random(n) < 0.3
        step[:, still] = 0
        x = np.clip(x0 + step[0], 0, np.float32(size))
        y = np.clip(y0 + step[1], 0, np.float32(size))
        if spread == 0:  # neighbours proposing the very same spot (their midpoint)
            d2 = brute_d2(x0, y0)
            for i in range(0, n, 2):
                j = int(np.argmin(d2[i]))
                if d2[i, j] < 1.0:
                    x[i] = x[j] = (x0[i] + x0[j]) / 2
                    y[i] = y[j] = (y0[i] + y0[j]) / 2
                    d2[:, [i, j]] = np.inf
        want = reference_resolve(world, x0, y0, x, y)
        got_x, got_y = x.copy(), y.copy()
        world._resolve_bodies(x0, y0, got_x, got_y)
        np.testing.assert_array_equal(got_x, want[0])
        np.testing.assert_array_equal(got_y, want[1])
