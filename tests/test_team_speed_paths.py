"""The team's fast paths agree with the simple versions they replaced: the team
target (one pass over all teams instead of a lexsort), the shared ``sees``, the
members' done flags and the members' rows with the team-target columns."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import load_library
from hfa_marl.controllers import Team
from hfa_marl.envs import ForagingWorld, Layout


@pytest.fixture(scope="module")
def lib():
    return load_library()


def _world(n: int, sight: float = 20.0) -> ForagingWorld:
    layout = Layout(station=(50.0, 50.0),
                    patches=((10.0, 10.0, 50), (90.0, 90.0, 50), (90.0, 10.0, 50),
                             (10.0, 90.0, 50)))
    return ForagingWorld(n_agents=n, sight_range=sight, layout=layout,
                         max_cycles=10**6)


def reference_team_target(team: Team, bottom, sensed: str):
    """The team target as first written: lexsort by team then distance."""
    n = bottom.n_agents
    agents, t_all = np.asarray(team.agents), team._agent_team
    mine = t_all >= 0
    a, t = agents[mine], t_all[mine]
    pos, ok = bottom.target_positions(sensed)
    me = np.asarray(bottom.positions)
    count = np.bincount(t, minlength=team.n_teams).astype(np.float64)
    cx = np.bincount(t, weights=me[a, 0], minlength=team.n_teams) / count
    cy = np.bincount(t, weights=me[a, 1], minlength=team.n_teams) / count
    cand = np.flatnonzero(np.asarray(ok)[a])
    best = np.zeros((team.n_teams, 2))
    sees = np.zeros(team.n_teams, dtype=bool)
    if len(cand):
        tc = t[cand]
        p = np.asarray(pos, dtype=np.float64)[a[cand]]
        d = np.hypot(p[:, 0] - cx[tc], p[:, 1] - cy[tc])
        order = np.lexsort((d, tc))
        first = order[np.r_[True, tc[order][1:] != tc[order][:-1]]]
        best[tc[first]] = p[first]
        sees[tc[first]] = True
    xy = np.zeros((n, 2))
    valid = np.zeros(n, dtype=bool)
    xy[a] = best[t]
    valid[a] = sees[t]
    return xy, valid, sees


def _layouts(n: int, rng: np.random.Generator):
    """Team splits: in order and all agents, shuffled, and some agents left out."""
    perm = rng.permutation(n)
    yield [range(0, n // 2), range(n // 2, n)]
    yield [perm[:5].tolist(), perm[5:12].tolist(), perm[12:].tolist()]
    yield [perm[3:9].tolist(), perm[12:14].tolist(), perm[20:].tolist()]


def _agree(team: Team, world: ForagingWorld) -> None:
    fast = team._team_target(world, "nearest-food")
    ref = reference_team_target(team, world, "nearest-food")
    assert np.array_equal(fast[0].astype(np.float64), ref[0])
    assert np.array_equal(fast[1], ref[1])
    assert np.array_equal(fast[2], ref[2])


def test_team_target_agrees_with_the_lexsort_version(lib):
    n = 30
    world = _world(n)
    rng = np.random.default_rng(3)
    for teams in _layouts(n, rng):
        team = Team(world, ["harvest"], teams=teams, library=lib)
        for trial in range(15):
            world.reset(trial)
            world.place(np.arange(n), position=rng.uniform(0, 100, (n, 2)))
            world.observe()
            _agree(team, world)


def test_team_target_ties_go_to_the_first_agent_as_before(lib):
    """Two patches exactly as far from the centroid: the first sensing agent in
    the team's order picks."""
    n = 4
    world = _world(n, sight=10.0)
    for teams in ([[0, 1], [2, 3]], [[1, 0], [3, 2]]):
        team = Team(world, ["harvest"], teams=teams, library=lib)
        world.reset(0)
        world.place(np.arange(n), position=[(12.0, 12.0), (88.0, 88.0),
                                            (88.0, 12.0), (12.0, 88.0)])
        world.observe()
        _agree(team, world)
        xy, _, _ = team._team_target(world, "nearest-food")
        first = teams[0][0]
        assert tuple(xy[0]) == ((10.0, 10.0) if first == 0 else (90.0, 90.0))


def test_no_agent_sensing_food_gives_no_target(lib):
    world = _world(6, sight=1.0)
    team = Team(world, ["harvest"], teams=[[0, 1, 2], [3, 4, 5]], library=lib)
    world.reset(0)
    world.place(np.arange(6), position=[(50.0, 50.0)] * 6)
    world.observe()
    _agree(team, world)
    assert not team._team_target(world, "nearest-food")[2].any()


def test_target_positions_of_agents_that_sense_none_are_zero():
    world = _world(20)
    world.reset(1)
    world.place(np.arange(20), position=np.random.default_rng(0).uniform(0, 100,
                                                                         (20, 2)))
    world.observe()
    pos, ok = world.target_positions("nearest-food")
    assert ok.any() and not ok.all()
    assert np.array_equal(pos[~ok], np.zeros(((~ok).sum(), 2), dtype=np.float32))
    assert np.array_equal(pos[ok], world.patch_centers[world._near[ok]])


