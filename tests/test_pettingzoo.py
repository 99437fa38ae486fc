"""foraging_v0 as third-party code meets it: SuperSuit's wrappers and vector envs,
PettingZoo's test suite (state, API, seeding, max cycles, rendering), ``np_random``,
the global state, per-agent spaces, and the errors for misuse.

Small worlds and few cycles: the whole file runs in a few seconds.
"""

from __future__ import annotations

import dataclasses
import enum
import math
import re
import warnings

import numpy as np
import pytest
import supersuit as ss
from gymnasium.spaces import Box, Discrete
from pettingzoo.test import (
    api_test,
    max_cycles_test,
    parallel_api_test,
    parallel_seed_test,
    render_test,
    seed_test,
    state_test,
)
from pettingzoo.utils.wrappers import FrameSkipParallelV1, FrameSkipV1

from hfa_marl.envs import ForagingConfig, Layout, foraging_v0
from hfa_marl.envs.foraging_v0 import UnknownAgentError

IDLE = 5
# PettingZoo's API tests pass reset(options={"options": 1}); foraging_v0 warns
pytestmark = pytest.mark.filterwarnings("ignore:foraging_v0. reset.. ignores")


def small(**kw):
    return foraging_v0.parallel_env(**{"n_agents": 4, "max_cycles": 30, **kw})


def rollout(env, seed, steps, policy_seed=3):
    """Observations, rewards and states of ``steps`` random steps (or fewer)."""
    obs, _ = env.reset(seed=seed)
    rng = np.random.default_rng(policy_seed)
    out = [np.stack([obs[a] for a in env.agents]), env.unwrapped.state()]
    for _ in range(steps):
        if not env.agents:
            break
        acts = dict(
            zip(env.agents, rng.integers(0, 6, len(env.agents)).tolist(), strict=True)
        )
        obs, rew, *_ = env.step(acts)
        out += [np.stack(list(obs.values())), np.array(list(rew.values()))]
        out.append(env.unwrapped.state())
    return out


def assert_same(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x, y)


# ------------------------------------------------------------------- SuperSuit
@pytest.mark.parametrize("frames", [2, (1, 3)])
def test_supersuit_frame_skip_parallel(frames):
    def run(seed):
        env = ss.frame_skip_v0(small(max_cycles=20), frames)
        obs, _ = env.reset(seed=seed)
        rewards, steps = 0.0, 0
        while env.agents:
            obs, rew, term, trunc, _ = env.step(dict.fromkeys(env.agents, 0))
            rewards += sum(rew.values())
            steps += 1
            assert set(obs) == set(rew) == set(term) == set(trunc)
        return steps, env.unwrapped.world.t

    steps, t = run(1)
    if frames == 2:
        assert (steps, t) == (10, 20)
    else:
        assert 7 <= steps <= 20 and t == 20
    assert run(1) == (steps, t)  # the random skips come from the seeded np_random


def test_supersuit_frame_skip_aec():
    env = ss.frame_skip_v0(foraging_v0.env(n_agents=3, max_cycles=12), 3)
    env.reset(seed=0)
    for _ in env.agent_iter():
        _, _, term, trunc, _ = env.last()
        env.step(None if term or trunc else 0)
    assert env.unwrapped.world.t == 12


def test_pettingzoo_frame_skip_uses_np_random():
    def skips(seed):
        env = FrameSkipParallelV1(small(max_cycles=40), (1, 4))
        env.reset(seed=seed)
        ticks = []
        while env.agents:
            before = env.unwrapped.world.t
            env.step(dict.fromkeys(env.agents, IDLE))
            ticks.append(env.unwrapped.world.t - before)
        return ticks

    assert skips(5) == skips(5)
    assert len(set(skips(5))) > 1
    aec = FrameSkipV1(foraging_v0.env(n_agents=2, max_cycles=10), 2)
    aec.reset(seed=0)
    for _ in aec.agent_iter():
        _, _, term, trunc, _ = aec.last()
        aec.step(None if term or trunc else IDLE)
    assert aec.unwrapped.world.t == 10


