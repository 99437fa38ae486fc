"""foraging_v0: the PettingZoo face, the batched core's semantics, the scripted forager.

Property tests (conservation, NaN, bounds, columns against a direct computation) are in
``test_env_properties.py``.
"""

from __future__ import annotations

import dataclasses
import math
import re
import warnings

import numpy as np
import pytest
from gymnasium.spaces import Box, Discrete
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
)

from hfa_marl.envs import (
    ACTIONS,
    ForagingConfig,
    ForagingWorld,
    HandCodedForager,
    Layout,
    RandomPolicy,
    foraging_v0,
)
from hfa_marl.envs.config import RESERVED_TARGETS
from hfa_marl.envs.world import PI32, RAYS
from hfa_marl.features import KINDS, parse_feature

FWD, LEFT, RIGHT, LOAD, UNLOAD, IDLE = range(6)


def one_agent_world(**kw) -> ForagingWorld:
    """One agent at (50, 50) heading +x; station at (10, 10); one patch at (80, 50)."""
    layout = Layout(
        station=(10.0, 10.0),
        patches=((80.0, 50.0, 3),),
        agents={"positions": [(50.0, 50.0)], "headings": [0.0]},
    )
    world = ForagingWorld(n_agents=1, layout=layout, **kw)
    world.reset(0)
    return world


def col(world: ForagingWorld, obs: np.ndarray, name: str) -> np.ndarray:
    return obs[:, world.column_index[name]]


# ------------------------------------------------------------- PettingZoo face
def test_names_and_table():
    env = foraging_v0.parallel_env()
    u = env.unwrapped
    assert env.metadata["name"] == "foraging_v0"
    assert set(env.metadata["render_modes"]) == {"human", "rgb_array"}
    assert (
        u.actions
        == ACTIONS
        == (
            "forward",
            "rotate-left",
            "rotate-right",
            "load-food",
            "unload-food",
            "idle",
        )
    )
    assert u.columns[:7] == (
        "distance-to(station)",
        "angle-to(station)",
        "inside-station",
        "distance-to(nearest-food)",
        "angle-to(nearest-food)",
        "food-below-me",
        "food-stored-in-me",
    )
    assert u.columns[7:] == tuple(name for name, _ in RAYS)
    assert len(u.column_kinds) == len(u.columns)
    assert set(u.column_kinds) <= set(KINDS)
    for name, kind in zip(u.columns, u.column_kinds, strict=True):
        parse_feature(name)  # every column is a well-formed grounded feature name
        if name.startswith("angle-to("):
            assert kind == "toroidal"
        elif name == "inside-station":
            assert kind == "categorical"
        else:
            assert kind == "continuous"
    assert isinstance(u.config, ForagingConfig)
    with pytest.raises(dataclasses.FrozenInstanceError):
        u.config.n_agents = 3
    assert u.world.columns == u.columns and u.world.column_kinds == u.column_kinds


def test_optional_columns():
    u = foraging_v0.parallel_env(n_waypoints=2, sense_agents=True).unwrapped
    assert u.columns[7:11] == (
        "distance-to(waypoint-1)",
        "angle-to(waypoint-1)",
        "distance-to(waypoint-2)",
        "angle-to(waypoint-2)",
    )
    assert u.columns[-5:] == (
        "distance-to(nearest-agent)",
        "angle-to(nearest-agent)",
        "agents-near-me",
        "distance-to(crowd)",
        "angle-to(crowd)",
    )
    assert u.observation_space("agent_0").shape == (len(u.columns),)
    assert "food-in-sight" not in u.columns
    kinds = dict(zip(u.columns, u.column_kinds, strict=True))
    assert kinds["agents-near-me"] == "continuous"
    assert kinds["angle-to(crowd)"] == "toroidal"
    u = foraging_v0.parallel_env(sight_range=15.0, sense_agents=True).unwrapped
    assert u.columns[-1] == "food-in-sight"
    assert u.column_kinds[-1] == "categorical"
    for name in u.columns:
        parse_feature(name)
    # defaults: today's twelve columns, nothing more
    assert len(foraging_v0.parallel_env(agent_radius=0.5).unwrapped.columns) == 12


def test_defaults():
    c = ForagingConfig()
    assert (c.n_agents, c.arena_size, c.n_food_patches, c.food_per_patch) == (
        10,
        100,
        6,
        20,
    )
    assert (c.patch_radius, c.station_radius, c.capacity, c.speed) == (4, 5, 5, 1)
    assert c.turn_rate == pytest.approx(math.pi / 8)
    assert (c.n_obstacles, c.max_cycles, c.sense_agents, c.regrowth) == (
        0,
        1000,
        False,
        0,
    )
    assert (c.agent_radius, c.sight_range, c.crowd_radius) == (0.0, math.inf, 5.0)
    assert "crowd" in RESERVED_TARGETS and "nearest-agent" in RESERVED_TARGETS


def test_spaces_are_cached_per_agent():
    env = foraging_v0.parallel_env(n_agents=3)
    assert env.observation_space("agent_0") is env.observation_space("agent_0")
    assert env.observation_space("agent_0") is not env.observation_space("agent_2")
    assert env.observation_space("agent_0") == env.observation_space("agent_2")
    assert env.action_space("agent_1") is env.action_space("agent_1")
    assert isinstance(env.action_space("agent_0"), Discrete)
    assert env.action_space("agent_0").n == 6
    box = env.observation_space("agent_0")
    assert isinstance(box, Box) and box.dtype == np.float32
    assert np.all(np.isfinite(box.low)) and np.all(np.isfinite(box.high))


