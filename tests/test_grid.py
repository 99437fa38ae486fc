"""The neighbour grid against brute force: nearest (with and without a limit),
crowd counts and centroids, close pairs, on random, clustered and coincident
points, with cells of any size and candidate chunks small enough to split."""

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


@SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    n=st.integers(1, 120),
    size=st.sampled_from([1.0, 10.0, 500.0]),
    layout=st.sampled_from(["uniform", "cluster", "lattice"]),
    cell=st.floats(0.01, 2.0),
    radius=st.floats(0.0, 1.5),
    chunk=st.sampled_from([7, 64, 1 << 16]),
)
def test_grid_agrees_with_brute_force(seed, n, size, layout, cell, radius, chunk):
    old = G.CHUNK
    G.CHUNK = chunk
    try:
        x, y = points(seed, n, size, layout)
        grid = G.Grid(x, y, size, cell * size)
        d2 = brute_d2(x, y)
        everyone = np.arange(n)
        r = radius * size
        # nearest, unlimited and limited
        j, got = G.nearest(grid, everyone, np.inf, 1.5 * size)
        if n > 1:
            want = d2.min(axis=1)
            np.testing.assert_array_equal(got, want)
            assert np.all(d2[everyone, j] == want)  # a nearest one, ties any
        else:
            assert j[0] == -1 and got[0] == np.inf
        j, got = G.nearest(grid, everyone, r, 1.5 * size)
        r2 = np.float32(r * r)
        has = (d2 <= r2).any(axis=1) if n > 1 else np.zeros(1, bool)
        # a boundary a float32 rounding away may go either way
        edge = (np.abs(d2 - r2) <= 1e-5 * max(r2, 1e-30)).any(axis=1)
        assert np.all((j >= 0)[~edge] == has[~edge])
        found = j >= 0
        if found.any():
            np.testing.assert_array_equal(got[found], d2.min(axis=1)[found])
        # crowd: count and centroid
        count, cx, cy = G.crowd(grid, everyone, r)
        inside = d2 <= r2
        ok = ~edge
        np.testing.assert_array_equal(count[ok], inside.sum(axis=1)[ok])
        some = ok & (count > 0)
        for i in np.flatnonzero(some)[:20]:
            k = np.flatnonzero(inside[i])
            assert cx[i] == pytest.approx(x[k].astype(float).mean(), abs=1e-4 * size)
            assert cy[i] == pytest.approx(y[k].astype(float).mean(), abs=1e-4 * size)
        # close pairs (strict), each once
        i, jj, _pd2 = G.close_pairs(grid, everyone, r)
        got_pairs = {
            (min(a, b), max(a, b)) for a, b in zip(i.tolist(), jj.tolist(), strict=True)
        }
        assert len(got_pairs) == i.size
        a, b = np.nonzero(np.triu(d2 < r2, 1))
        assert got_pairs == set(zip(a.tolist(), b.tolist(), strict=True))
    finally:
        G.CHUNK = old


def test_query_subsets_and_moved_positions():
    """Pairs with one end in the query set are found once; distances may be read at
    positions within D of the binned ones, searching 2 D further."""
    rng = np.random.default_rng(0)
    x, y = (rng.uniform(0, 50, 400).astype(np.float32) for _ in range(2))
    grid = G.Grid(x, y, 50.0, 3.0)
    mx = np.clip(x + rng.uniform(-0.5, 0.5, 400).astype(np.float32), 0, 50)
    my = np.clip(y + rng.uniform(-0.5, 0.5, 400).astype(np.float32), 0, 50)
    q = np.flatnonzero(rng.random(400) < 0.3)
    i, j, _ = G.close_pairs(grid, q, 1.0, at=(mx, my), reach=1.0 + 2 * 0.75)
    d2 = brute_d2(mx, my)
    a, b = np.nonzero(d2 < 1.0)
    inq = np.isin(a, q) | np.isin(b, q)
    want = {(min(u, v), max(u, v)) for u, v in zip(a[inq], b[inq], strict=True)}
    got = {(min(u, v), max(u, v)) for u, v in zip(i.tolist(), j.tolist(), strict=True)}
    assert got == want and len(got) == i.size


def test_overlapping_pair_and_sparse_worlds():
    pos = np.array([[0, 0], [10, 10], [10.5, 10], [99, 99]], dtype=np.float32)
    assert G.overlapping_pair(pos, 100.0, 1.0) == (1, 2)
    assert G.overlapping_pair(pos, 100.0, 0.4) is None
    # two points in opposite corners of a big arena: still each other's nearest
    x = np.array([0.0, 1000.0], np.float32)
    grid = G.Grid(x, x.copy(), 1000.0, 0.5)
    j, d2 = G.nearest(grid, np.arange(2), np.inf, 1500.0)
    assert j.tolist() == [1, 0] and d2[0] == np.float32(2e6)


def test_a_jam_in_one_cell_is_chunked():
    """10,000 points on one spot: memory stays in chunks and the answers exact."""
    n = 10_000
    x = np.full(n, 5.0, np.float32)
    x[::2] = 5.001
    y = np.full(n, 5.0, np.float32)
    grid = G.Grid(x, y, 10.0, 1.0)
    count, _cx, _ = G.crowd(grid, np.arange(0, n, 997), 0.5)
    assert np.all(count == n - 1)
    _j, d2 = G.nearest(grid, np.arange(0, n, 997), np.inf, 15.0)
    assert np.all(d2 == 0)


@pytest.mark.parametrize("layout", ["uniform", "cluster", "lattice"])
def test_senses_both_paths_agree_with_brute_force(layout):
    """senses() answers sparse cells from pairs and full cells from cell sums and
    rings: both must give the brute-force crowd and nearest."""
    for seed in range(4):
        x, y = points(seed, 600, 40.0, layout)
        grid = G.Grid(x, y, 40.0, 5.0 / 3)
        cid = grid._cy * grid.nc + grid._cx
        occ = np.bincount(cid, minlength=grid.nc**2)[cid]
        assert (occ >= G.DENSE_CELL).any() or layout == "uniform"
        count, cx, cy, j, d2 = G.senses(grid, np.arange(600), 5.0, 12.0, 60.0)
        bd2 = brute_d2(x, y)
        r2 = np.float32(25.0)
        edge = (np.abs(bd2 - r2) <= 1e-4).any(axis=1)
        inside = bd2 <= r2
        np.testing.assert_array_equal(count[~edge], inside.sum(axis=1)[~edge])
        for i in np.flatnonzero(~edge & (count > 0))[:50]:
            k = np.flatnonzero(inside[i])
            assert cx[i] == pytest.approx(x[k].astype(float).mean(), abs=1e-3)
            assert cy[i] == pytest.approx(y[k].astype(float).mean(), abs=1e-3)
        want = bd2.min(axis=1)
        seen = want <= np.float32(144.0)
        np.testing.assert_array_equal(j >= 0, seen)
        np.testing.assert_array_equal(d2[seen], want[seen])