def test_supersuit_frame_stack():
    env = ss.frame_stack_v1(small(), 3)
    space = env.observation_space("agent_0")
    d = len(env.unwrapped.columns)
    assert space.shape == (3 * d,) and space.dtype == np.float32
    obs, _ = env.reset(seed=0)
    for _ in range(5):
        for o in obs.values():
            assert space.contains(o)
        obs, *_ = env.step(dict.fromkeys(env.agents, 0))
    latest = env.unwrapped.world.observe()[0]
    np.testing.assert_array_equal(obs["agent_0"][-d:], latest)


def test_supersuit_black_death():
    env = ss.black_death_v3(small(max_cycles=6))
    obs, _ = env.reset(seed=0)
    assert set(obs) == set(env.possible_agents)
    for _ in range(5):
        obs, _, term, _, _ = env.step(dict.fromkeys(env.agents, 0))
        assert set(obs) == set(env.possible_agents)
        assert not any(term.values())


def test_supersuit_vector_envs():
    vec = ss.pettingzoo_env_to_vec_env_v1(small(max_cycles=5))
    assert vec.num_envs == 4
    obs, infos = vec.reset(seed=0)
    assert obs.shape == (4, len(vec.par_env.unwrapped.columns))
    assert obs.dtype == np.float32 and len(infos) == 4
    for t in range(1, 8):
        obs, rew, term, trunc, infos = vec.step(np.zeros(4, dtype=np.int64))
        assert obs.shape == (4, vec.observation_space.shape[0])
        assert rew.dtype == np.float32 and not term.any()
        assert trunc.all() == (t == 5)  # truncates at 5, then resets itself
        if t == 5:
            assert "terminal_observation" in infos[0]
    venv = ss.concat_vec_envs_v1(vec, 2, num_cpus=0, base_class="gymnasium")
    obs, _ = venv.reset(seed=3)
    assert obs.shape == (8, vec.observation_space.shape[0])
    for _ in range(7):
        obs, rew, term, trunc, _ = venv.step(np.full(8, 2))
        assert obs.shape[0] == rew.shape[0] == 8
        assert np.all(obs >= vec.observation_space.low)
        assert np.all(obs <= vec.observation_space.high)


# ------------------------------------------------------- PettingZoo test suite
def test_state_test():
    state_test(
        foraging_v0.env(n_agents=4, n_obstacles=2, n_waypoints=1, max_cycles=20),
        small(n_obstacles=2, n_waypoints=1),
        num_cycles=25,
    )


def test_pettingzoo_api_tests():
    parallel_api_test(small(n_obstacles=1, sense_agents=True), num_cycles=40)
    api_test(foraging_v0.env(n_agents=3, n_waypoints=1, max_cycles=20), num_cycles=25)


def test_pettingzoo_seed_tests():
    seed_test(lambda: foraging_v0.env(n_agents=3, max_cycles=20), num_cycles=15)
    parallel_seed_test(lambda: small(), num_cycles=15)