def test_parallel_api():
    parallel_api_test(
        foraging_v0.parallel_env(n_agents=8, n_obstacles=2), num_cycles=120
    )


def test_aec_api():
    api_test(
        foraging_v0.env(n_agents=6, n_waypoints=1, sense_agents=True), num_cycles=60
    )


def test_render_api():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no display: human is a no-op
        render_test(
            lambda render_mode=None: foraging_v0.env(
                n_agents=5, render_mode=render_mode
            )
        )


def test_max_cycles():
    max_cycles_test(foraging_v0)


def test_pettingzoo_seed_test():
    parallel_seed_test(lambda: foraging_v0.parallel_env(n_agents=6), num_cycles=30)


def run_dict(env, seed, steps, policy_seed=7):
    obs, _ = env.reset(seed=seed)
    policy = RandomPolicy(6, seed=policy_seed)
    traj = [np.stack([obs[a] for a in env.agents])]
    for _ in range(steps):
        acts = dict(zip(env.agents, policy.act(traj[-1]).tolist(), strict=True))
        obs, rew, _, _, _ = env.step(acts)
        traj.append(np.stack([obs[a] for a in obs]))
        traj.append(np.array([rew[a] for a in rew]))
    return traj


def test_same_seed_same_trajectory():
    kw = dict(
        n_agents=12, n_obstacles=2, n_waypoints=2, sense_agents=True, food_per_patch=3
    )
    a = run_dict(foraging_v0.parallel_env(**kw), seed=3, steps=150)
    b = run_dict(foraging_v0.parallel_env(**kw), seed=3, steps=150)
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)
    c = run_dict(foraging_v0.parallel_env(**kw), seed=4, steps=5)
    assert not np.array_equal(a[0], c[0])


def test_contested_loading_is_seeded():
    """Fair sharing draws from the world's generator: same seed, same winners."""

    def winners(seed):
        w = ForagingWorld(
            n_agents=40,
            layout=Layout(
                station=(10, 10),
                patches=((50, 50, 7),),
                agents={"positions": np.full((40, 2), 50.0)},
            ),
        )
        w.reset(seed)
        w.step(np.full(40, LOAD))
        return w.stored.copy()

    np.testing.assert_array_equal(winners(1), winners(1))
    assert not np.array_equal(winners(1), winners(2))


def test_reset_none_continues_generator():
    w = ForagingWorld()
    first = w.reset(5)
    second = w.reset()
    assert not np.array_equal(first, second)
    np.testing.assert_array_equal(w.reset(5), first)


def test_observations_in_space_with_dtype():
    env = foraging_v0.parallel_env(
        n_agents=30, n_obstacles=3, n_waypoints=2, sense_agents=True, food_per_patch=2
    )
    space = env.observation_space("agent_0")
    obs, _ = env.reset(seed=0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        for o in obs.values():
            assert o.dtype == np.float32 and space.contains(o)
        obs, *_ = env.step(
            dict(zip(env.agents, rng.integers(0, 6, 30).tolist(), strict=True))
        )


def test_truncation_and_end_of_episode():
    env = foraging_v0.parallel_env(n_agents=4, max_cycles=3)
    env.reset(seed=0)
    for t in range(3):
        _, _, term, trunc, info = env.step(dict.fromkeys(env.agents, IDLE))
        assert not any(term.values())
        assert all(trunc.values()) == (t == 2)
        assert set(info) == set(trunc) and all(v == {} for v in info.values())
    assert env.agents == []
    assert env.step({}) == ({}, {}, {}, {}, {})
    env.max_cycles = 5  # parallel_api_test sets this attribute
    assert env.unwrapped.config.max_cycles == 5


@pytest.mark.parametrize("bad", [6, -1, 1.5, "forward", None, np.int64(99)])
def test_invalid_action_names_agent_and_value(bad):
    env = foraging_v0.parallel_env(n_agents=3)
    env.reset(seed=0)
    actions = {"agent_0": 0, "agent_1": bad, "agent_2": 1}
    shown = bad.item() if isinstance(bad, np.generic) else bad
    with pytest.raises(ValueError, match=r"^agent_1: action " + re.escape(repr(shown))):
        env.step(actions)


def test_missing_action_and_world_shape_errors():
    env = foraging_v0.parallel_env(n_agents=3)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="agent_2"):
        env.step({"agent_0": 0, "agent_1": 0})
    w = ForagingWorld(n_agents=3)
    with pytest.raises(RuntimeError, match="reset"):
        w.step([0, 0, 0])
    w.reset(0)
    with pytest.raises(ValueError, match="shape"):
        w.step([0, 0])
    with pytest.raises(ValueError, match="agent_2: action 7"):
        w.step(np.array([0, 1, 7]))
    # numpy ints and integral floats are accepted; a bool is not an action, in an
    # array or among numbers in a list (which np.asarray would turn into 1)
    w.step(np.array([0, 1, 2], dtype=np.int8))
    w.step(np.array([0.0, 1.0, 5.0]))
    before = w.positions.copy()
    for bad in ([0, True, 1], (2, 0, np.True_), np.array([True, False, True])):
        with pytest.raises(ValueError, match=r"agent_\d: action (True|np\.True_)"):
            w.step(bad)
    np.testing.assert_array_equal(w.positions, before)


