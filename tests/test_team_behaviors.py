"""The search behaviors (explore, harvest-at, forage-search) and the recruiting team
controller (forage-recruit): their lessons train on small budgets, they run through
runner_for and evaluate, and the recruit converges its team on found food."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import load_library
from hfa_marl.controllers import TeamRunner
from hfa_marl.envs.coach import (
    RECRUIT,
    RECRUIT_COMMANDS,
    RecruitCoach,
)
from hfa_marl.envs.lessons import LESSONS, lesson
from hfa_marl.envs.search import (
    SEARCH,
    Explore,
    ForageSearch,
    search_config,
    train_search,
)
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.groups import Group
from hfa_marl.model import Tree
from hfa_marl.runners import runner_for


@pytest.fixture(scope="module")
def lib():
    base = dict(load_library())
    base.update(train_search(base, 0, episodes={"explore": 3, "harvest-at": 4,
                                                "forage-search": 2,
                                                "forage-recruit": 3}))
    return base


def test_the_search_lessons_are_registered():
    for name in SEARCH:
        assert name in LESSONS
    assert LESSONS["forage-recruit"].needs == ("explore", "harvest-at", "deposit")
    with pytest.raises(Exception, match="harvest-at"):
        lesson("forage-recruit", {"explore": None})


def test_explore_learns_mixed_leaves_and_covers_ground(lib):
    explore = lib["explore"]
    forward = explore.transitions[[s.name for s in explore.states].index("forward")]
    assert isinstance(forward, Tree)
    leaves = np.asarray(forward.to_json()["tree"]["leaves"])
    mixed = [leaf for leaf in leaves if np.count_nonzero(leaf) > 1]
    assert mixed, leaves  # stochastic: some leaf holds more than one next state
    world = ForagingWorld(search_config(10, n_food_patches=0, max_cycles=10**6))
    group = Group(explore, world)
    obs = world.reset(2)
    group.reset(2)
    seen = np.zeros((15, 15), dtype=bool)
    for _ in range(400):
        obs, *_ = world.step(group.act_array(obs))
        cell = np.clip((world.positions // 10).astype(int), 0, 14)
        seen[cell[:, 0], cell[:, 1]] = True
    assert seen.mean() > 0.4  # 10 wanderers visit much of a 150 x 150 arena
    # nobody sticks to a wall
    assert np.all(obs[:, world.column_index["range-ahead"]] > 0.0)


def test_explore_demonstrator_turns_at_walls_and_sometimes_in_the_open():
    demo = Explore(sensor_range=20.0, seed=0)
    assert demo.want({"range-ahead": 2.0}, "forward", False) in (
        "rotate-left", "rotate-right")
    assert demo.want({"range-ahead": 10.0}, "rotate-left", False) == "rotate-left"
    wishes = [demo.want({"range-ahead": 20.0}, "forward", False)
              for _ in range(5000)]
    turns = sum(w != "forward" for w in wishes)
    assert 0 < turns < 100


def test_forage_search_demonstrator():
    demo = ForageSearch(5)
    f = {"food-in-sight": 0.0, "food-stored-in-me": 0.0}
    assert demo.want(f, "start", False) == "explore"
    assert demo.want({**f, "food-in-sight": 1.0}, "explore", False) == "harvest"
    assert demo.want({**f, "food-stored-in-me": 5.0}, "harvest", True) == "deposit"
    assert demo.want({**f, "food-stored-in-me": 2.0}, "deposit", False) == "deposit"
    assert demo.want(f, "deposit", True) == "explore"


def test_forage_search_forages_with_limited_sight(lib):
    world = ForagingWorld(search_config(20, max_cycles=10**6))
    runner = runner_for(lib["forage-search"], world, library=lib)
    assert isinstance(runner, Group)
    obs = world.reset(1)
    runner.reset(1)
    for _ in range(600):
        obs, *_ = world.step(runner.act_array(obs))
    assert world.food_ledger()["deposited"] > 0


def test_the_recruit_coach_rule():
    coach = RecruitCoach(5)
    f = {"team-sees-food": 0.0, "team-mean(food-stored-in-me)": 0.0,
         "team-max(food-stored-in-me)": 0.0}
    assert coach.want(f, "start", False) == "explore"
    assert coach.want({**f, "team-sees-food": 1.0}, "explore", False) == \
        RECRUIT_COMMANDS[1]
    full = {**f, "team-mean(food-stored-in-me)": 4.5,
            "team-max(food-stored-in-me)": 5.0}
    assert coach.want(full, RECRUIT_COMMANDS[1], False) == "deposit"
    assert coach.want({**full, "team-mean(food-stored-in-me)": 1.0}, "deposit",
                      False) == "deposit"
    assert coach.want({**f, "team-sees-food": 1.0}, "deposit", False) == \
        RECRUIT_COMMANDS[1]


def test_forage_recruit_is_a_controller_that_runs_in_teams(lib):
    recruit = lib[RECRUIT]
    assert recruit.atomic_behaviors() >= set(RECRUIT_COMMANDS)
    world = ForagingWorld(search_config(12, max_cycles=10**6))
    runner = runner_for(recruit, world, library=lib, team_size=4)
    assert isinstance(runner, TeamRunner)
    assert runner.team.n_teams == 3
    obs = world.reset(0)
    runner.reset(0)
    for _ in range(300):
        obs, *_ = world.step(runner.act_array(obs))
    assert set(runner.team.command_names()) <= set(RECRUIT_COMMANDS)


def test_the_recruit_converges_its_team_on_found_food(lib):
    """One member stands at a patch; the others, far away and seeing nothing, are
    sent to it."""
    world = ForagingWorld(search_config(5, max_cycles=10**6))
    world.reset(3)
    patch = world.patch_centers[0].astype(float)
    far = [np.clip(patch + off, 5, 145) for off in
           ((50, 0), (-50, 0), (0, 50), (0, -50))]
    world.place(np.arange(5), position=[patch, *far])
    runner = runner_for(lib[RECRUIT], world, library=lib)
    runner.reset(3)
    obs = world.observe()
    start = np.hypot(*(world.positions[1:] - patch).T)
    for _ in range(150):
        obs, *_ = world.step(runner.act_array(obs))
    now = np.hypot(*(world.positions[1:] - patch).T)
    assert runner.team.issued[0, runner.team.actions.index(RECRUIT_COMMANDS[1])] >= 1
    assert np.all((now < 10) | (world.stored[1:] > 0)), (start, now)


def test_evaluate_compares_recruit_and_search_with_team_size(lib):
    from hfa_marl.analysis.evaluate import evaluate

    kw = {**dict(search_config(1).__dict__)}
    env = {k: kw[k] for k in ("arena_size", "sight_range", "n_food_patches",
                              "food_per_patch")}
    recs = evaluate(["forage-search", RECRUIT], n_agents=10, seeds=[0], ticks=150,
                    env_kwargs=env, team_size=5, library=lib, progress=False,
                    max_workers=0)
    by = {r["behavior"]: r for r in recs}
    assert by[RECRUIT]["team_size"] == 5 and by["forage-search"]["team_size"] == 1
    assert all(r["yield"] >= 0 for r in recs)


def test_the_search_curriculum_is_deterministic(lib):
    import json

    base = dict(load_library())
    small = {"explore": 1, "harvest-at": 3, "forage-search": 1, "forage-recruit": 1}
    a = train_search(base, 7, episodes=small)
    b = train_search(base, 7, episodes=small)
    for name in SEARCH:
        assert json.dumps(a[name].to_json()) == json.dumps(b[name].to_json()), name


def test_a_coordinator_sends_a_squad_to_what_another_squad_found(lib):
    """Two squads under one coordinator (share=True): squad 1 sees nothing itself
    but is recruited to the patch a member of squad 0 stands at."""
    from hfa_marl.envs.coach import colony_runner

    world = ForagingWorld(search_config(6, max_cycles=10**6))
    world.reset(4)
    patch = world.patch_centers[0].astype(float)
    away = [np.clip(patch + off, 5, 145) for off in
            ((40, 0), (-40, 0), (0, 40), (0, -40), (30, 30))]
    world.place(np.arange(6), position=[patch, *away])
    runner = colony_runner(lib, world, 3)
    runner.reset(4)
    obs = world.observe()
    for _ in range(120):
        obs, *_ = world.step(runner.act_array(obs))
    squads = runner.team.world
    harvest = squads.actions.index(RECRUIT_COMMANDS[1])
    assert squads.issued[1, harvest] >= 1  # squad 1 (agents 3-5) was recruited
    now = np.hypot(*(world.positions[3:] - patch).T)
    assert np.all((now < 10) | (world.stored[3:] > 0))