def test_shared_sees_done_flags_and_member_rows_agree(lib):
    """A coordinator over squads (share=True) for some ticks: each tick the squads'
    ``sees`` from the shared target, their done flags and the members' rows match
    the simple formulas."""
    from hfa_marl.envs.coach import colony_runner

    n = 40
    world = ForagingWorld(n_agents=n, sight_range=20.0, arena_size=100.0,
                          n_food_patches=4, food_per_patch=300, max_cycles=10**6)
    runner = colony_runner(lib, world, 5, 4)
    squads = runner.team.world
    obs = world.reset(0)
    runner.reset(0)
    for _ in range(60):
        runner.team.sense(obs)  # as act_array does, checked before it runs
        xy, valid = squads._shared["team-food"]
        t = squads._agent_team
        ref_sees = np.bincount(t, weights=valid[squads.agents],
                               minlength=squads.n_teams) > 0
        assert np.array_equal(squads._sees[:, 0], ref_sees)
        mc = squads.current[squads.team_of]
        done = np.zeros(len(squads.members), dtype=bool)
        for k in set(mc.tolist()) - {-1}:
            rt = squads._runtimes[k]
            if rt is not None:
                done[mc == k] = rt.done[0][mc == k]
        assert np.array_equal(squads.member_done(), done)
        dist, ang = world.relative(xy, valid)
        ref_rows = np.hstack([obs, np.column_stack(
            [dist, ang, valid.astype(np.float64)])[squads.members]])
        assert np.array_equal(squads._rows.astype(np.float64), ref_rows)
        obs, *_ = world.step(runner.act_array(obs))


@pytest.mark.parametrize("scale", ["arena", "mixed", "tiny"])
def test_team_sums_equal_the_sequential_bincount(lib, scale, monkeypatch):
    """The reduceat path (taken when the sum is exact in any order) and the
    bincount fallback both give the in-order float64 sums, bit for bit."""
    n = 60
    world = _world(n)
    rng = np.random.default_rng(7)
    for teams in ([range(0, 20), range(20, 50), range(50, 60)],
                  [rng.permutation(n)[:30].tolist(), list(range(30, 31))]):
        team = Team(world, ["harvest"], teams=teams, library=lib)
        m = len(team._ta)
        for _ in range(20):
            v = rng.uniform(0, 1000, (m, 2))
            if scale == "mixed":
                v *= 10.0 ** rng.integers(-8, 2, (m, 2))
            elif scale == "tiny":
                v[rng.integers(0, m)] = (1e-30, 0.0)
            v = v.astype(np.float32)
            ref = np.stack([np.bincount(team._tt, weights=v[:, j],
                                        minlength=team.n_teams) for j in (0, 1)], 1)
            if scale == "arena" and team._torder is None:  # the reduceat path
                with monkeypatch.context() as mp:
                    mp.setattr(np, "bincount", None)
                    assert np.array_equal(team._team_sums(v), ref)
            assert np.array_equal(team._team_sums(v), ref)


def test_the_hierarchy_benchmark_accounts_for_every_part(capsys):
    """benchmarks/teams.py --part hierarchy at a small scale: the buckets are
    timed, none negative (the broadcast is the remainder of act_array)."""
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parent.parent / "benchmarks" / "teams.py"
    spec = importlib.util.spec_from_file_location("_teams_benchmark", path)
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    out = bench.hierarchy_timing(n_agents=200, squad=10, per=5, ticks=5)
    assert out["members"] > 0 and out["sense"] > 0
    assert out["broadcast"] >= 0 and out["controllers"] >= out["sense"]
    assert "controllers / members" in capsys.readouterr().out


@pytest.mark.parametrize("upper", [[[2, 0], [3, 1]], [[3], [0, 2]], [[1, 3, 0, 2]]])
def test_team_target_of_a_coordinator_over_shuffled_squads(lib, upper):
    """Upper teams listing their squads out of order (agents not in team order:
    the stable order path) or leaving squads out (agents of no team)."""
    n = 24
    world = _world(n, sight=30.0)
    squads = Team(world, ["harvest", "go-to__A__team-food"], library=lib,
                  teams=[range(0, 6), range(6, 12), range(12, 18), range(18, 24)])
    colony = Team(squads, ["harvest"], teams=upper, library=lib, share=True,
                  aggregate=[], stats=())
    assert colony._torder is not None or len(colony._ta) < n or len(upper) == 1
    rng = np.random.default_rng(11)
    for trial in range(20):
        world.reset(trial)
        world.place(np.arange(n), position=rng.uniform(0, 100, (n, 2)))
        world.observe()
        _agree(colony, world)
        colony._compute_targets(world.observe())  # shares down, as sense does
        squads._compute_targets(world.observe())
        _, valid = squads._shared["team-food"]
        ref = np.bincount(squads._agent_team, weights=valid[squads.agents],
                          minlength=squads.n_teams) > 0
        assert np.array_equal(squads._sees[:, 0], ref)
        v = rng.uniform(0, 100, (len(colony._ta), 2)).astype(np.float32)
        ref = np.stack([np.bincount(colony._tt, weights=v[:, j],
                                    minlength=colony.n_teams) for j in (0, 1)], 1)
        assert np.array_equal(colony._team_sums(v), ref)


def test_relative_with_the_observation_pass_headings_is_the_same():
    """``relative`` reuses the cos/sin of the last observation pass when the world
    is fresh; the answer is the one computed from the headings."""
    world = _world(50)
    world.reset(2)
    rng = np.random.default_rng(5)
    for _ in range(5):
        world.step(rng.integers(0, 3, 50))
        pts = rng.uniform(0, 100, (50, 2)).astype(np.float32)
        valid = rng.random(50) < 0.8
        fast = world.relative(pts, valid)
        assert not world._stale
        world._stale = True
        slow = world.relative(pts, valid)
        world._stale = False
        assert np.array_equal(fast[0], slow[0]) and np.array_equal(fast[1], slow[1])