@pytest.mark.parametrize(
    "name, value",
    [
        ("n_agents", 0),
        ("n_agents", 2.5),
        ("n_agents", True),
        ("arena_size", -1.0),
        ("arena_size", float("nan")),
        ("n_food_patches", -1),
        ("food_per_patch", -3),
        ("patch_radius", 0.0),
        ("patch_radius", 80.0),
        ("station_radius", 0),
        ("capacity", 0),
        ("speed", 0.0),
        ("turn_rate", 0.0),
        ("turn_rate", 4.0),
        ("n_obstacles", -2),
        ("max_cycles", 0),
        ("sensor_range", 0.0),
        ("regrowth", -1.0),
        ("sense_agents", "yes"),
        ("n_waypoints", 1.0),
        ("layout", 3),
        ("agent_radius", -0.5),
        ("agent_radius", float("inf")),
        ("agent_radius", 30.0),
        ("crowd_radius", 0.0),
        ("sight_range", 0.0),
        ("sight_range", float("nan")),
        ("sight_range", -float("inf")),
        ("sight_range", 1e7),
        ("arena_size", 1e7),
        ("speed", 1e7),
        ("speed", 1e-6),
        ("sensor_range", 1e9),
        ("crowd_radius", 1e7),
        ("regrowth", 1e300),
        ("food_per_patch", 2**60),
        ("n_agents", 10**13),
    ],
)
def test_invalid_parameters_name_themselves(name, value):
    with pytest.raises(ValueError, match=repr(name)):
        foraging_v0.parallel_env(**{name: value})


def test_limits_say_why():
    with pytest.raises(ValueError, match=r"<= 1e\+06: positions are float32"):
        ForagingConfig(arena_size=2e6)
    with pytest.raises(ValueError, match=r"2\*\*53"):
        ForagingConfig(food_per_patch=2**51, n_food_patches=6)
    ForagingConfig(food_per_patch=2**50, n_food_patches=6)  # below the limit
    with pytest.raises(ValueError, match=r"GiB.*physical memory"):
        ForagingConfig(n_agents=10**13)
    with pytest.raises(ValueError, match="64 float32 spacings"):
        ForagingConfig(arena_size=1e6, speed=0.001)
    ForagingConfig(regrowth=2.0**53)  # the bound itself is fine ...
    w = ForagingWorld(regrowth=2.0**53, food_per_patch=5)
    w.reset(0)
    w.step(np.full(10, IDLE))  # ... and does not overflow the int64 amounts
    assert np.all(w.patch_amounts == 5)


def test_unknown_parameter_and_render_mode():
    with pytest.raises(TypeError, match=r"n_agent.*known"):
        foraging_v0.parallel_env(n_agent=3)
    with pytest.raises(ValueError, match="render_mode"):
        foraging_v0.parallel_env(render_mode="ansi")


def test_layout_that_does_not_fit_names_parameters():
    w = ForagingWorld(arena_size=20, n_food_patches=30, patch_radius=4)
    with pytest.raises(ValueError, match="n_food_patches"):
        w.reset(0)


def test_bad_layouts():
    with pytest.raises(ValueError, match="outside the arena"):
        ForagingConfig(layout=Layout(station=(200, 10)))
    with pytest.raises(ValueError, match="amount"):
        Layout(station=(1, 1), patches=((5, 5, 2.5),))
    with pytest.raises(ValueError, match="waypoint name"):
        Layout(station=(1, 1), waypoints={"station": (3, 3)})
    with pytest.raises(ValueError, match="places 2 agents"):
        ForagingConfig(
            n_agents=3,
            layout=Layout(station=(1, 1), agents={"positions": [(1, 1), (2, 2)]}),
        )
    with pytest.raises(ValueError, match="agent_0 starts inside obstacles"):
        ForagingConfig(
            n_agents=1,
            layout=Layout(
                station=(1, 1),
                obstacles=((50, 50, 5),),
                agents={"positions": [(51, 50)]},
            ),
        )


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"obstacles": ((12, 10, 3),)}, r"obstacles\[0\] overlaps the station"),
        (
            {"patches": ((50, 50, 3),), "obstacles": ((30, 30, 2), (55, 50, 3))},
            r"obstacles\[1\] overlaps patches\[0\]",
        ),
        ({"patches": ((50, 50, 3), (14, 10, 3))}, r"patches\[1\] overlaps the station"),
        (
            {"patches": ((50, 50, 3), (70, 70, 1), (50, 50, 4))},
            r"patches\[2\] overlaps patches\[0\]",
        ),
        (
            {"patches": ((50, 50, 3), (57, 50, 1))},
            r"patches\[1\] overlaps patches\[0\]",
        ),
        (
            {"obstacles": ((50, 50, 5),), "waypoints": {"waypoint-1": (52, 51)}},
            r"waypoint 'waypoint-1' is inside obstacles\[0\]",
        ),
        ({"patches": ((98, 50, 3),)}, r"patches\[0\].*not wholly inside"),
        ({"patches": ((50, 2, 3),)}, r"patches\[0\].*not wholly inside"),
    ],
)
def test_explicit_layouts_are_checked_like_drawn_ones(kw, message):
    with pytest.raises(ValueError, match=message):
        ForagingConfig(layout=Layout(station=(10, 10), **kw))
    # the same objects apart are fine
    ForagingConfig(layout=Layout(station=(10, 10), patches=((50, 50, 3), (58, 50, 1))))


