"""Property tests of the foraging world: food conservation with thousands of agents,
no NaN, agents inside the arena and outside obstacles, and every observation column
against a direct per-agent float64 computation for random states."""

from __future__ import annotations

import dataclasses
import importlib.util
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hfa_marl.envs import ForagingWorld, HandCodedForager, RandomPolicy
from hfa_marl.envs.world import RAYS

SETTINGS = settings(
    max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow]
)


def check_invariants(world: ForagingWorld, obs: np.ndarray, total: int) -> None:
    cfg = world.config
    assert sum(world.food_ledger().values()) == total
    assert np.all(world.patch_amounts >= 0)
    assert np.all((world.stored >= 0) & (world.stored <= cfg.capacity))
    assert not np.isnan(obs).any()
    assert np.all(obs >= world.observation_low) and np.all(
        obs <= world.observation_high
    )
    pos = world.positions.astype(np.float64)
    assert np.all((pos >= 0) & (pos <= cfg.arena_size))
    for ox, oy, r in world.obstacles.astype(np.float64):
        assert np.all(np.hypot(pos[:, 0] - ox, pos[:, 1] - oy) >= r - 1e-3)


@SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.sampled_from([1, 7, 2000]),
    n_obstacles=st.integers(0, 4),
    food=st.integers(0, 40),
    capacity=st.integers(1, 6),
    forager=st.booleans(),
)
def test_food_is_conserved_and_state_stays_valid(
    seed, n_agents, n_obstacles, food, capacity, forager
):
    world = ForagingWorld(
        n_agents=n_agents,
        n_obstacles=n_obstacles,
        food_per_patch=food,
        capacity=capacity,
        n_waypoints=1,
    )
    obs = world.reset(seed)
    total = sum(world.food_ledger().values())
    if forager:
        policy = HandCodedForager(
            world.columns,
            world.actions,
            capacity,
            no_food_distance=world.no_food_distance,
        )
    else:
        policy = RandomPolicy(6, seed=seed)
    policy.reset(n_agents)
    deposited = 0.0
    for _ in range(60):
        obs, rewards, terminations, truncations = world.step(policy.act(obs))
        deposited += float(rewards.sum())
        check_invariants(world, obs, total)
    assert deposited == world.food_ledger()["deposited"]
    assert not terminations.any() and not truncations.any()


def test_long_run_with_thousands_of_agents():
    """5,000 foragers for 1,500 ticks on a world with obstacles: the ledger never
    moves, and the food all goes home."""
    world = ForagingWorld(
        n_agents=5000, n_obstacles=3, food_per_patch=500, max_cycles=1500
    )
    obs = world.reset(11)
    total = sum(world.food_ledger().values())
    policy = HandCodedForager(
        world.columns, world.actions, 5, no_food_distance=world.no_food_distance
    )
    policy.reset(world.n_agents)
    for t in range(1500):
        obs, _, _, truncations = world.step(policy.act(obs))
        if t % 100 == 0:
            check_invariants(world, obs, total)
        else:
            assert sum(world.food_ledger().values()) == total
    check_invariants(world, obs, total)
    assert truncations.all()
    assert world.food_ledger()["deposited"] > 0.9 * total


# ----------------------------------------------------- direct computation
def wrap(a: float) -> float:
    return (a + math.pi) % (2 * math.pi) - math.pi


def angle_close(a: float, b: float, tol: float = 2e-4) -> bool:
    return abs(wrap(a - b)) < tol


def bearing(px, py, h, tx, ty) -> float:
    return wrap(math.atan2(ty - py, tx - px) - h)


