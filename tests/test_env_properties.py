"""Property tests of the foraging world: food conservation with thousands of agents,
no NaN, agents inside the arena and outside obstacles, and every observation column
against a direct per-agent float64 computation for random states."""

from __future__ import annotations

import math

import numpy as np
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
    cands = sorted(
        (math.hypot(cx - px, cy - py), k)
        for k, ((cx, cy), a) in enumerate(
            zip(world.patch_centers.astype(float), world.patch_amounts, strict=True)
        )
        if a > 0
    )
    if cands:
        d, k = cands[0]
        tie = len(cands) > 1 and cands[1][0] - d < 1e-3
        cx, cy = (float(v) for v in world.patch_centers[k])
        out["distance-to(nearest-food)"] = (d, True)
        out["angle-to(nearest-food)"] = (
            bearing(px, py, h, cx, cy),
            not tie and d > 1e-3,
        )
        below = float(world.patch_amounts[k]) if d <= cfg.patch_radius else 0.0
        out["food-below-me"] = (below, not tie and abs(d - cfg.patch_radius) > 1e-3)
    else:
        out["distance-to(nearest-food)"] = (world.no_food_distance, True)
        out["angle-to(nearest-food)"] = (0.0, True)
        out["food-below-me"] = (0.0, True)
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
        pos = world.positions.astype(float)
        d2 = (pos[:, 0] - px) ** 2 + (pos[:, 1] - py) ** 2
        d2[i] = np.inf
        if len(pos) > 1:
            order = np.argsort(d2)
            j = int(order[0])
            d = math.sqrt(d2[j])
            tie = len(pos) > 2 and math.sqrt(d2[order[1]]) - d < 1e-3
            out["distance-to(nearest-agent)"] = (d, True)
            out["angle-to(nearest-agent)"] = (
                bearing(px, py, h, pos[j, 0], pos[j, 1]),
                not tie and d > 1e-3,
            )
        else:
            out["distance-to(nearest-agent)"] = (world.no_food_distance, True)
            out["angle-to(nearest-agent)"] = (0.0, True)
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
)
def test_columns_agree_with_a_direct_computation(
    seed, n_agents, n_obstacles, n_waypoints, n_patches, sense_agents, arena, steps
):
    world = ForagingWorld(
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