def test_overlapping_bodies_in_a_layout_are_refused():
    lay = Layout(station=(10, 10), agents={"positions": [(50, 50), (50.6, 50)]})
    ForagingConfig(n_agents=2, layout=lay)  # points: fine
    ForagingConfig(n_agents=2, layout=lay, agent_radius=0.3)  # 0.6 apart: touching
    with pytest.raises(ValueError, match="agent_0 and agent_1 overlap"):
        ForagingConfig(n_agents=2, layout=lay, agent_radius=0.5)


def test_explicit_layout_is_used():
    layout = Layout(
        station=(20, 30),
        patches=((70, 70, 4), (10, 90, 9)),
        obstacles=((50, 50, 6),),
        waypoints={"home": (5, 5), "far": (95, 95)},
        agents={
            "positions": [(1, 2), (3, 4)],
            "headings": [0.5, -1.0],
            "stored": [1, 0],
        },
    )
    env = foraging_v0.parallel_env(n_agents=2, layout=layout)
    u = env.unwrapped
    assert "distance-to(home)" in u.columns and "angle-to(far)" in u.columns
    assert (
        env.observation_space("agent_0").high[u.world.column_index["food-below-me"]]
        == 9
    )
    env.reset(seed=1)
    w = u.world
    np.testing.assert_allclose(w.positions, [(1, 2), (3, 4)])
    np.testing.assert_allclose(w.headings, [0.5, -1.0], rtol=1e-6)
    np.testing.assert_array_equal(w.stored, [1, 0])
    np.testing.assert_allclose(w.patch_centers, [(70, 70), (10, 90)])
    np.testing.assert_array_equal(w.patch_amounts, [4, 9])
    np.testing.assert_allclose(w.obstacles, [(50, 50, 6)])
    np.testing.assert_allclose(w.station, (20, 30))
    assert u.food_ledger() == {"in_patches": 13, "carried": 1, "deposited": 0}
    assert hash(layout) == hash(Layout(**dataclasses.asdict(layout)))
    assert (
        ForagingConfig(n_agents=2, layout=dataclasses.asdict(layout)).layout == layout
    )


def test_drawn_layout_does_not_overlap():
    cfg = ForagingConfig(n_food_patches=10, n_obstacles=6, n_waypoints=3)
    for seed in range(5):
        w = ForagingWorld(cfg)
        w.reset(seed)
        things = [(*w.station, cfg.station_radius)]
        things += [(x, y, cfg.patch_radius) for x, y in w.patch_centers]
        things += [tuple(o) for o in w.obstacles]
        for k, (x, y, r) in enumerate(things):
            assert r <= x <= cfg.arena_size - r and r <= y <= cfg.arena_size - r
            for x2, y2, r2 in things[k + 1 :]:
                assert math.hypot(x - x2, y - y2) >= r + r2 - 1e-4
        for wx, wy in w.waypoints:
            for ox, oy, r in w.obstacles:
                assert math.hypot(wx - ox, wy - oy) >= r - 1e-4


# ------------------------------------------------------------------ semantics
def test_forward_rotate_and_walls():
    w = one_agent_world()
    obs, *_ = w.step([FWD])
    np.testing.assert_allclose(w.positions[0], (51, 50), atol=1e-5)
    w.step([LEFT])
    assert w.headings[0] == pytest.approx(math.pi / 8)  # counter-clockwise
    w.step([RIGHT])
    w.step([RIGHT])
    assert w.headings[0] == pytest.approx(-math.pi / 8)
    # walls clamp: the agent slides along them
    w.place(0, position=(99.5, 20), heading=math.pi / 4)
    w.step([FWD])
    x, y = w.positions[0]
    assert x == 100.0 and y == pytest.approx(20 + math.sqrt(0.5), abs=1e-5)
    obs = w.observe()
    assert col(w, obs, "range-ahead")[0] == 0.0
    assert col(w, obs, "range-left")[0] == 20.0  # the walls are farther: capped


def test_heading_wraps_into_half_open_interval():
    w = one_agent_world(turn_rate=math.pi / 2)
    for _ in range(4):
        w.step([LEFT])
        assert -PI32 <= w.headings[0] < PI32
    assert w.headings[0] == pytest.approx(0.0, abs=1e-6)
    w.place(0, heading=math.pi)
    assert w.headings[0] == -PI32


def test_angles_are_relative_left_positive_and_half_open():
    w = one_agent_world()
    obs = w.observe()
    assert col(w, obs, "angle-to(nearest-food)")[0] == 0.0  # patch dead ahead
    w.place(0, heading=-math.pi / 2)  # facing -y: the patch (+x) is to the left
    assert col(w, w.observe(), "angle-to(nearest-food)")[0] == pytest.approx(
        math.pi / 2
    )
    w.place(0, heading=0.0, position=(90.0, 50.0))  # the patch is exactly behind
    assert col(w, w.observe(), "angle-to(nearest-food)")[0] == -PI32