def reference_row(world: ForagingWorld, i: int) -> dict[str, tuple[float, bool]]:
    """Each column for agent i as (value, reliable); ``reliable`` is False where the
    true value sits on a boundary that float32 rounding may cross (ties between
    patches, the edge of a disk, a ray grazing an obstacle)."""
    cfg = world.config
    px, py = (float(v) for v in world.positions[i])
    h = float(world.headings[i])
    out: dict[str, tuple[float, bool]] = {}
    sx, sy = (float(v) for v in world.station)
    d = math.hypot(sx - px, sy - py)
    out["distance-to(station)"] = (d, True)
    out["angle-to(station)"] = (bearing(px, py, h, sx, sy), d > 1e-3)
    out["inside-station"] = (
        float(d <= cfg.station_radius),
        abs(d - cfg.station_radius) > 1e-3,
    )
    sight = cfg.sight_range
    cands = sorted(
        (math.hypot(cx - px, cy - py), k)
        for k, ((cx, cy), a) in enumerate(
            zip(world.patch_centers.astype(float), world.patch_amounts, strict=True)
        )
        if a > 0
    )
    seen = bool(cands) and cands[0][0] <= sight
    edge = bool(cands) and abs(cands[0][0] - sight) < 1e-3
    if cands:
        d, k = cands[0]
        tie = len(cands) > 1 and cands[1][0] - d < 1e-3
        cx, cy = (float(v) for v in world.patch_centers[k])
        below = float(world.patch_amounts[k]) if d <= cfg.patch_radius else 0.0
        out["food-below-me"] = (below, not tie and abs(d - cfg.patch_radius) > 1e-3)
    else:
        out["food-below-me"] = (0.0, True)
    if seen:
        out["distance-to(nearest-food)"] = (d, not edge)
        out["angle-to(nearest-food)"] = (
            bearing(px, py, h, cx, cy),
            not tie and d > 1e-3 and not edge,
        )
    else:
        out["distance-to(nearest-food)"] = (world.no_food_distance, not edge)
        out["angle-to(nearest-food)"] = (0.0, not edge)
    out = {
        k: out[k]
        for k in (
            *list(out)[:3],
            "distance-to(nearest-food)",
            "angle-to(nearest-food)",
            "food-below-me",
        )
    }
    out["food-stored-in-me"] = (float(world.stored[i]), True)
    for name, (wx, wy) in zip(
        world.waypoint_names, world.waypoints.astype(float), strict=True
    ):
        d = math.hypot(wx - px, wy - py)
        out[f"distance-to({name})"] = (d, True)
        out[f"angle-to({name})"] = (bearing(px, py, h, wx, wy), d > 1e-3)
    size = cfg.arena_size
    for name, rel in RAYS:
        ux, uy = math.cos(h + rel), math.sin(h + rel)
        hits = []
        if ux > 1e-12:
            hits.append((size - px) / ux)
        if ux < -1e-12:
            hits.append(-px / ux)
        if uy > 1e-12:
            hits.append((size - py) / uy)
        if uy < -1e-12:
            hits.append(-py / uy)
        reliable = True
        for ox, oy, r in world.obstacles.astype(float):
            b = (ox - px) * ux + (oy - py) * uy
            e2 = (ox - px) ** 2 + (oy - py) ** 2 - b * b
            disc = r * r - e2
            if abs(disc) < 1e-2:
                reliable = False  # grazing
            if disc >= 0 and b > 0:
                hits.append(b - math.sqrt(disc))
        t = min(min(hits), cfg.sensor_range)
        out[name] = (t, reliable)
    if cfg.sense_agents:
        out.update(agent_reference(world, i))
    if math.isfinite(sight):
        out["food-in-sight"] = (float(seen), not edge)
    return out


def agent_reference(world: ForagingWorld, i: int) -> dict[str, tuple[float, bool]]:
    """The crowd senses of agent i by brute force over all agents (float64 from the
    float32 positions)."""
    cfg = world.config
    far = world.no_food_distance
    pos = world.positions.astype(float)
    px, py = pos[i]
    h = float(world.headings[i])
    d = np.hypot(pos[:, 0] - px, pos[:, 1] - py)
    d[i] = np.inf
    out: dict[str, tuple[float, bool]] = {}
    sight = cfg.sight_range
    others = np.isfinite(d)
    edge = bool(np.any(np.abs(d[others] - sight) < 1e-3))
    seen = np.flatnonzero(others & (d <= sight))
    if seen.size:
        order = seen[np.argsort(d[seen], kind="stable")]
        j = int(order[0])
        tie = order.size > 1 and d[order[1]] - d[j] < 1e-3
        out["distance-to(nearest-agent)"] = (float(d[j]), not edge)
        out["angle-to(nearest-agent)"] = (
            bearing(px, py, h, pos[j, 0], pos[j, 1]),
            not tie and d[j] > 1e-3 and not edge,
        )
    else:
        out["distance-to(nearest-agent)"] = (far, not edge)
        out["angle-to(nearest-agent)"] = (0.0, not edge)
    radius = min(cfg.crowd_radius, sight)
    ok = not np.any(np.abs(d[others] - radius) < 1e-3)
    near = np.flatnonzero(others & (d <= radius))
    out["agents-near-me"] = (float(near.size), ok)
    if near.size:
        cx, cy = pos[near].mean(axis=0)
        dc = math.hypot(cx - px, cy - py)
        out["distance-to(crowd)"] = (dc, ok)
        out["angle-to(crowd)"] = (bearing(px, py, h, cx, cy), ok and dc > 1e-3)
    else:
        out["distance-to(crowd)"] = (far, ok)
        out["angle-to(crowd)"] = (0.0, ok)
    return out


@SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.integers(1, 40),
    n_obstacles=st.integers(0, 5),
    n_waypoints=st.integers(0, 3),
    n_patches=st.integers(0, 9),
    sense_agents=st.booleans(),
    arena=st.sampled_from([40.0, 100.0, 250.0]),
    steps=st.integers(0, 30),
    sight=st.sampled_from([math.inf, 3.0, 15.0, 60.0]),
    crowd=st.sampled_from([2.0, 5.0, 30.0]),
    cluster=st.booleans(),
)
def test_columns_agree_with_a_direct_computation(
    seed,
    n_agents,
    n_obstacles,
    n_waypoints,
    n_patches,
    sense_agents,
    arena,
    steps,
    sight,
    crowd,
    cluster,
):
    world = ForagingWorld(
        sight_range=sight,
        crowd_radius=crowd,
        n_agents=n_agents,
        n_obstacles=n_obstacles,
        n_waypoints=n_waypoints,
        n_food_patches=n_patches,
        food_per_patch=3,
        sense_agents=sense_agents,
        arena_size=arena,
        patch_radius=min(4.0, arena / 20),
        obstacle_radius=min(5.0, arena / 25),
        station_radius=min(5.0, arena / 20),
    )
    world.reset(seed)
    rng = np.random.default_rng(seed)
    # random states: positions anywhere free (some on walls), any heading, any load
    pos = rng.uniform(0, arena, size=(n_agents, 2))
    if cluster:  # a crowd: many agents in a few units, some on the same spot
        pos = rng.uniform(0.45, 0.55, size=(n_agents, 2)) * arena
        pos[rng.random(n_agents) < 0.2] = pos[0]
    pos[rng.random(n_agents) < 0.1, 0] = arena
    pos[rng.random(n_agents) < 0.1, 1] = 0.0
    for ox, oy, r in world.obstacles.astype(float):
        inside = np.hypot(pos[:, 0] - ox, pos[:, 1] - oy) < r + 1e-3
        pos[inside] = (
            (ox + r + 0.5, oy) if ox + r + 0.5 <= arena else (ox - r - 0.5, oy)
        )
    free = ~world._in_obstacle(pos)
    idx = np.flatnonzero(free)
    world.place(
        idx,
        position=pos[idx],
        heading=rng.uniform(-4, 4, idx.size),
        stored=rng.integers(0, world.config.capacity + 1, idx.size),
    )
    policy = RandomPolicy(6, seed=seed)
    obs = world.observe()
    for _ in range(steps):
        obs, *_ = world.step(policy.act(obs))
    assert world.columns == tuple(reference_row(world, 0))
    for i in range(n_agents):
        ref = reference_row(world, i)
        for k, name in enumerate(world.columns):
            want, reliable = ref[name]
            got = float(obs[i, k])
            if not reliable:
                continue
            if world.column_kinds[k] == "toroidal":
                assert -math.pi - 1e-6 <= got < math.pi + 1e-6
                assert angle_close(got, want), (name, i, got, want)
            else:
                assert math.isclose(got, want, rel_tol=1e-4, abs_tol=2e-3), (
                    name,
                    i,
                    got,
                    want,
                )