class _Sensed:
    """A stand-in for a Spatial world: given positions and sensed targets."""

    def __init__(self, me: np.ndarray, pos: np.ndarray, ok: np.ndarray):
        self.n_agents = len(me)
        self.positions = me
        self._pos, self._ok = pos, ok

    def target_positions(self, sensed: str):
        return self._pos, self._ok


def _compiled_agrees(team: Team, fake: _Sensed) -> None:
    fast = team._team_target(fake, "nearest-food")
    ref = team._team_target_numpy(fake, "nearest-food")
    lex = reference_team_target(team, fake, "nearest-food")
    for f, r in zip(fast, ref, strict=True):
        assert f.dtype == r.dtype and f.shape == r.shape
        assert np.array_equal(f, r, equal_nan=f.dtype.kind == "f")
        if f.dtype.kind == "f":  # bit for bit: signed zeros too
            assert np.array_equal(np.signbit(f), np.signbit(r))
    if np.isfinite(fake.positions).all() and np.isfinite(fake._pos).all():
        assert np.array_equal(fast[0].astype(np.float64), lex[0])
        assert np.array_equal(fast[1], lex[1]) and np.array_equal(fast[2], lex[2])


def _random_sensing(rng, n: int, dtype, kind: str):
    """Agents' positions and what they sense: random, clustered on few patches
    (many equal offsets), symmetric (exact ties), near-ties within an ulp."""
    me = rng.uniform(0, 100, (n, 2))
    if kind == "random":
        pos = rng.uniform(0, 100, (n, 2))
    elif kind == "patches":
        pos = rng.choice(np.array([[10.0, 10.0], [90.0, 90.0], [50.0, 20.0]]), n)
    elif kind == "symmetric":
        me = np.tile([[40.0, 40.0], [60.0, 60.0], [40.0, 60.0], [60.0, 40.0]],
                     (n // 4 + 1, 1))[:n]
        pos = rng.choice(np.array([[30.0, 50.0], [70.0, 50.0], [50.0, 30.0],
                                   [50.0, 70.0]]), n)
    else:  # near ties: targets an ulp or so apart, far from the centroid
        base = rng.uniform(0, 100, (1, 2))
        pos = base + rng.integers(-2, 3, (n, 2)) * np.spacing(np.float32(100.0))
        me = rng.uniform(0, 1e-3, (n, 2)) + 50.0
    ok = rng.random(n) < rng.choice([0.0, 0.05, 0.3, 1.0])
    pos = np.where(ok[:, None], pos, 0.0)
    me, pos = me.astype(dtype), pos.astype(dtype)
    # like the world's read-only (2, n) transpose
    return _Sensed(np.ascontiguousarray(me.T).T, pos, ok)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("kind", ["random", "patches", "symmetric", "near"])
def test_compiled_team_target_agrees_with_numpy(lib, dtype, kind):
    """The compiled path against :meth:`Team._team_target_numpy` (and the lexsort
    version): team layouts in order, shuffled, partial and one team of all."""
    n = 40
    world = _world(n)
    rng = np.random.default_rng(17)
    layouts = [*_layouts(n, rng), [range(n)], [[i] for i in range(n)]]
    for teams in layouts:
        team = Team(world, ["harvest"], teams=teams, library=lib)
        for _ in range(25):
            _compiled_agrees(team, _random_sensing(rng, n, dtype, kind))


def test_compiled_team_target_of_coordinators_over_squads(lib):
    """Coordinators over squads, squads listed out of order and some left out."""
    n = 36
    world = _world(n)
    squads = Team(world, ["harvest"], library=lib,
                  teams=[range(a, a + 6) for a in range(0, n, 6)])
    rng = np.random.default_rng(5)
    for upper in ([[0, 1, 2], [3, 4, 5]], [[5, 1], [0, 3, 2]], [[4], [2, 0]]):
        colony = Team(squads, ["harvest"], teams=upper, library=lib, share=True,
                      aggregate=[], stats=())
        for kind in ("random", "patches", "symmetric", "near"):
            for _ in range(10):
                _compiled_agrees(colony, _random_sensing(rng, n, np.float32, kind))


def test_non_finite_positions_take_the_numpy_path(lib):
    """A NaN or infinite position: the kernel declines, numpy's NaN rules hold."""
    n = 12
    world = _world(n)
    team = Team(world, ["harvest"], teams=[range(0, 6), range(6, 12)], library=lib)
    rng = np.random.default_rng(2)
    for bad in (np.nan, np.inf):
        fake = _random_sensing(rng, n, np.float32, "random")
        fake._ok[:] = True
        fake._pos = fake._pos.copy()
        fake._pos[3] = (bad, 1.0)
        _compiled_agrees(team, fake)
        me = fake.positions.copy()
        me[7, 0] = bad
        _compiled_agrees(team, _Sensed(me, fake._pos, fake._ok))


def test_the_kernels_keep_every_possible_nearest():
    """The prune keeps each candidate within the margin of its team's least
    squared distance (and one of equal offsets): whatever ``np.hypot`` rounds,
    the nearest is among the survivors."""
    from hfa_marl import _team_kernels as k

    rng = np.random.default_rng(9)
    for _ in range(200):
        m = int(rng.integers(1, 30))
        me = rng.uniform(0, 10, (m, 2)).astype(np.float32)
        pos = rng.choice(rng.uniform(0, 10, (4, 2)), m).astype(np.float32)
        ok = rng.random(m) < 0.7
        a = np.arange(m, dtype=np.intp)
        got, dx, dy, cand, _ = k.near_candidates(
            pos, ok, me, a, a, np.array([0], np.intp), np.array([m], np.intp), True)
        if not ok.any():
            assert got == 0
            continue
        one = np.zeros(m, dtype=np.intp)  # the sums in order, as the kernel adds
        centre = np.array([np.bincount(one, weights=me[:, j])[0] for j in (0, 1)]) / m
        c = np.flatnonzero(ok)
        off = pos[c].astype(np.float64) - centre
        d = np.hypot(off[:, 0], off[:, 1])
        first = c[np.argmin(d)]
        assert first in cand[:got].tolist()
        assert len({(x, y) for x, y in zip(dx[:got], dy[:got], strict=True)}) == got


# ------------------------------------------------- the hierarchy's faster paths


class _IndexedSensed(_Sensed):
    """A Spatial stand-in that also gives the indexed form: agent ``j`` senses
    ``table[which[j]]`` (``which`` arbitrary where it senses none)."""

    def __init__(self, me, table, which, ok):
        pos = np.where(ok[:, None], table[np.where(ok, which, 0)], 0).astype(
            table.dtype)
        super().__init__(me, pos, ok)
        self._table, self._which = table, which

    def target_positions(self, sensed: str, *, indexed: bool = False):
        if indexed:
            return self._table, self._which, self._ok
        return self._pos, self._ok


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_indexed_team_target_agrees_with_numpy_and_lexsort(lib, dtype):
    """The kernels reading the world's own index (``target_positions(indexed=
    True)``) against the numpy path and the lexsort version: few rows sensed by
    many agents (equal offsets), ties, agents that sense none."""
    n = 48
    world = _world(n)
    rng = np.random.default_rng(23)
    layouts = [*_layouts(n, rng), [range(n)], [[i] for i in range(n)]]
    for teams in layouts:
        team = Team(world, ["harvest"], teams=teams, library=lib)
        for trial in range(20):
            k = int(rng.integers(1, 6))
            table = rng.uniform(0, 100, (k, 2))
            if trial % 4 == 0:  # two rows at one place: equal offsets, two rows
                table[-1] = table[0]
            which = rng.integers(0, k, n)
            which[rng.random(n) < 0.2] = 10**6  # junk where nothing is sensed
            ok = rng.random(n) < rng.choice([0.0, 0.2, 0.7, 1.0])
            which[~ok & (which == 10**6)] = 10**6
            which[ok] %= k
            me = np.ascontiguousarray(rng.uniform(0, 100, (n, 2)).astype(dtype).T).T
            fake = _IndexedSensed(me, table.astype(dtype), which, ok)
            _compiled_agrees(team, fake)


def test_indexed_target_positions_match_the_plain_form():
    """``target_positions(t, indexed=True)``: the same positions and flags as the
    plain form, for every target, with limited and unlimited sight and with no
    food left."""
    for sight in (20.0, float("inf")):
        world = _world(30, sight=sight)
        world.reset(3)
        rng = np.random.default_rng(4)
        world.place(np.arange(30), position=rng.uniform(0, 100, (30, 2)))
        world.observe()
        for empty in (False, True):
            if empty:
                world._amounts[:] = 0
                world._stale = True
            targets = ["station", "nearest-food", "nearest-agent", "crowd",
                       *world.waypoint_names]
            for target in targets:
                pos, ok = world.target_positions(target)
                table, which, ok2 = world.target_positions(target, indexed=True)
                assert np.array_equal(ok, ok2), (sight, empty, target)
                got = np.zeros_like(pos)
                got[ok] = np.asarray(table)[np.asarray(which)[ok]]
                assert np.array_equal(got, pos), (sight, empty, target)


def test_relative_compiled_and_in_place_are_the_numpy_bits():
    """``relative`` for many agents (one compiled pass, numpy's arctangent) and
    with ``out=``: bit for bit ``_target``'s numpy formulas."""
    from hfa_marl.envs.world import PI32, _target

    n = 3000
    world = _world(n)
    world.reset(1)
    rng = np.random.default_rng(8)
    for trial in range(6):
        world.step(rng.integers(0, 3, n))
        pts = rng.uniform(-50, 150, (n, 2)).astype(np.float32)
        if trial % 2:  # targets on the agents, on the axes, behind them
            pts[: n // 3] = world.positions[: n // 3]
            pts[n // 3: n // 2, 1] = world.positions[n // 3: n // 2, 1]
        valid = rng.random(n) < 0.9
        x, y = world._pos
        c, s = np.cos(world._h), np.sin(world._h)
        d_ref = np.empty(n, np.float32)
        a_ref = np.empty(n, np.float32)
        _target(pts[:, 0], pts[:, 1], x, y, c, s, d_ref, a_ref)
        d_ref[~valid] = world.no_food_distance
        a_ref[~valid] = 0.0
        d, a = world.relative(pts, valid)
        assert np.array_equal(d, d_ref) and np.array_equal(a, a_ref)
        assert (a < PI32).all()
        out = (np.empty(n, np.float32), np.empty(n, np.float32))
        d2, a2 = world.relative(pts, valid, out=out)
        assert d2 is out[0] and a2 is out[1]
        assert np.array_equal(d2, d_ref) and np.array_equal(a2, a_ref)
    with pytest.raises(ValueError):
        world.relative(pts, valid, out=(np.empty(n), np.empty(n)))


def test_relative_kept_scratch_and_valid_forms_are_the_numpy_bits():
    """``relative`` keeps its scratch across calls (and a copied world its own):
    every call still gives ``_target``'s bits, with every target valid (no
    sentinel written), none valid, or some; the results are never the scratch."""
    import copy

    from hfa_marl.envs.world import _target

    n = 1500
    world = _world(n)
    world.reset(4)
    rng = np.random.default_rng(9)
    seen = []
    for trial in range(6):
        w = world if trial < 4 else copy.deepcopy(world)
        w.step(rng.integers(0, 3, n))
        pts = rng.uniform(-50, 150, (n, 2)).astype(np.float32)
        valid = (np.ones(n, bool), np.zeros(n, bool), rng.random(n) < 0.5)[trial % 3]
        x, y = w._pos
        c, s = np.cos(w._h), np.sin(w._h)
        d_ref = np.empty(n, np.float32)
        a_ref = np.empty(n, np.float32)
        _target(pts[:, 0], pts[:, 1], x, y, c, s, d_ref, a_ref)
        d_ref[~valid] = w.no_food_distance
        a_ref[~valid] = 0.0
        for out in (None, (np.empty(n, np.float32), np.empty(n, np.float32))):
            d, a = w.relative(pts, valid, out=out)
            assert np.array_equal(d, d_ref) and np.array_equal(a, a_ref)
            assert not np.shares_memory(d, w._ly) and not np.shares_memory(a, w._ly)
            seen.append((d.copy(), a.copy(), d, a))
    for d0, a0, d, a in seen:  # later calls wrote none of the returned arrays
        assert np.array_equal(d0, d) and np.array_equal(a0, a)


def test_aggregates_agree_with_the_reference(lib):
    """The per-column aggregates against the one-table reference, every
    statistic, values with NaN, infinities, signed zeros and wide ranges."""
    world = _world(40)
    rng = np.random.default_rng(12)
    team = Team(world, ["harvest"], library=lib,
                teams=[range(0, 7), range(7, 30), range(30, 40)])
    for _ in range(30):
        rows = (rng.standard_normal((40, len(world.columns)))
                * 10.0 ** rng.integers(-6, 7, (40, len(world.columns))))
        rows[rng.random(rows.shape) < 0.05] = rng.choice([np.nan, np.inf, -0.0])
        rows = rows.astype(rng.choice([np.float32, np.float64]))
        if rng.random() < 0.5:
            rows = np.asfortranarray(rows)
        fast = team._aggregates(rows)
        ref = team._aggregates_reference(rows)
        assert fast.dtype == ref.dtype and np.array_equal(fast, ref, equal_nan=True)
        assert np.array_equal(np.signbit(fast), np.signbit(ref))


def _colony(lib, n=400, squad=20, per=5):
    from hfa_marl.envs.coach import colony_runner

    world = ForagingWorld(n_agents=n, sight_range=20.0, arena_size=150.0,
                          n_food_patches=6, food_per_patch=300, max_cycles=10**6)
    return world, colony_runner(lib, world, squad, per,
                                aggregate=["food-stored-in-me"], stats=("mean", "max"))


def test_hierarchy_fast_paths_act_as_the_full_member_view(lib, monkeypatch):
    """A coordinator over squads with every fast path (members stepping on the
    world's observation with the team-target columns apart, columns copied only
    when read, the done fraction as integer counts) against the same run with
    the whole member view built each tick (``_member_view``, the reference) and
    no ``extra`` columns: the same actions and rows, tick for tick."""
    from hfa_marl import controllers
    from hfa_marl.vectorized import VectorRuntime

    def run(reference: bool):
        world, runner = _colony(lib)
        squads = runner.team.world
        if reference:
            monkeypatch.setattr(VectorRuntime, "takes_extra", lambda self, obs: False)
            monkeypatch.setattr(controllers, "_takes", lambda method, kw: False)
        obs = world.reset(5)
        runner.reset(5)
        acts, rows, fracs = [], [], []
        for _ in range(120):
            top = runner.team.sense(obs)
            if reference:
                view = squads._member_view(obs)
                assert np.array_equal(squads._rows, view)
            rows.append(squads._rows.copy())
            done = squads.member_done().astype(np.float64)
            ref = np.add.reduceat(done, squads._starts) / squads.sizes
            fracs.append((top.copy(), ref))
            acts.append(runner.act_array(obs))
            obs, *_ = world.step(acts[-1])
        monkeypatch.undo()
        return acts, rows, fracs, world.food_ledger()

    fast, ref = run(False), run(True)
    assert fast[3] == ref[3]
    for a, b in zip(fast[0], ref[0], strict=True):
        assert np.array_equal(a, b)
    for a, b in zip(fast[1], ref[1], strict=True):
        assert np.array_equal(a, b)
    deposited = fast[3]["deposited"]
    assert deposited > 0 or any(len(set(a.tolist())) > 1 for a in fast[0])


def test_step_with_extra_columns_is_the_joined_table(lib):
    """``VectorRuntime.step(obs, extra=...)`` (columns read where they are) and
    the joined table give the same actions, on every path (few and many agents,
    rows- and column-major)."""
    from hfa_marl.vectorized import VectorRuntime

    world = _world(8)
    team = Team(world, ["harvest-at__A__team-food"], library=lib)
    hfa = team.commands[0].behavior
    rng = np.random.default_rng(3)
    for n in (10, 300, 2000):
        cols = len(team.view_columns)
        a = VectorRuntime(hfa, (team.view_columns, team.member_actions),
                          bind={"A": "team-food"})
        b = VectorRuntime(hfa, (team.view_columns, team.member_actions),
                          bind={"A": "team-food"})
        keys = np.arange(n, dtype=np.uint64) * 7 + 1
        a.reset(keys)
        b.reset(keys)
        for tick in range(30):
            full = rng.uniform(0, 10, (n, cols)).astype(np.float32)
            full[:, rng.integers(0, cols)] = 0.0
            if tick % 2:
                full = np.asfortranarray(full)
            split = len(team.member_columns)
            idx = None if tick % 3 else np.sort(rng.choice(n, n // 2, replace=False))
            got = a.step(full[:, :split], idx, extra=full[:, split:])
            want = b.step(full, idx)
            assert np.array_equal(got, want), (n, tick)
        with pytest.raises(ValueError):
            a.step(full[:, :split], extra=full[:, split + 1:])


# ------------------------------------- kept across ticks: stamps, held targets


def test_indexed_kernel_keeps_every_possible_nearest_across_calls():
    """``near_indexed`` with its row stamps kept from call to call (tags never
    cleared) gives what it gives with fresh stamps, and its survivors hold the
    nearest by ``np.hypot`` (first in order on ties) of each team."""
    from hfa_marl import _team_kernels as k

    rng = np.random.default_rng(31)
    kept = np.zeros(1, np.int64)
    for trial in range(300):
        n = int(rng.integers(1, 40))
        rows = int(rng.integers(1, 8))
        if len(kept) < rows + 1:  # the table grew: fresh stamps, as Team does
            kept = np.zeros(rows + 1, np.int64)
        table = rng.choice(rng.uniform(0, 10, (3, 2)), rows).astype(np.float32)
        which = rng.integers(0, rows, n).astype(np.intp)
        ok = rng.random(n) < rng.choice([0.2, 0.7, 1.0])
        me = rng.uniform(0, 10, (n, 2)).astype(np.float32)
        cuts = np.sort(rng.choice(np.arange(1, n), min(n - 1, 3), replace=False)) \
            if n > 1 else np.zeros(0, np.intp)
        starts = np.concatenate([[0], cuts]).astype(np.intp)
        count = np.diff(np.concatenate([starts, [n]])).astype(np.intp)
        a = np.arange(n, dtype=np.intp)
        outs = []
        for stamp in (kept, np.zeros(rows + 1, np.int64)):
            bufs = (np.empty(n), np.empty(n), np.empty(n, np.int64),
                    np.empty(n, np.int64))
            got = k.near_indexed(table, which, ok, me, a, a, starts, count, True,
                                 *bufs, stamp)
            outs.append((got, *(b[:got].copy() for b in bufs)))
        assert outs[0][0] == outs[1][0]
        for x, y in zip(outs[0][1:], outs[1][1:], strict=True):
            assert np.array_equal(x, y)
        _, _, _, cand, team = outs[0]
        for g in range(len(starts)):
            mine = np.arange(starts[g], starts[g] + count[g])
            c = mine[ok[mine]]
            if not len(c):
                assert g not in team.tolist()
                continue
            centre = np.array([np.bincount(np.zeros(len(mine), np.intp),
                                           weights=me[mine, j])[0]
                               for j in (0, 1)]) / len(mine)
            off = table[which[c]].astype(np.float64) - centre
            first = c[np.argmin(np.hypot(off[:, 0], off[:, 1]))]
            assert first in cand[team == g].tolist(), trial


def test_held_team_targets_are_rewritten_exactly_when_they_change(lib):
    """The team target's buffers kept across calls, each team written only when
    its target changed: a run of situations where some teams keep their target,
    some change it, lose it or find one at a signed zero, checked against the
    numpy path each call, for team layouts in order, shuffled and partial."""
    n = 24
    world = _world(n)
    rng = np.random.default_rng(41)
    layouts = [*_layouts(n, rng), [range(n)], [[i] for i in range(n)]]
    for teams in layouts:
        team = Team(world, ["harvest"], teams=teams, library=lib)
        table = np.array([[10.0, 10.0], [0.0, 5.0], [-0.0, 5.0], [90.0, 0.0],
                          [90.0, -0.0]], dtype=np.float32)
        me = np.ascontiguousarray(rng.uniform(0, 100, (n, 2)).astype(
            np.float32).T).T
        which = rng.integers(0, len(table), n)
        ok = rng.random(n) < 0.5
        for _ in range(40):
            # a few agents change what they sense, or whether they sense it
            flip = rng.random(n) < 0.1
            which = np.where(flip, rng.integers(0, len(table), n), which)
            ok = np.where(rng.random(n) < 0.05, ~ok, ok)
            _compiled_agrees(team, _IndexedSensed(me, table, which, ok))


def test_done_fraction_compiled_and_numpy_agree(lib, monkeypatch):
    """The done fraction of ``sense``: the compiled count and numpy's reduceat,
    with one command for all members and with several (``member_done``)."""
    from hfa_marl import controllers

    controllers._kernels()  # numba loaded: sense takes the compiled count
    n = 30
    world = _world(n)
    rng = np.random.default_rng(13)
    team = Team(world, ["harvest", "deposit"], library=lib,
                teams=[range(0, 7), range(7, 8), range(8, 30)])
    obs = world.reset(0)
    team.reset_members(0)
    for tick in range(20):
        team.sense(obs)
        cmd = rng.integers(0, 2, 3) if tick % 5 == 0 else [team.idle] * 3
        team.command(cmd)
        for rt in team._runtimes:
            rt.done[0][:] = rng.random(n) < 0.4
        fast = team.sense(obs)[:, 0].copy()
        with monkeypatch.context() as mp:
            mp.setattr(controllers, "_compiled", None)
            slow = team.sense(obs)[:, 0].copy()
        ref = np.add.reduceat(team.member_done().astype(np.float64),
                              team._starts) / team.sizes
        assert np.array_equal(fast, slow) and np.array_equal(fast, ref)
        team.command([team.idle] * 3)


def test_commands_kept_from_tick_to_tick_act_as_masks_each_tick(lib):
    """The members of each command found once per issue (``_who_of``) against
    masks made every tick, several commands and teams at once, atomic commands
    included; repeated commands skip the checks but bad ones still raise."""
    from hfa_marl.controllers import Command

    def make():
        world = ForagingWorld(n_agents=40, sight_range=20.0, arena_size=100.0,
                              n_food_patches=4, food_per_patch=300,
                              max_cycles=10**6)
        team = Team(world, ["harvest", "deposit", Command("rest", "idle"),
                            "go-to__A__station"], library=lib,
                    teams=[range(0, 10), range(10, 13), range(13, 40)])
        return world, team

    def per_tick(team):
        used = team._in_use
        if len(used) == 1:
            return None
        mc = team.current.take(team.team_of)
        return [(k, np.flatnonzero(mc == k)) for k in used if k >= 0]

    runs = []
    for reference in (False, True):
        world, team = make()
        if reference:
            team._who_of = lambda team=team: per_tick(team)
        obs = world.reset(2)
        team.reset_members(2)
        rng = np.random.default_rng(8)
        acts = []
        for tick in range(80):
            team.sense(obs)
            cmd = (rng.integers(0, len(team.actions), 3) if tick % 7 == 0
                   else [team.idle] * 3)
            a = np.full(40, world.actions.index("idle"))
            a[team.agents] = team.command(cmd)
            acts.append((a.copy(), team.member_done().copy()))
            obs, *_ = world.step(a)
        runs.append(acts)
        for bad in ([-1, 0, 0], [0, team.idle + 1, 0], [0, 0]):
            team.sense(obs)
            with pytest.raises(ValueError):
                team.command(bad)
    for (a, d), (b, e) in zip(*runs, strict=True):
        assert np.array_equal(a, b) and np.array_equal(d, e)


def test_the_member_view_follows_the_layout_of_the_observations(lib):
    """What a team works out once per layout (the view's columns written in
    place, its dtype) is worked out again when the observations change layout:
    float32 column-major (the world's), row-major, float64, and back; the view
    is each time the observation rows beside the team-target columns."""
    n = 12
    world = _world(n, sight=40.0)
    team = Team(world, ["harvest", "go-to__A__team-food"], library=lib,
                teams=[range(0, 5), range(5, 12)])
    obs = world.reset(4)
    team.reset_members(4)
    forms = [lambda o: o, np.ascontiguousarray, lambda o: o.astype(np.float64),
             lambda o: o, lambda o: np.asfortranarray(o.astype(np.float64)),
             lambda o: o]
    for tick in range(24):
        seen = forms[tick % len(forms)](obs)
        team.sense(seen)
        got = team._rows.copy()
        xy, valid, _ = team._team_target_numpy(world, "nearest-food")
        dist, ang = world.relative(xy, valid)
        ref = np.column_stack([seen, dist, ang, valid.astype(np.float64)])
        assert got.dtype == np.result_type(seen.dtype, np.float32)
        assert np.array_equal(got.astype(np.float64), ref.astype(np.float64))
        a = team.command([tick % 2, tick % 2])
        obs, *_ = world.step(a)


# ------------------------------------------- compiled aggregates, one call a tick


def _bits(a: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64)


@pytest.mark.parametrize("sizes", [[40], [7, 23, 10], [1] * 40, [3, 150, 1, 9, 300]])
def test_compiled_aggregates_are_numpys_bits(sizes):
    """``_team_kernels.aggregates`` against numpy's reduceat formulas (the
    reference of :meth:`Team._aggregates`), bit for bit: every statistic, teams
    of 1 to 300 (numpy's pairwise sum splits above 128), float32 and float64,
    contiguous and strided columns, values with NaN, infinities, signed zeros,
    integers and wide ranges; where it declines (a NaN or -0.0 under a min or
    max) only those did; the done fractions as the integer counts."""
    from hfa_marl import _team_kernels as k

    rng = np.random.default_rng(len(sizes))
    sizes_ = np.asarray(sizes, np.int64)
    starts = np.concatenate([[0], np.cumsum(sizes_)[:-1]]).astype(np.intp)
    n = int(sizes_.sum())
    declined = 0
    for trial in range(60):
        kind = trial % 4
        if kind == 0:
            x = rng.standard_normal(n) * 10.0 ** rng.integers(-6, 7, n)
        elif kind == 1:  # what the world's columns hold: small integers, zeros
            x = rng.integers(0, 6, n).astype(np.float64)
        elif kind == 2:
            x = rng.uniform(-1, 1, n)
        else:
            x = rng.choice([0.0, -0.0, 1.0, -1.0, 2.5], n)
        if trial % 3 == 0:
            x[rng.random(n) < 0.03] = rng.choice([np.nan, np.inf, -np.inf, -0.0])
        x = x.astype(rng.choice([np.float32, np.float64]))
        if trial % 2:  # a strided column of a row-major table
            x = np.repeat(x[:, None], 3, axis=1)[:, 1]
        x64 = x.astype(np.float64)
        ref = {0: np.add.reduceat(x64, starts) / sizes_,
               1: np.minimum.reduceat(x64, starts),
               2: np.maximum.reduceat(x64, starts),
               3: np.add.reduceat((x64 > 0).astype(np.float64), starts) / sizes_}
        done = rng.random(n) < rng.choice([0.0, 0.3, 1.0])
        for stats in ([0, 1, 2, 3], [0], [2], [1, 3], [3, 0]):
            st = np.asarray(stats, np.intp)
            at = np.arange(1, 1 + len(st), dtype=np.intp)
            out = np.full((len(starts), 1 + len(st)), 7.0)
            ok = k.aggregates(x, st, at, starts, sizes_, out, done)
            frac = np.add.reduceat(done, starts, dtype=np.intp) / sizes_
            assert np.array_equal(_bits(out[:, 0]), _bits(frac))
            if not ok:
                declined += 1
                assert any(s in (1, 2) for s in stats)
                assert np.isnan(x64).any() or (
                    (x64 == 0) & np.signbit(x64)).any()
                continue
            for i, s in enumerate(stats):
                assert np.array_equal(_bits(out[:, 1 + i]), _bits(ref[s])), (
                    trial, s)
    assert declined  # the NaN and -0.0 cases were met


def test_sense_with_compiled_aggregates_is_the_numpy_sense(lib, monkeypatch):
    """``Team.sense`` with numba loaded (done fractions and aggregates in one
    call per column) and without (numpy): the same rows, bit for bit, every
    statistic of several columns, one and several commands in use."""
    from hfa_marl import controllers

    controllers._kernels()
    n = 30
    world = _world(n)
    team = Team(world, ["harvest", "deposit"], library=lib,
                teams=[range(0, 7), range(7, 8), range(8, 30)],
                aggregate=["food-stored-in-me", "distance-to(nearest-food)",
                           "food-below-me"])
    rng = np.random.default_rng(5)
    obs = world.reset(0)
    team.reset_members(0)
    for tick in range(30):
        seen = obs if tick % 3 else np.ascontiguousarray(obs)
        if tick % 5 == 4:
            seen = seen.astype(np.float64)
            seen[rng.random(seen.shape) < 0.05] = rng.choice([np.nan, -0.0, np.inf])
        fast = team.sense(seen).copy()
        with monkeypatch.context() as mp:
            mp.setattr(controllers, "_compiled", None)
            slow = team.sense(seen).copy()
        assert np.array_equal(_bits(fast), _bits(slow)), tick
        cmd = rng.integers(0, 2, 3) if tick % 4 == 0 else [team.idle] * 3
        obs, *_ = world.step(team.command(cmd))


def test_target_in_one_call_is_the_three_steps():
    """``target_indexed`` (the nearest per team and, with one survivor a team,
    every agent's copy in the same call) against ``near_indexed``, ``np.hypot``
    and ``spread_indexed``: the same targets, flags and held state, on both of
    its branches (one survivor a team, and several: equal distances)."""
    from hfa_marl import _team_kernels as k

    rng = np.random.default_rng(77)
    branches = set()
    for trial in range(300):
        n = int(rng.integers(1, 60))
        rows = int(rng.integers(1, 6))
        if trial % 3 == 0:  # rows at mirrored places: equal distances, survivors
            table = np.array([[40.0, 50.0], [60.0, 50.0], [50.0, 40.0],
                              [50.0, 60.0], [50.0, 50.0]])[:rows]
            me = np.tile([[50.0, 50.0]], (n, 1))
        else:
            table = rng.uniform(0, 100, (rows, 2))
            me = rng.uniform(0, 100, (n, 2))
        dtype = rng.choice([np.float32, np.float64])
        table, me = table.astype(dtype), np.ascontiguousarray(me.astype(dtype).T).T
        which = rng.integers(0, rows, n).astype(np.intp)
        ok = rng.random(n) < rng.choice([0.0, 0.3, 1.0])
        cuts = np.sort(rng.choice(np.arange(1, n), min(n - 1, 3), replace=False)) \
            if n > 1 else np.zeros(0, np.intp)
        starts = np.concatenate([[0], cuts]).astype(np.intp)
        count = np.diff(np.concatenate([starts, [n]])).astype(np.intp)
        a = np.arange(n, dtype=np.intp)
        nt = len(starts)
        outs = []
        for one in (True, False):
            bufs = (np.empty(n), np.empty(n), np.empty(n, np.int64),
                    np.empty(n, np.int64))
            stamp = np.zeros(rows + 1, np.int64)
            xy, valid = np.empty((2, n), dtype).T, np.empty(n, np.bool_)
            held, state = np.zeros((nt, 2), dtype), np.full(nt, -1, np.int8)
            if one:
                got, sees = k.target_indexed(table, which, ok, me, a, a, starts, count,
                                             True, True, *bufs, stamp, xy, valid,
                                             held, state)
                branches.add(got == 0)
                if got > 0:
                    h = np.hypot(bufs[0][:got], bufs[1][:got])
                    sees = k.spread_indexed(h, bufs[2], bufs[3], got, table, which, a,
                                            a, starts, count, n, True, True, xy,
                                            valid, held, state)
            else:
                got = k.near_indexed(table, which, ok, me, a, a, starts, count, True,
                                     *bufs, stamp)
                h = np.hypot(bufs[0][:got], bufs[1][:got])
                sees = k.spread_indexed(h, bufs[2], bufs[3], got, table, which, a, a,
                                        starts, count, n, True, True, xy, valid,
                                        held, state)
            outs.append((xy.copy(), valid.copy(), sees.copy(), held.copy(),
                         state.copy()))
        for x, y in zip(*outs, strict=True):
            assert np.array_equal(x, y), trial
    assert branches == {True, False}