def test_obstacles_block_and_sensors_see_them():
    layout = Layout(
        station=(10, 10),
        obstacles=((60, 50, 5),),
        agents={"positions": [(54.5, 50)], "headings": [0.0]},
    )
    w = ForagingWorld(n_agents=1, layout=layout)
    obs = w.reset(0)
    assert col(w, obs, "range-ahead")[0] == pytest.approx(0.5, abs=1e-4)
    w.step([FWD])  # would end inside: cancelled
    np.testing.assert_allclose(w.positions[0], (54.5, 50))
    w.place(0, position=(55, 50))  # touching the obstacle
    assert col(w, w.observe(), "range-ahead")[0] == pytest.approx(0.0, abs=1e-3)
    w.place(0, position=(60, 40), heading=math.pi / 2)  # 10 below the centre, facing it
    obs = w.observe()
    assert col(w, obs, "range-ahead")[0] == pytest.approx(5.0, abs=1e-4)
    assert col(w, obs, "range-right")[0] == pytest.approx(20.0)  # nothing within range
    assert col(w, obs, "range-left")[0] == pytest.approx(20.0)
    w.place(0, heading=3 * math.pi / 4)  # the ahead-right ray points at the centre
    obs = w.observe()
    assert col(w, obs, "range-ahead-right")[0] == pytest.approx(5.0, abs=1e-3)
    assert col(w, obs, "range-ahead")[0] == 20.0


def test_load_unload_and_rewards():
    w = one_agent_world(capacity=2)
    w.place(0, position=(78, 50))
    obs = w.observe()
    assert col(w, obs, "food-below-me")[0] == 3
    for expected in (1, 2, 2):  # the third load finds no room
        obs, rew, *_ = w.step([LOAD])
        assert w.stored[0] == expected and rew[0] == 0
    assert w.patch_amounts[0] == 1
    assert col(w, obs, "food-stored-in-me")[0] == 2
    obs, rew, *_ = w.step([UNLOAD])  # outside the station: nothing
    assert rew[0] == 0 and w.stored[0] == 2
    w.place(0, position=(12, 12))
    assert col(w, w.observe(), "inside-station")[0] == 1
    obs, rew, *_ = w.step([UNLOAD])
    assert rew[0] == 2 and w.stored[0] == 0
    assert w.food_ledger() == {"in_patches": 1, "carried": 0, "deposited": 2}
    obs, rew, *_ = w.step([LOAD])  # no patch here
    assert w.stored[0] == 0


def test_patch_under_is_one_with_food():
    layout = Layout(
        station=(90, 90),
        patches=((50, 50, 0), (58, 50, 2), (70, 50, 5)),
        agents={"positions": [(51, 50), (57, 50)]},
    )
    w = ForagingWorld(n_agents=2, layout=layout)
    obs = w.reset(0)
    # agent 0 is in the empty patch: nothing below it, the nearest food is (58, 50)
    np.testing.assert_array_equal(col(w, obs, "food-below-me"), [0, 2])
    np.testing.assert_allclose(col(w, obs, "distance-to(nearest-food)"), [7, 1])
    w.step([LOAD, LOAD])
    w.step([LOAD, LOAD])
    np.testing.assert_array_equal(w.patch_amounts, [0, 0, 5])
    np.testing.assert_array_equal(w.stored, [0, 2])
    assert col(w, w.observe(), "food-below-me")[1] == 0


def test_fair_sharing_of_last_units():
    n, units = 50, 7
    layout = Layout(
        station=(10, 10),
        patches=((50, 50, units), (80, 80, 3)),
        agents={"positions": np.full((n, 2), 50.0)},
    )
    wins = np.zeros(n)
    for seed in range(60):
        w = ForagingWorld(n_agents=n, layout=layout)
        w.reset(seed)
        w.step(np.full(n, LOAD))
        assert w.stored.sum() == units and w.patch_amounts[0] == 0
        assert w.patch_amounts[1] == 3
        wins += w.stored
        w.step(np.full(n, LOAD))  # nothing left here
        assert w.stored.sum() == units
    # each agent wins about units / n of the time (expected 8.4 of 60)
    assert wins.min() >= 1 and wins.max() <= 20


def test_no_food_left_sentinel():
    layout = Layout(station=(10, 10), patches=((50, 50, 0),))
    w = ForagingWorld(n_agents=3, layout=layout)
    obs = w.reset(0)
    assert w.no_food_distance == pytest.approx(2 * math.sqrt(2) * 100, rel=1e-6)
    assert np.all(
        col(w, obs, "distance-to(nearest-food)") == np.float32(w.no_food_distance)
    )
    assert np.all(col(w, obs, "angle-to(nearest-food)") == 0)
    assert np.all(col(w, obs, "food-below-me") == 0)
    w2 = ForagingWorld(n_agents=2, n_food_patches=0)  # no patches at all
    obs = w2.reset(0)
    assert np.all(
        col(w2, obs, "distance-to(nearest-food)") == np.float32(w2.no_food_distance)
    )