# --------------------------------------------- today's world, bit for bit
def _frozen_world_class():
    path = Path(__file__).with_name("_world_v0_frozen.py")
    spec = importlib.util.spec_from_file_location("_world_v0_frozen", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.ForagingWorld


@pytest.mark.parametrize(
    "kw",
    [
        {},
        {"n_agents": 300, "n_obstacles": 3, "n_waypoints": 2, "food_per_patch": 4},
        {"n_agents": 50, "regrowth": 0.3, "arena_size": 60.0, "capacity": 2},
    ],
)
def test_defaults_give_todays_world_bit_for_bit(kw):
    """With every new option at its default, observations, rewards and the state
    are bit-identical to the frozen copy of the world before bodies and sight."""
    old_cls = _frozen_world_class()
    for seed in (0, 1, 2):
        new, old = ForagingWorld(**kw), old_cls(ForagingWorld(**kw).config)
        assert new.columns == old.columns
        a, b = new.reset(seed), old.reset(seed)
        assert a.tobytes() == b.tobytes()
        fa = HandCodedForager(
            new.columns,
            new.actions,
            new.config.capacity,
            no_food_distance=new.no_food_distance,
        )
        fa.reset(new.n_agents)
        rnd = RandomPolicy(6, seed=seed)
        for t in range(120):
            act = fa.act(a) if t % 2 else rnd.act(a)
            a, ra, *_ = new.step(act)
            b, rb, *_ = old.step(act)
            assert a.tobytes() == b.tobytes() and ra.tobytes() == rb.tobytes()
        assert new.positions.tobytes() == old.positions.tobytes()
        assert new.food_ledger() == old.food_ledger()


# --------------------------------------------------------------- bodies
def min_gap(pos: np.ndarray) -> float:
    d = np.hypot(*(pos[:, None, :] - pos[None, :, :]).transpose(2, 0, 1))
    np.fill_diagonal(d, np.inf)
    return float(d.min()) if len(pos) > 1 else math.inf


@SETTINGS
@given(
    seed=st.integers(0, 2**31 - 1),
    n_agents=st.sampled_from([2, 30, 600]),
    radius=st.sampled_from([0.3, 0.5, 1.0]),
    n_obstacles=st.integers(0, 3),
    speed=st.sampled_from([0.5, 1.0, 2.0]),
)
def test_bodies_never_overlap_and_food_is_conserved(
    seed, n_agents, radius, n_obstacles, speed
):
    arena = 50.0  # 600 bodies of radius 1 cover 75% ... of what fits: dense
    world = ForagingWorld(
        n_agents=n_agents,
        arena_size=arena,
        agent_radius=radius if n_agents * math.pi * radius**2 < 0.4 * arena**2 else 0.3,
        n_obstacles=n_obstacles,
        obstacle_radius=3.0,
        speed=speed,
        food_per_patch=5,
        sense_agents=True,
        sight_range=10.0,
    )
    r = world.config.agent_radius
    obs = world.reset(seed)
    total = sum(world.food_ledger().values())
    policy = RandomPolicy(6, seed=seed)
    rng = np.random.default_rng(seed)
    for t in range(25):
        act = policy.act(obs)
        if t % 3 == 0:  # a third of the ticks: everyone drives forward at once
            act = np.where(rng.random(n_agents) < 0.8, 0, act)
        obs, *_ = world.step(act)
        check_invariants(world, obs, total)
        assert min_gap(world.positions.astype(float)) >= 2 * r - 0.02 * r


def test_blocked_moves_are_symmetric_under_permutation():
    """Permuting the agents permutes the result of moves, collisions and senses
    (no loading: contested loading draws random priorities)."""
    rng = np.random.default_rng(5)
    n = 150
    base = ForagingWorld(
        n_agents=n, arena_size=40.0, agent_radius=0.6, n_food_patches=0, n_obstacles=2
    )
    base.reset(1)
    lay = base.layout
    pos = base.positions.astype(float)
    head = base.headings.astype(float)
    perm = rng.permutation(n)
    worlds = []
    for p in (np.arange(n), perm):
        agents = {"positions": pos[p], "headings": head[p]}
        cfg = dict(
            n_agents=n,
            arena_size=40.0,
            agent_radius=0.6,
            sense_agents=True,
            sight_range=8.0,
            layout=dataclasses.replace(lay, agents=agents),
        )
        w = ForagingWorld(**cfg)
        w.reset(0)
        worlds.append(w)
    a, b = worlds
    for _ in range(6):
        act = rng.choice([0, 0, 0, 1, 2, 5], size=n)
        oa, *_ = a.step(act)
        ob, *_ = b.step(act[perm])
        np.testing.assert_allclose(b.positions, a.positions[perm], atol=2e-4)
        np.testing.assert_allclose(ob, oa[perm], atol=5e-3)


@pytest.mark.parametrize("n_agents", [40, 900])
def test_same_seed_same_trajectory_with_every_option(n_agents):
    kw = dict(
        n_agents=n_agents,
        arena_size=60.0,
        agent_radius=0.5,
        sense_agents=True,
        sight_range=12.0,
        crowd_radius=4.0,
        n_obstacles=2,
        food_per_patch=4,
    )
    runs = []
    for _ in range(2):
        w = ForagingWorld(**kw)
        obs = w.reset(9)
        policy = HandCodedForager(
            w.columns, w.actions, 5, no_food_distance=w.no_food_distance
        )
        policy.reset(n_agents)
        traj = [obs]
        for _ in range(40):
            obs, *_ = w.step(policy.act(obs))
            traj.append(obs)
        runs.append(np.stack(traj))
    assert runs[0].tobytes() == runs[1].tobytes()