def test_pettingzoo_max_cycles_and_render():
    max_cycles_test(foraging_v0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # no display: human is a no-op
        render_test(
            lambda render_mode=None: foraging_v0.env(
                n_agents=3, max_cycles=20, render_mode=render_mode
            )
        )


# ---------------------------------------------------------------- np_random
def test_np_random_is_seeded_by_reset_and_independent_of_the_world():
    a, b = small(), small()
    a.reset(seed=7)
    b.reset(seed=7)
    assert isinstance(a.np_random, np.random.Generator)
    assert a.np_random.integers(1 << 30, size=5).tolist() == (
        b.np_random.integers(1 << 30, size=5).tolist()
    )
    assert a.np_random is not a.world_np_random  # two streams
    # drawing from np_random leaves the world's trajectory alone
    kw = dict(n_agents=30, food_per_patch=1, max_cycles=60)
    plain = rollout(foraging_v0.parallel_env(**kw), seed=2, steps=60)
    env = foraging_v0.parallel_env(**kw)
    env.reset(seed=2)
    env.np_random.random(1000)
    drawn = rollout(env, seed=2, steps=60)
    assert_same(plain, drawn)
    # reset(seed=None) continues the stream, a new seed restarts it
    a.reset(seed=7)
    first = a.np_random.random()
    a.reset()
    assert a.np_random.random() != first
    a.reset(seed=7)
    assert a.np_random.random() == first
    c = small()
    c.reset(seed=8)
    assert c.np_random.random() != first


def test_np_random_through_wrappers_and_setter():
    aec = foraging_v0.env(n_agents=2)
    aec.reset(seed=1)
    assert aec.unwrapped.np_random is aec.unwrapped.np_random
    env = small()
    assert isinstance(env.np_random, np.random.Generator)  # before reset: entropy
    g = np.random.default_rng(0)
    env.np_random = g
    assert env.np_random is g
    with pytest.raises(TypeError, match="np_random"):
        env.np_random = 3
    with pytest.raises(RuntimeError, match="reset"):
        _ = small().world_np_random


# -------------------------------------------------------------------- state
def test_state_layout_and_values():
    layout = Layout(
        station=(20, 30),
        patches=((70, 70, 4), (10, 90, 9)),
        obstacles=((50, 50, 6),),
        waypoints={"home": (5, 5)},
        agents={"positions": [(1, 2), (3, 4), (8, 9)], "stored": [1, 0, 2]},
    )
    env = foraging_v0.parallel_env(n_agents=3, layout=layout, max_cycles=10)
    u = env.unwrapped
    lay = u.state_layout
    assert list(lay) == [
        "t",
        "deposited",
        "regrowth_carry",
        "station",
        "patch_xy",
        "patch_amounts",
        "obstacles",
        "waypoints",
        "agent_xy",
        "agent_headings",
        "agent_stored",
    ]
    assert env.state_space.shape == (4 * 3 + 3 * 2 + 3 * 1 + 2 * 1 + 5,)
    env.reset(seed=0)
    s = env.state()
    w = u.world
    assert s.dtype == np.float32 and s.ndim == 1 and env.state_space.contains(s)
    np.testing.assert_array_equal(s[lay["agent_xy"]].reshape(-1, 2), w.positions)
    np.testing.assert_array_equal(s[lay["agent_headings"]], w.headings)
    np.testing.assert_array_equal(s[lay["agent_stored"]], [1, 0, 2])
    np.testing.assert_array_equal(s[lay["patch_amounts"]], [4, 9])
    np.testing.assert_array_equal(s[lay["patch_xy"]], [70, 70, 10, 90])
    np.testing.assert_array_equal(s[lay["obstacles"]], [50, 50, 6])
    np.testing.assert_array_equal(s[lay["station"]], [20, 30])
    np.testing.assert_array_equal(s[lay["waypoints"]], [5, 5])
    assert s[lay["t"]][0] == 0
    env.step(dict.fromkeys(env.agents, IDLE))
    s2 = env.state()
    assert s2[lay["t"]][0] == 1 and s is not s2 and s[lay["t"]][0] == 0
    assert env.state_space.high[lay["t"]][0] == 10
    # all the food there can be: patches 13 + carried capacity 3 * 5
    assert env.state_space.high[lay["deposited"]][0] >= 28


def test_state_replays_the_world():
    """Same seed, same actions: same states; different seed: different states."""
    kw = dict(n_agents=10, n_obstacles=2, regrowth=0.3, food_per_patch=2)
    a = rollout(foraging_v0.parallel_env(**kw), seed=4, steps=40)
    b = rollout(foraging_v0.parallel_env(**kw), seed=4, steps=40)
    assert_same(a, b)
    c = rollout(foraging_v0.parallel_env(**kw), seed=5, steps=1)
    assert not np.array_equal(a[1], c[1])


def test_state_space_follows_max_cycles_through_the_aec_form():
    aec = foraging_v0.env(n_agents=2, max_cycles=10)
    par = aec.unwrapped
    assert aec.state_space is par.state_space
    t = par.state_layout["t"]
    par.max_cycles = 50  # parallel_api_test and max_cycles_test set this
    assert aec.state_space is par.state_space
    assert aec.state_space.high[t][0] == 50
    aec.reset(seed=0)
    assert aec.state_space.contains(aec.state())


def test_state_before_reset_raises():
    with pytest.raises(RuntimeError, match=r"reset\(\) before state"):
        small().state()


# --------------------------------------------------------- per-agent spaces
def test_each_agent_has_its_own_cached_spaces():
    env = small()
    a0, a1 = env.action_space("agent_0"), env.action_space("agent_1")
    assert a0 is env.action_space("agent_0") and a0 is not a1 and a0 == a1
    o0, o1 = env.observation_space("agent_0"), env.observation_space("agent_1")
    assert o0 is env.observation_space("agent_0") and o0 is not o1 and o0 == o1
    assert isinstance(a0, Discrete) and isinstance(o0, Box)
    # seeding one agent's space leaves the others' alone
    a0.seed(1)
    a1.seed(1)
    first = [int(a0.sample()) for _ in range(20)]
    env.action_space("agent_2").seed(99)
    a0.seed(1)
    assert [int(a0.sample()) for _ in range(20)] == first
    assert [int(a1.sample()) for _ in range(20)] == first
    # mutating one agent's Box does not move the others'
    o0.high[0] = 1.0
    assert o1.high[0] != 1.0


def test_spaces_are_lazy_and_mappings_work():
    env = foraging_v0.parallel_env(n_agents=100_000)
    assert len(env._obs_spaces) == len(env._act_spaces) == 0
    assert len(env.action_spaces) == 100_000
    assert (
        "agent_99999" in env.action_spaces and "agent_100000" not in env.action_spaces
    )
    assert len(env._act_spaces) == 0  # membership makes no spaces
    assert env.action_spaces["agent_5"] is env.action_space("agent_5")
    assert env.observation_spaces["agent_7"] is env.observation_space("agent_7")
    assert len(env._act_spaces) == 1 and len(env._obs_spaces) == 1
    assert next(iter(env.observation_spaces)) == "agent_0"
    with pytest.raises(KeyError, match="agent_100000"):
        env.action_spaces["agent_100000"]
    small_env = small()
    assert dict(small_env.action_spaces) == {
        a: small_env.action_space(a) for a in small_env.possible_agents
    }


@pytest.mark.parametrize(
    "agent", ["agent_99", "Agent_0", "agent_01", "agent_-1", "agent_", 3, None, "４"]
)
def test_unknown_agent_space_names_it(agent):
    env = small()
    for get in (env.observation_space, env.action_space):
        with pytest.raises(UnknownAgentError, match=re.escape(repr(agent))) as err:
            get(agent)
        assert isinstance(err.value, KeyError)
        assert "agent_0 ... agent_3" in str(err.value)


# ------------------------------------------------------------------ misuse
def test_step_before_reset_raises():
    env = small()
    with pytest.raises(RuntimeError, match=r"reset\(\) before step"):
        env.step({})
    with pytest.raises(RuntimeError, match=r"reset\(\) before step"):
        env.step(dict.fromkeys(env.possible_agents, 0))


def test_step_after_the_end_warns_and_returns_empty_dicts(caplog):
    env = small(max_cycles=2)
    env.reset(seed=0)
    env.step(dict.fromkeys(env.agents, 0))
    env.step(dict.fromkeys(env.agents, 0))
    assert env.agents == []
    with caplog.at_level("WARNING"):
        assert env.step({}) == ({}, {}, {}, {}, {})
    assert "step() called after all agents are terminated or truncated" in caplog.text
    env.reset(seed=0)
    assert len(env.agents) == 4


def test_action_for_unknown_agent_names_it():
    env = small()
    env.reset(seed=0)
    acts = dict.fromkeys(env.agents, 0)
    with pytest.raises(ValueError, match="'Agent_0', which is not a live agent"):
        env.step({**acts, "Agent_0": 1})
    # a typo for a live agent: both names in the message
    del acts["agent_0"]
    acts["Agent_0"] = 0
    with pytest.raises(ValueError, match=r"no action for agent_0.*'Agent_0'"):
        env.step(acts)
    with pytest.raises(ValueError, match="'agent_9', which is not a live agent"):
        env.step({**dict.fromkeys(env.agents, 0), "agent_9": 0})
    with pytest.raises(TypeError, match="dict"):
        env.step([0, 0, 0, 0])
    assert env.unwrapped.world.t == 0  # nothing stepped


class Act(enum.IntEnum):
    FORWARD = 0
    IDLE = 5


@pytest.mark.parametrize(
    "bad",
    [
        float("inf"),
        float("-inf"),
        float("nan"),
        np.float32("nan"),
        "3",
        "0",
        b"1",
        True,
        False,
        np.True_,
        None,
        2.5,
        6,
        -1,
        2**70,
        [1],
        np.array([1]),
        np.array(True),
        "forward",
    ],
)
def test_invalid_action_values_name_the_agent(bad):
    env = small()
    env.reset(seed=0)
    acts = {"agent_0": 0, "agent_1": 0, "agent_2": bad, "agent_3": 0}
    with pytest.raises(ValueError, match=r"^agent_2: action .* is not in Discrete"):
        env.step(acts)
    assert env.unwrapped.world.t == 0


@pytest.mark.parametrize(
    "good",
    [3, np.int8(3), np.uint64(3), np.int64(3), 3.0, np.float32(3), np.array(3), Act(5)],
)
def test_valid_action_values(good):
    env = small()
    env.reset(seed=0)
    env.step({"agent_0": 0, "agent_1": good, "agent_2": 1, "agent_3": 2})
    assert env.unwrapped.world.t == 1


def test_one_rule_for_strings_in_both_paths():
    """world.step and the dict path refuse the same string and float values."""
    env = small()
    env.reset(seed=0)
    w = env.unwrapped.world
    for bad in ("0", "3", 2.5, float("nan"), 6.0):
        with pytest.raises(ValueError, match=r"^agent_1: action"):
            w.step(np.array([0, bad, 0, 0], dtype=object))
        with pytest.raises(ValueError, match=r"^agent_1: action"):
            env.step({"agent_0": 0, "agent_1": bad, "agent_2": 0, "agent_3": 0})


@pytest.mark.parametrize(
    "seed, error",
    [
        (-1, ValueError),
        (1.5, TypeError),
        ("abc", TypeError),
        (True, TypeError),
        (np.float64(2), TypeError),
        ([1], TypeError),
    ],
)
def test_bad_seed_names_the_argument(seed, error):
    env = small()
    with pytest.raises(error, match=r"seed=" + re.escape(repr(seed))):
        env.reset(seed=seed)
    assert env.agents == []
    env.reset(seed=np.int64(3))  # numpy ints will do
    assert env.agents


def test_reset_options():
    env = small()
    with pytest.raises(ValueError, match="'n_agents'"):
        env.reset(options={"n_agents": 2})
    with pytest.raises(ValueError, match="'max_cycles'"):
        env.reset(seed=0, options={"max_cycles": 5})
    with pytest.raises(ValueError, match="'render_mode'"):
        env.reset(options={"render_mode": "human"})
    with pytest.raises(TypeError, match="options"):
        env.reset(options=3)
    assert env.agents == []
    with pytest.warns(UserWarning, match="'shuffle'"):
        env.reset(options={"shuffle": True})
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        env.reset(seed=1, options={})
        env.reset(seed=1, options=None)
    aec = foraging_v0.env(n_agents=2)
    with pytest.raises(ValueError, match="'n_agents'"):
        aec.reset(options={"n_agents": 3})


# ---------------------------------------- dtypes and bounds under every option
def option_value(name: str):
    """A non-default test value for each world option (new options get one from
    their default: a bool flips, a zero becomes positive, a number grows)."""
    known = {
        "n_agents": 7,
        "arena_size": 60.0,
        "n_food_patches": 3,
        "food_per_patch": 2,
        "patch_radius": 6.0,
        "station_radius": 8.0,
        "capacity": 2,
        "speed": 2.5,
        "turn_rate": math.pi / 3,
        "n_obstacles": 3,
        "obstacle_radius": 4.0,
        "n_waypoints": 2,
        "sensor_range": 7.0,
        "sense_agents": True,
        "regrowth": 0.4,
        "max_cycles": 40,
        "agent_radius": 1.5,
        "sight_range": 15.0,
        "crowd_radius": 8.0,
        "layout": Layout(
            station=(10, 10),
            patches=((50, 50, 3), (80, 20, 1)),
            obstacles=((30, 70, 6),),
            waypoints={"a": (90, 90)},
            agents={"positions": np.full((7, 2), 50.0), "stored": [1] * 7},
        ),
    }
    if name in known:
        return known[name]
    default = next(
        f.default for f in dataclasses.fields(ForagingConfig) if f.name == name
    )
    if isinstance(default, bool):
        return not default
    if isinstance(default, int | float):
        if math.isinf(default):  # "no limit": try a finite one
            return 15.0
        return type(default)(1) if default == 0 else type(default)(default * 2)
    return None


OPTIONS = [n for n in ForagingConfig.parameter_names() if n != "max_cycles"]


def check_in_spaces(env, steps=40, seed=0):
    u = env.unwrapped
    obs, _ = env.reset(seed=seed)
    space = env.observation_space(env.possible_agents[0])
    rng = np.random.default_rng(seed)
    for t in range(steps + 1):
        state = env.state()
        assert state.dtype == np.float32 and env.state_space.contains(state), t
        rows = np.stack(list(obs.values()))
        assert rows.dtype == np.float32 and rows.shape[1] == len(u.columns)
        low_ok = rows >= space.low
        high_ok = rows <= space.high
        assert low_ok.all() and high_ok.all(), (
            t,
            [u.columns[k] for k in np.flatnonzero(~(low_ok & high_ok).all(axis=0))],
        )
        for o in list(obs.values())[:3]:
            assert space.contains(o)
        if not env.agents:
            break
        acts = dict(
            zip(env.agents, rng.integers(0, 6, len(env.agents)).tolist(), strict=True)
        )
        obs, *_ = env.step(acts)


@pytest.mark.parametrize("name", OPTIONS)
def test_observations_and_state_stay_in_their_spaces(name):
    value = option_value(name)
    if value is None:
        pytest.skip(f"no test value for the new option {name!r}: add one above")
    kw = {"n_agents": 7, "food_per_patch": 2, "max_cycles": 40, name: value}
    try:
        env = foraging_v0.parallel_env(**kw)
    except ValueError as err:
        pytest.skip(f"option {name}={value!r} is refused ({err}): add a test value")
    check_in_spaces(env)


def test_observations_and_state_with_all_options_at_once():
    kw = {}
    for name in OPTIONS:
        value = option_value(name)
        if value is not None and name != "layout":
            try:
                ForagingConfig(**{**kw, name: value})
            except ValueError:
                continue
            kw[name] = value
    check_in_spaces(foraging_v0.parallel_env(**kw), steps=60)