def test_place_validation_and_batched_place():
    layout = Layout(station=(10, 10), obstacles=((50, 50, 5),))
    w = ForagingWorld(n_agents=4, layout=layout, capacity=3)
    w.reset(0)
    with pytest.raises(ValueError, match="inside an obstacle"):
        w.place(1, position=(51, 50))
    with pytest.raises(ValueError, match="outside the arena"):
        w.place(1, position=(-1, 50))
    with pytest.raises(ValueError, match="capacity=3"):
        w.place(2, stored=4)
    with pytest.raises(ValueError, match="out of range"):
        w.place(4, heading=0)
    w.place([0, 2], position=[(1, 1), (2, 2)], heading=0.25, stored=3)
    np.testing.assert_allclose(w.positions[[0, 2]], [(1, 1), (2, 2)])
    np.testing.assert_array_equal(w.stored, [3, 0, 3, 0])
    with pytest.raises(ValueError):
        w.positions[0, 0] = 5.0  # state is read-only outside place()


def test_regrowth():
    layout = Layout(
        station=(10, 10), patches=((50, 50, 2),), agents={"positions": [(50, 50)]}
    )
    w = ForagingWorld(n_agents=1, layout=layout, regrowth=0.5, capacity=5)
    w.reset(0)
    w.step([LOAD])
    w.step([LOAD])  # two loads and one regrown unit
    assert w.patch_amounts[0] == 1
    for _ in range(10):
        w.step([IDLE])
    assert w.patch_amounts[0] == 2  # never above the initial amount


def test_sense_agents():
    layout = Layout(
        station=(10, 10),
        agents={
            "positions": [(50, 50), (53, 54), (90, 90)],
            "headings": [0.0, 0.0, math.pi / 2],
        },
    )
    w = ForagingWorld(n_agents=3, layout=layout, sense_agents=True)
    obs = w.reset(0)
    d = col(w, obs, "distance-to(nearest-agent)")
    a = col(w, obs, "angle-to(nearest-agent)")
    np.testing.assert_allclose(d, [5, 5, math.hypot(37, 36)], rtol=1e-5)
    assert a[0] == pytest.approx(math.atan2(4, 3))
    assert a[2] == pytest.approx(math.atan2(-36, -37) - math.pi / 2 + 2 * math.pi)
    w1 = ForagingWorld(n_agents=1, sense_agents=True)
    obs = w1.reset(0)
    assert col(w1, obs, "distance-to(nearest-agent)")[0] == np.float32(
        w1.no_food_distance
    )


def test_obs_arrays_are_fresh_and_column_major():
    w = ForagingWorld(n_agents=5)
    first = w.reset(0)
    keep = first.copy()
    w.step(np.zeros(5, dtype=int))
    np.testing.assert_array_equal(first, keep)
    assert first.flags.f_contiguous and first.dtype == np.float32


# ------------------------------------------------------------- the forager
def forage(world, forager, steps):
    obs = world.reset(0)
    forager.reset(world.n_agents)
    total = 0.0
    for _ in range(steps):
        obs, rew, *_ = world.step(forager.act(obs))
        total += rew.sum()
    return total


def test_hand_coded_forager_harvests_default_world():
    w = ForagingWorld()
    f = HandCodedForager(
        w.columns,
        w.actions,
        capacity=5,
        turn_rate=math.pi / 8,
        no_food_distance=w.no_food_distance,
    )
    total = forage(w, f, 1000)
    all_food = 6 * 20
    assert total >= 0.8 * all_food
    assert w.food_ledger()["deposited"] == total


def test_hand_coded_forager_beats_random():
    w = ForagingWorld(n_agents=10)
    f = HandCodedForager(w.columns, w.actions, capacity=5)
    assert forage(w, f, 400) > forage(w, RandomPolicy(6, seed=0), 400) + 10


def test_forager_corner_cases():
    # starts full: deposits first; a patch that empties before it is full: next patch
    layout = Layout(
        station=(10, 10),
        patches=((30, 10, 2), (50, 10, 10)),
        agents={
            "positions": [(30, 10), (30, 10)],
            "headings": [0.0, 0.0],
            "stored": [5, 0],
        },
    )
    w = ForagingWorld(n_agents=2, layout=layout, capacity=5)
    f = HandCodedForager(
        w.columns, w.actions, capacity=5, no_food_distance=w.no_food_distance
    )
    obs = w.reset(0)
    f.reset(2)
    acts = f.act(obs)
    assert f.mode.tolist() == [1, 0]
    assert acts[1] == LOAD
    assert acts[0] in (LEFT, RIGHT)  # turning toward the station behind it
    for _ in range(120):
        obs, *_ = w.step(f.act(obs))
    # agent 1 took the 2 units here, then 3 from the next patch, and went home
    assert w.patch_amounts[0] == 0 and w.patch_amounts[1] <= 7
    assert w.food_ledger()["deposited"] >= 5


def test_forager_needs_the_columns():
    with pytest.raises(LookupError, match="food-below-me"):
        HandCodedForager(["distance-to(station)"], ACTIONS, capacity=5)
    f = HandCodedForager(ForagingWorld().columns, ACTIONS, capacity=5)
    f.reset(3)
    with pytest.raises(ValueError, match="reset"):
        f.act(np.zeros((4, 12), np.float32))


def test_forager_idles_when_no_food_is_left():
    layout = Layout(station=(10, 10), patches=((50, 50, 0),))
    w = ForagingWorld(n_agents=4, layout=layout)
    f = HandCodedForager(w.columns, w.actions, 5, no_food_distance=w.no_food_distance)
    obs = w.reset(0)
    f.reset(4)
    assert np.all(f.act(obs) == IDLE)


