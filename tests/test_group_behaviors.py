"""The group in the loop, end to end: the episode loop moves the other agents
(Situation.others), the shipped group behaviors (disperse, aggregate,
forage-crowd) are trained so, and their metrics."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import TrainingSession, load_library
from hfa_marl.envs.episodes import Demonstration, Situation, demonstrate
from hfa_marl.envs.scripted import Harvest
from hfa_marl.envs.world import ForagingWorld


@pytest.fixture(scope="module")
def lib():
    return load_library()


def harvest_session(lib) -> TrainingSession:
    return TrainingSession("h", [("go-to", {"A": "nearest-food"}), "load-food"],
                           ["food-below-me", "food-stored-in-me"], library=lib)


def test_without_others_the_other_agents_idle(lib):
    world = ForagingWorld(n_agents=5)
    demo = Demonstration(harvest_session(lib), Situation(world, 2, max_ticks=40),
                         Harvest(capacity=5))
    start = world.positions.copy()
    while demo.tick():
        pass
    assert np.array_equal(world.positions[1:], start[1:])
    assert not np.array_equal(world.positions[0], start[0])


def test_a_situation_with_others_moves_them_as_the_session_says(lib):
    """The episode loop steps the world with session.act on the whole observation:
    the same actions as driving the session by hand with others="mirror"."""
    w1, w2 = ForagingWorld(n_agents=6), ForagingWorld(n_agents=6)
    s1, s2 = harvest_session(lib), harvest_session(lib)
    sit = Situation(w1, 4, max_ticks=60, stop_on_done=False, others="mirror")
    demo = Demonstration(s1, sit, Harvest(capacity=5), agent=2)
    assert s1.others == "mirror"
    by_hand = Harvest(capacity=5)
    by_hand.reset()
    obs = w2.reset(4)
    s2.start(w2, 2, others="mirror")
    start = w1.positions.copy()
    while not demo.over:
        demo.tick()
        named = dict(zip(w2.columns, obs[2].tolist(), strict=True))

        def choice(done, named=named):
            return by_hand.choose(named, s2.current, done, upcoming=s2.upcoming)

        obs, *_ = w2.step(s2.act(obs, choice))
        assert np.array_equal(w1.positions, w2.positions)
    assert demo.ticks == 60
    s2.end_episode()
    moved = np.linalg.norm(w1.positions - start, axis=1) > 1
    assert moved.sum() >= 4  # the others went for food too
    assert [(e.state, e.next, e.features) for e in s1.examples] == \
        [(e.state, e.next, e.features) for e in s2.examples]


def test_demonstrate_with_a_behavior_as_the_others_and_switch(lib):
    world = ForagingWorld(n_agents=4)
    s = harvest_session(lib)
    sit = Situation(world, 1, max_ticks=30, stop_on_done=False,
                    others=("go-to", {"A": "station"}))
    assert demonstrate(s, sit, Harvest(capacity=5)) == 30
    assert s.others == "go-to"
    demo = Demonstration(s, Situation(world, 1, max_ticks=30), Harvest(capacity=5))
    demo.tick()
    assert s.others is None
    demo.switch(3, others="mirror")  # the world goes on, agent 3 demonstrated
    assert demo.agent == 3 and s.agent == 3 and s.others == "mirror"
    before = world.positions.copy()
    for _ in range(10):
        demo.tick()
    assert demo.ticks == 11
    assert (np.linalg.norm(world.positions - before, axis=1) > 0.5).sum() >= 3
    with pytest.raises(ValueError, match="not an agent"):
        demo.switch(7)


# ------------------------------------------------------------ the group behaviors


@pytest.fixture(scope="module")
def group_lib(lib):
    from hfa_marl.envs.lessons import train_group

    return train_group(lib, 0)


def _run(hfa_or_policy, world, ticks, seed, setup=None):
    from hfa_marl import Group

    obs = world.reset(seed)
    if setup is not None:
        setup(world)
        obs = world.observe()
    if hasattr(hfa_or_policy, "states"):
        g = Group(hfa_or_policy, world)
        g.reset(seed)
        act = g.act_array
    else:
        hfa_or_policy.reset(world.n_agents)
        act = hfa_or_policy.act
    for _ in range(ticks):
        obs, *_ = world.step(act(obs))
    return world.observe()


class Idle:
    def __init__(self, idle):
        self.idle = idle

    def reset(self, n):
        pass

    def act(self, obs):
        return np.full(len(obs), self.idle)


def test_the_group_behaviors_are_trained_and_say_what_they_need(group_lib):
    from hfa_marl.envs.lessons import GROUP, LESSONS

    assert set(GROUP) <= set(LESSONS)
    assert {"disperse", "aggregate", "go-to-crowd", "harvest-crowd",
            "deposit-crowd", "forage-crowd"} <= set(group_lib)
    for name in group_lib:
        assert "sense_agents=True" in group_lib[name].description, name
    forage = group_lib["forage-crowd"]
    harvest = next(s.behavior for s in forage.states if s.name == "harvest")
    go = next(s.behavior for s in harvest.states if s.name == "go-to")
    assert harvest.name == "harvest-crowd" and go.name == "go-to-crowd"


@pytest.mark.parametrize("n", [10, 60])
def test_disperse_spreads_a_cluster_like_the_hand_coded_rule(group_lib, n):
    from hfa_marl.envs.lessons import cluster, group_world
    from hfa_marl.envs.scripted import SPACING, GroupPolicy

    def spread(policy, seed):
        w = group_world(n)
        obs = _run(policy, w, 200, seed,
                   lambda w: cluster(w, np.random.default_rng([seed, 2])))
        d = obs[:, w.column_index["distance-to(nearest-agent)"]]
        return float(np.mean(np.minimum(d, SPACING)) / SPACING)

    w = group_world(1)
    hand = np.mean([spread(GroupPolicy("disperse", w.columns, w.actions), s)
                    for s in (5, 6)])
    learned = np.mean([spread(group_lib["disperse"], s) for s in (5, 6)])
    start = spread(Idle(w.actions.index("idle")), 5)
    assert start < 0.5 < hand
    assert learned >= 0.9 * hand


def test_aggregate_gathers_without_piling_up(group_lib):
    from hfa_marl.envs.lessons import group_world
    from hfa_marl.envs.scripted import GroupPolicy

    def grouped(policy, seed):
        w = group_world(80, density=0.005)
        obs = _run(policy, w, 200, seed)
        c = w.column_index
        near, d = obs[:, c["agents-near-me"]], obs[:, c["distance-to(nearest-agent)"]]
        return float(np.mean((near >= 1) & (d >= 1.0)))

    w = group_world(1)
    hand = np.mean([grouped(GroupPolicy("aggregate", w.columns, w.actions), s)
                    for s in (5, 6)])
    learned = np.mean([grouped(group_lib["aggregate"], s) for s in (5, 6)])
    assert hand > 0.9 and learned >= 0.9 * hand


@pytest.mark.slow
def test_the_crowd_forager_out_yields_forage_among_bodies(lib, group_lib):
    from hfa_marl.envs.lessons import crowd_config

    def yield_of(hfa, seed):
        w = ForagingWorld(crowd_config(500, food_per_patch=1000))
        _run(hfa, w, 600, seed)
        return w.food_ledger()["deposited"]

    crowd = sum(yield_of(group_lib["forage-crowd"], s) for s in (3, 4))
    plain = sum(yield_of(lib["forage"], s) for s in (3, 4))
    assert crowd > 2 * plain + 50


def test_group_lessons_demonstrate_beside_idle_agents_or_alone(lib):
    from hfa_marl.envs.lessons import lesson

    rng = np.random.default_rng(0)
    idle = lesson("disperse", others=None)
    assert all(s.others is None and s.world.n_agents > 1
               for s in idle.situations(rng, 3))
    alone = lesson("aggregate", n_agents=(1,))
    assert all(s.world.n_agents == 1 and s.others is None
               for s in alone.situations(rng, 2))
    grouped = lesson("go-to-crowd")
    assert grouped.retrain and not idle.retrain
    assert {s.others for s in grouped.situations(rng, 2)} == {"learned"}
    grouped.teach(rng, 1)
    assert grouped.session.others == "learned" and grouped.session.examples
