"""Training with the group in the loop: the other agents mirror the demonstrated one,
run what was learned, or run a given behavior; the log keeps the mode."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import (
    GroundingError,
    Runner,
    TrainingSession,
    ValidationError,
    load_library,
)
from hfa_marl.envs import foraging_v0
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.runtime import Node


@pytest.fixture(scope="module")
def lib():
    return load_library()


def harvest_session(lib, **kw) -> TrainingSession:
    return TrainingSession("h", [("go-to", {"A": "nearest-food"}), "load-food"],
                           ["food-below-me", "food-stored-in-me"], library=lib, **kw)


def test_mirror_puts_every_other_agent_in_the_demonstrated_state(lib):
    """Each other agent performs the demonstrated agent's top state from its own
    observation; its child (go-to) takes its own transitions, per agent, exactly as
    a reference runtime forced into the same states would."""
    s = harvest_session(lib)
    world = ForagingWorld(n_agents=6)
    obs = world.reset(3)
    s.start(world, 2, others="mirror")
    assert s.others == "mirror"
    # reference: one Runner per other agent whose root follows the demonstrator
    refs = [Runner(s._runner.root.hfa, world) for _ in range(5)]
    for r, k in zip(refs, s._others.runtime.keys, strict=True):
        r.reset(int(k))
    rows = [0, 1, 3, 4, 5]
    presses = {0: "go-to", 40: "load-food", 45: "go-to"}
    for t in range(80):
        acts = s.act(obs, presses.get(t))
        top = s._runner.root.state

        def follow(node: Node, row, done, top=top) -> int:
            return top

        want = [r.step(obs[i], follow) for r, i in zip(refs, rows, strict=True)]
        assert acts[rows].tolist() == want, t
        assert acts.shape == (6,)
        obs, *_ = world.step(acts)
    assert s.current in ("go-to", "load-food")
    assert len({tuple(r.path()) for r in refs}) > 1  # children decide per agent


def test_learned_mirrors_until_trained_then_runs_the_latest_hfa(lib):
    s = harvest_session(lib)
    world = ForagingWorld(n_agents=4)
    obs = world.reset(0)
    s.start(world, 0, others="learned")
    for t in range(30):
        obs, *_ = world.step(s.act(obs, "go-to" if t == 0 else None))
    assert not s._others.learning
    s.act(obs, "load-food")
    hfa = s.train()  # the others pick it up at once, mid-episode
    assert s._others.learning
    root = s._others.runtime.root
    assert type(root.trans[0]).__name__ == "ConstantStep"
    assert root.trans[0].to == root.hfa.state_index(hfa.transitions[0].to)
    for _ in range(10):
        obs, *_ = world.step(s.act(obs, None))
    # a new episode in the same mode starts with the latest HFA
    s.start(world, 1)
    assert s.others == "learned" and s._others.learning


def test_dicts_in_dicts_out_and_a_given_behavior(lib):
    env = foraging_v0.parallel_env(n_agents=5)
    obs, _ = env.reset(seed=1)
    s = harvest_session(lib)
    s.start(env, "agent_3", others=("go-to", {"A": "station"}))
    assert s.others == "go-to"
    col = env.unwrapped.columns.index("distance-to(station)")
    before = np.array([obs[a][col] for a in env.agents])
    acts = s.act(obs, "go-to")
    assert isinstance(acts, dict) and list(acts) == env.agents
    for _ in range(150):
        obs, *_ = env.step(s.act(obs, None))
    after = np.array([obs[a][col] for a in env.agents])
    # the others went to the station (go-to stops within 2 of it)
    others = [0, 1, 2, 4]
    assert np.all((after[others] < 2.5) | (after[others] < before[others] - 100))
    with pytest.raises(GroundingError, match="not an agent"):
        s.start(env, "agent_9", others="mirror")
    with pytest.raises(ValidationError, match="others must be"):
        s.start(env, 0, others=3.5)


def test_examples_come_from_the_demonstrated_agent_only(lib):
    s = harvest_session(lib)
    alone = harvest_session(lib)
    w1, w2 = ForagingWorld(n_agents=8), ForagingWorld(n_agents=8)
    o1, o2 = w1.reset(5), w2.reset(5)
    s.start(w1, 0, others="mirror")
    alone.start(w2, 0)
    idle = w2.actions.index("idle")
    for t in range(25):
        press = "go-to" if t == 0 else None
        o1, *_ = w1.step(s.act(o1, press))
        a = np.full(8, idle)
        a[0] = alone.act(o2[0], press)
        o2, *_ = w2.step(a)
    # points: the others never block, so the demonstrated agent's examples agree
    assert [(e.state, e.next, e.features) for e in s.examples] == \
        [(e.state, e.next, e.features) for e in alone.examples]


def test_the_log_keeps_the_mode_of_every_episode(lib, tmp_path):
    log = tmp_path / "h.jsonl"
    s = harvest_session(lib, log=log)
    world = ForagingWorld(n_agents=3)
    obs = world.reset(0)
    s.start(world, 0, others="mirror")
    s.act(obs, "go-to")
    s.start(world, 0, others=("go-to", {"A": "station"}))
    s.close()
    again = TrainingSession.resume(log, library=lib)
    assert again.others == "go-to"
    again.start(world, 1)  # the restored mode: dicts/arrays of every agent
    assert again.act(world.reset(0), None).shape == (3,)