# ---------------------------------------------------------------- rendering
def test_rgb_array_frame():
    env = foraging_v0.parallel_env(
        n_agents=20, n_obstacles=2, n_waypoints=2, render_mode="rgb_array"
    )
    env.reset(seed=0)
    frame = env.render()
    assert frame.ndim == 3 and frame.shape[2] == 3 and frame.dtype == np.uint8
    assert frame.shape[0] > 300 and frame.shape[1] > 300
    assert len(np.unique(frame.reshape(-1, 3), axis=0)) > 20  # not blank
    env.close()


def test_human_without_display_warns_and_returns_none(monkeypatch):
    import hfa_marl.envs.render as render

    monkeypatch.setattr(render, "_warned_no_display", False)
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    env = foraging_v0.parallel_env(n_agents=3, render_mode="human")
    env.reset(seed=0)
    with pytest.warns(RuntimeWarning, match="display"):
        assert env.render() is None
    env.step(dict.fromkeys(env.agents, FWD))
    env.close()


def test_render_without_mode_returns_none():
    env = foraging_v0.parallel_env(n_agents=2)
    env.reset(seed=0)
    with pytest.warns(UserWarning, match="render_mode"):
        assert env.render() is None


def test_overrides_are_checked_against_the_given_config():
    from hfa_marl.envs.config import ForagingConfig

    w = ForagingWorld(ForagingConfig(arena_size=200), obstacle_radius=60)
    assert w.config.obstacle_radius == 60
    with pytest.raises(TypeError, match="unknown parameters"):
        ForagingWorld(ForagingConfig(), n_agent=3)
    with pytest.raises(RuntimeError, match="reset"):
        ForagingWorld(n_agents=3).patch_amounts  # noqa: B018


# ------------------------------------------------- bodies, sight, crowd senses
ALL_ON = {
    "agent_radius": 0.8,
    "sense_agents": True,
    "sight_range": 12.0,
    "crowd_radius": 6.0,
    "n_obstacles": 2,
    "n_waypoints": 1,
    "food_per_patch": 3,
}


def test_parallel_and_aec_api_with_every_option():
    parallel_api_test(foraging_v0.parallel_env(n_agents=12, **ALL_ON), num_cycles=60)
    api_test(foraging_v0.env(n_agents=6, **ALL_ON), num_cycles=40)


def pair_world(p0, p1, h0=0.0, h1=math.pi, **kw):
    lay = Layout(
        station=(10, 10),
        agents={"positions": [p0, p1], "headings": [h0, h1]},
    )
    w = ForagingWorld(n_agents=2, layout=lay, **kw)
    w.reset(0)
    return w


def test_head_on_bodies_stop_touching_and_symmetrically():
    # 2.0 apart, radius 0.5, both step 1.0 towards each other: they would meet at
    # one point; separation leaves them touching, each having yielded equally
    w = pair_world((49, 50), (51, 50), agent_radius=0.5)
    w.step([FWD, FWD])
    p = w.positions.astype(float)
    assert np.hypot(*(p[0] - p[1])) >= 2 * 0.5 * 0.99
    assert p[0, 0] - 49 == pytest.approx(51 - p[1, 0], abs=1e-5)  # mirror images
    assert p[0, 1] == pytest.approx(50) and p[1, 1] == pytest.approx(50)
    # swapping the indices gives the mirrored result: no index wins
    w2 = pair_world((51, 50), (49, 50), math.pi, 0.0, agent_radius=0.5)
    w2.step([FWD, FWD])
    np.testing.assert_allclose(w2.positions[::-1], w.positions, atol=1e-5)


def test_a_mover_pushes_a_resting_body_half_the_overlap():
    w = pair_world((49, 50), (50.5, 50), h1=0.0, agent_radius=0.5)
    w.step([FWD, IDLE])  # 0 would end at 50: 0.5 into 1
    p = w.positions.astype(float)
    assert np.hypot(*(p[0] - p[1])) == pytest.approx(1.0, rel=2e-3)
    assert p[0, 0] == pytest.approx(49.75, abs=1e-3)  # both yield 0.25
    assert p[1, 0] == pytest.approx(50.75, abs=1e-3)


def test_points_pass_through_each_other_by_default():
    w = pair_world((49.5, 50), (50.5, 50))
    w.step([FWD, FWD])
    np.testing.assert_allclose(w.positions, [(50.5, 50), (49.5, 50)], atol=1e-5)


def test_jam_at_the_station_stays_valid():
    """Hundreds of bodies all driving at the station's centre: every step ends
    with no overlap, inside the arena, and the work stays bounded."""
    n = 400
    w = ForagingWorld(
        n_agents=n,
        arena_size=60.0,
        agent_radius=0.6,
        sense_agents=True,
        n_food_patches=0,
    )
    w.reset(3)
    sx, sy = (float(v) for v in w.station)
    for _ in range(40):
        p = w.positions.astype(float)
        want = np.arctan2(sy - p[:, 1], sx - p[:, 0])
        err = (want - w.headings + np.pi) % (2 * np.pi) - np.pi
        act = np.where(err > 0.3, LEFT, np.where(err < -0.3, RIGHT, FWD))
        w.step(act)
        p = w.positions.astype(float)
        d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert d.min() >= 2 * 0.6 * 0.98
        assert np.all((p >= 0) & (p <= 60))
    near = np.hypot(p[:, 0] - sx, p[:, 1] - sy)
    assert np.sum(near < 8) > 50  # they did crowd in


