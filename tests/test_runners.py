"""The one factory that runs a behavior or a controller: dispatch by definition,
errors that name the real cause, teams of a given size."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import (
    GroundingError,
    Group,
    HFAError,
    TeamRunner,
    ValidationError,
    hand_written,
    load_library,
)
from hfa_marl.envs import ForagingWorld
from hfa_marl.runners import commands_of, is_controller, runner_for, team_rows


@pytest.fixture(scope="module")
def lib():
    return load_library()


def test_a_behavior_gets_a_group_and_a_controller_a_team_runner(lib):
    world = ForagingWorld(n_agents=7)
    assert isinstance(runner_for("forage", world, library=lib), Group)
    assert commands_of(lib["forage"], world) == []
    r = runner_for("forage-team", world, library=lib, team_size=3)
    assert isinstance(r, TeamRunner)
    assert commands_of(lib["forage-team"], world) == ["deposit", "harvest"]
    assert [list(t) for t in team_rows(7, 3)] == [[0, 1, 2], [3, 4, 5], [6]]
    assert r.team.sizes.tolist() == [3, 3, 1]
    assert sorted(r.indices.tolist()) == list(range(7))
    obs = world.reset(0)
    r.reset(0)
    actions = r.act_array(obs)
    assert actions.shape == (7,)
    # a plain behavior ignores team_size
    assert isinstance(runner_for("forage", world, library=lib, team_size=3), Group)


def test_a_typo_in_a_binding_names_the_binding_not_team_columns(lib):
    """The old factory tried a Group, caught the grounding error and retried as a
    team, so this was reported against 38 team-mean columns."""
    world = ForagingWorld(n_agents=2)
    with pytest.raises(GroundingError) as err:
        runner_for("go-to", world, bind={"A": "nowhere"}, library=lib)
    text = str(err.value)
    assert "distance-to(nowhere)" in text and "team-mean" not in text


def test_unknown_performed_names_are_named(lib):
    world = ForagingWorld(n_agents=2)
    odd = hand_written("odd", [("fly", "fly"), ("h", "harvest")], [],
                       {"start": "fly"})
    with pytest.raises(GroundingError, match=r"performs \['fly'\]"):
        is_controller(odd, world, lib)
    with pytest.raises(ValidationError, match="team_size must be"):
        team_rows(4, 0)


def test_evaluate_runs_a_controller_as_the_cli_does(lib):
    from hfa_marl.analysis import evaluate

    recs = evaluate(["forage-team", "forage"], n_agents=6, seeds=[0], ticks=150,
                    max_workers=0, progress=False, library=lib)
    assert [r["behavior"] for r in recs] == ["forage-team", "forage"]
    world = ForagingWorld(n_agents=6, max_cycles=150)
    runner = runner_for("forage-team", world, library=lib)
    obs = world.reset(0)
    runner.reset(0)
    for _ in range(150):
        a = np.full(6, world.actions.index("idle"))
        a[runner.indices] = runner.act_array(obs)
        obs, *_ = world.step(a)
    assert recs[0]["yield"] == world.food_ledger()["deposited"]


def test_a_controller_runs_through_pettingzoo_dicts_like_a_group(lib):
    """Everywhere a behavior goes, a controller goes: the same yield through the
    env's dicts as on its batched core."""
    from hfa_marl.envs import foraging_v0

    env = foraging_v0.parallel_env(n_agents=12, max_cycles=200)
    r = runner_for("forage-team", env, library=lib, team_size=5)
    assert isinstance(r, TeamRunner) and r.agent_ids == env.possible_agents
    obs, _ = env.reset(seed=2)
    r.reset(2)
    total = 0.0
    while env.agents:
        actions = r.act(obs)
        assert list(actions) == env.agents
        obs, rewards, *_ = env.step(actions)
        total += sum(rewards.values())
    world = ForagingWorld(n_agents=12, max_cycles=200)
    core = runner_for("forage-team", world, library=lib, team_size=5)
    o = world.reset(2)
    core.reset(2)
    for _ in range(200):
        o, *_ = world.step(core.act_array(o))
    assert total == world.food_ledger()["deposited"] > 0
    with pytest.raises(HFAError, match="every agent"):
        r.act({"agent_0": o[0]})