def test_bodies_respect_obstacles_and_walls():
    lay = Layout(
        station=(10, 10),
        obstacles=((50, 50, 3),),
        agents={"positions": [(50, 46.9), (50, 45.7)], "headings": [0.0, math.pi / 2]},
    )
    w = ForagingWorld(n_agents=2, layout=lay, agent_radius=0.5)
    w.reset(0)
    w.step([IDLE, FWD])  # 1 pushes 0 towards the obstacle: no one enters it
    p = w.positions.astype(float)
    assert np.all(np.hypot(p[:, 0] - 50, p[:, 1] - 50) >= 3)
    assert np.hypot(*(p[0] - p[1])) >= 0.99


def test_reset_places_bodies_apart_and_fails_clearly():
    w = ForagingWorld(n_agents=3000, arena_size=100.0, agent_radius=0.5, n_obstacles=3)
    w.reset(0)
    p = w.positions.astype(float)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(p).query(p, k=2)
    assert d[:, 1].min() >= 1.0 - 1e-5
    with pytest.raises(ValueError, match="Cannot place 30000 agents of agent_radius"):
        ForagingWorld(n_agents=30000, arena_size=100.0, agent_radius=0.5).reset(0)


def test_place_refuses_overlapping_bodies():
    w = pair_world((40, 50), (60, 50), agent_radius=1.0)
    with pytest.raises(
        ValueError,
        match="agent_1 and agent_0 would overlap|agent_0 and agent_1 would overlap",
    ):
        w.place(1, position=(41, 50))
    w.place(1, position=(42.5, 50))
    w.place([0, 1], position=[(20, 20), (20, 23)])


def test_limited_sight_food():
    lay = Layout(
        station=(10, 10),
        patches=((80, 50, 3),),
        agents={"positions": [(50, 50), (70, 50)], "headings": [0.0, 0.0]},
    )
    w = ForagingWorld(n_agents=2, layout=lay, sight_range=20.0)
    obs = w.reset(0)
    np.testing.assert_array_equal(col(w, obs, "food-in-sight"), [0, 1])
    d = col(w, obs, "distance-to(nearest-food)")
    assert d[0] == np.float32(w.no_food_distance) and d[1] == pytest.approx(10)
    assert col(w, obs, "angle-to(nearest-food)")[0] == 0.0
    assert obs.shape[1] == 13


def test_crowd_columns():
    pos = [(50, 50), (53, 54), (50, 46), (90, 90), (80, 80)]
    lay = Layout(station=(10, 10), agents={"positions": pos, "headings": [0.0] * 5})
    w = ForagingWorld(n_agents=5, layout=lay, sense_agents=True, crowd_radius=5.0)
    obs = w.reset(0)
    np.testing.assert_array_equal(col(w, obs, "agents-near-me"), [2, 1, 1, 0, 0])
    # agent 0's crowd: the centroid of (53, 54) and (50, 46) = (51.5, 50)
    assert col(w, obs, "distance-to(crowd)")[0] == pytest.approx(1.5)
    assert col(w, obs, "angle-to(crowd)")[0] == pytest.approx(0.0, abs=1e-6)
    far = np.float32(w.no_food_distance)
    assert col(w, obs, "distance-to(crowd)")[3] == far
    assert col(w, obs, "angle-to(crowd)")[3] == 0.0
    # nearest agent of 3 is 4 (unlimited sight); within sight 10 it is no one
    assert col(w, obs, "distance-to(nearest-agent)")[3] == pytest.approx(
        math.hypot(10, 10)
    )
    w = ForagingWorld(n_agents=5, layout=lay, sense_agents=True, sight_range=10.0)
    obs = w.reset(0)
    assert col(w, obs, "distance-to(nearest-agent)")[3] == far
    assert col(w, obs, "agents-near-me")[0] == 2


def test_target_positions_match_the_columns():
    w = ForagingWorld(n_agents=40, arena_size=50.0, sense_agents=True, sight_range=8.0)
    obs = w.reset(2)
    for target in ("station", "nearest-food", "nearest-agent", "crowd"):
        xy, ok = w.target_positions(target)
        d, a = w.relative(xy, ok)
        np.testing.assert_allclose(d, col(w, obs, f"distance-to({target})"), rtol=1e-5)
        np.testing.assert_allclose(a, col(w, obs, f"angle-to({target})"), atol=1e-4)
    with pytest.raises(ValueError, match="Unknown target 'nowhere'"):
        w.target_positions("nowhere")


def test_world_step_and_the_dict_path_follow_one_action_rule():
    """Booleans are not actions on either path; integral floats are on both."""
    world = ForagingWorld(n_agents=3)
    world.reset(0)
    with pytest.raises(ValueError, match="agent_0: action True"):
        world.step(np.array([True, False, True]))
    with pytest.raises(ValueError, match="agent_1: action True"):
        world.step(np.array([0, True, 1], dtype=object))
    with pytest.raises(ValueError, match="agent_2: action nan"):
        world.step(np.array([0, 1, float("nan")], dtype=object))
    world.step(np.array([0, 2.0, 5], dtype=object))  # an integral float is fine
