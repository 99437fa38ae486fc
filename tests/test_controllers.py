"""Controller agents: team aggregates, commands, training from a coach, the library
round trip, the worked foraging example, and controllers of controllers."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hfa_marl import (
    GroundingError,
    HFAError,
    Library,
    ValidationError,
    hand_written,
    load_library,
)
from hfa_marl.controllers import (
    DONE_FRACTION,
    STATS,
    Command,
    Team,
    TeamRunner,
    aggregate_name,
    command_name,
    controller_commands,
    parse_command,
    resolve_command,
)
from hfa_marl.envs import ForagingConfig, ForagingWorld
from hfa_marl.envs.coach import COMMANDS, FEATURES, NAME, train_team_controller

MEAN = "team-mean(food-stored-in-me)"
MAX = "team-max(food-stored-in-me)"


@pytest.fixture(scope="module")
def lib() -> Library:
    return load_library()


@pytest.fixture(scope="module")
def controller(lib):
    return train_team_controller(lib, 0, episodes=3, max_ticks=400)


def world_of(n: int, **kw) -> ForagingWorld:
    return ForagingWorld(ForagingConfig(n_agents=n, food_per_patch=100,
                                        max_cycles=10**6, **kw))


def run(runner, world: ForagingWorld, seed: int, ticks: int, record=None) -> list:
    obs = world.reset(seed)
    runner.reset(seed)
    out = []
    actions = np.full(world.n_agents, world.actions.index("idle"))
    for _ in range(ticks):
        if record is not None:
            record(obs)
        actions[runner.indices] = runner.act_array(obs)
        out.append(actions.copy())
        obs, *_ = world.step(actions)
    return out


# -------------------------------------------------------------------- commands


def test_command_names_follow_the_convention(lib):
    assert command_name(lib["harvest"]) == "harvest"
    assert command_name(lib["go-to"], {"A": "station"}) == "go-to__A__station"
    assert parse_command("go-to__A__station") == ("go-to", {"A": "station"})
    actions = ForagingWorld.actions
    c = resolve_command("go-to__A__station", actions, lib)
    assert c.behavior == lib["go-to"] and dict(c.bindings) == {"A": "station"}
    assert resolve_command("harvest", actions, lib).behavior == lib["harvest"]
    assert resolve_command("forward", actions, lib).behavior == "forward"  # atomic
    assert resolve_command(("go-to", {"A": "nearest-food"}), actions, lib).name \
        == "go-to__A__nearest-food"
    with pytest.raises(GroundingError, match="neither an action"):
        resolve_command("dance", actions, lib)
    with pytest.raises(GroundingError, match="not bound"):
        resolve_command("go-to", actions, lib)
    with pytest.raises(ValidationError):
        parse_command("go-to__A")
    with pytest.raises(ValidationError, match="reserved"):
        Command("idle", "idle")
    with pytest.raises(ValidationError, match="no bindings"):
        Command("fwd", "forward", {"A": "station"})


def test_team_is_a_world(lib):
    world = world_of(4)
    team = Team(world, ["harvest", "go-to__A__station", Command("rest", "idle")],
                library=lib)
    assert team.actions == ("harvest", "go-to__A__station", "rest", "idle")
    assert team.n_agents == 1 and len(team.column_kinds) == len(team.columns)
    assert team.columns[0] == DONE_FRACTION
    for name in (MEAN, MAX, "team-fraction(inside-station)",
                 "team-min-distance-to(nearest-food)"):
        assert name in team.columns
    assert not any("angle-to" in c for c in team.columns)  # toroidal: not aggregated
    assert "team-mean(inside-station)" not in team.columns  # categorical: fraction only
    with pytest.raises(HFAError, match="sense"):
        team.command([0])


# ------------------------------------------------------------------ aggregates


def test_aggregates_match_a_direct_computation(lib):
    world = world_of(7)
    teams = [[0, 2, 4], [6, 1, 3, 5]]
    team = Team(world, ["harvest", "deposit"], teams=teams, library=lib)
    obs = world.reset(3)
    world.place(np.arange(7), stored=[0, 5, 2, 0, 5, 1, 0])
    world.place([1, 6], position=world.station)  # two inside the station
    obs = world.observe()
    team.reset_members(3)
    deposit = team.actions.index("deposit")
    for _ in range(4):  # deposit: the empty members raise done after start, done
        team.sense(obs)
        a = np.full(7, world.actions.index("idle"))
        a[team.agents] = team.command([deposit, deposit])
        obs, *_ = world.step(a)
    got = team.sense(obs)
    spec = {aggregate_name(s, c): (s, c) for c in world.columns for s in STATS}
    for t, rows in enumerate(teams):
        r = obs[rows].astype(np.float64)
        stored = r[:, world.column_index["food-stored-in-me"]]
        assert got[t, 0] == pytest.approx(np.mean(stored <= 0))  # deposit done
        # with unlimited sight every member sees the nearest patch with food
        assert got[t, team.column_index["team-sees-food"]] == 1.0
        for j, name in enumerate(team.columns[1:-1], 1):
            stat, col = spec[name]
            v = r[:, world.column_index[col]]
            want = {"mean": v.mean(), "min": v.min(), "max": v.max(),
                    "fraction": np.mean(v > 0)}[stat]
            assert got[t, j] == pytest.approx(want, rel=1e-6), name
    assert got[1, team.column_index["team-fraction(inside-station)"]] > 0


# -------------------------------------------------------------- command switch


def test_a_command_switch_restarts_the_members_in_bulk(lib):
    world = world_of(6)
    team = Team(world, ["harvest", "deposit"], library=lib)
    obs = world.reset(1)
    team.reset_members(1)
    h, d, keep = (team.actions.index(a) for a in ("harvest", "deposit", "idle"))
    idle = world.actions.index("idle")

    def tick(cmd: int) -> np.ndarray:
        nonlocal obs
        team.sense(obs)
        a = team.command([cmd])
        obs, *_ = world.step(a)
        return a

    assert (tick(keep) == idle).all()  # no command yet: members idle
    assert team.command_names() == [None]
    tick(h)
    for _ in range(30):
        tick(keep)  # idle keeps the current command running
    harvest = team.runtime("harvest")
    assert team.command_names() == ["harvest"]
    assert (harvest.ticks == 31).all() and harvest.state[0].any()
    a = tick(d)
    deposit = team.runtime("deposit")
    assert (a == idle).all()  # every member's deposit performs start
    assert (deposit.ticks == 1).all() and not deposit.state[0].any()
    assert not deposit.done[0].any()
    assert team.sense(obs)[0, 0] == 0.0  # done fraction starts cleared
    team.command([d])
    tick(keep)
    tick(h)  # harvest again, after other commands: re-issued, restarted
    assert (harvest.ticks == 1).all() and not harvest.state[0].any()
    assert team.issued.tolist() == [[2, 1]]


# ------------------------------------------------------------------- training


def test_the_controller_trains_from_the_coach(controller, lib):
    assert controller.name == NAME
    assert controller.state_names == ("start", *COMMANDS)
    assert all(not s.is_hfa for s in controller.states)  # commands are atomic
    assert [f.name for f in controller.features] == list(FEATURES)
    assert train_team_controller(lib, 0, episodes=3, max_ticks=400) == controller
    cmds = controller_commands(controller, world_of(2), lib)
    assert [(c.name, c.behavior) for c in cmds] == [
        ("deposit", lib["deposit"]), ("harvest", lib["harvest"])]


def test_the_controller_round_trips_through_a_library_folder(controller, lib, tmp_path):
    others = [h for name, h in lib.items() if name != NAME]  # the shipped one too
    Library([*others, controller]).save(tmp_path)
    loaded = load_library(tmp_path)
    assert loaded[NAME] == controller
    world = world_of(5)
    before = TeamRunner(controller, Team.for_controller(controller, world, lib))
    after = TeamRunner(loaded[NAME], Team.for_controller(loaded[NAME], world, loaded))
    a = run(before, world, 4, 150)
    b = run(after, world, 4, 150)
    assert np.array_equal(np.array(a), np.array(b))


def test_the_reference_runner_agrees_with_the_vectorized_one(controller, lib):
    world = world_of(5)
    vec = TeamRunner(controller, Team.for_controller(controller, world, lib))
    ref = TeamRunner(controller, Team.for_controller(controller, world, lib),
                     vectorized=False)
    assert np.array_equal(np.array(run(vec, world, 2, 150)),
                          np.array(run(ref, world, 2, 150)))


# ---------------------------------------------------------------- the example


def test_the_team_forages_and_is_recalled_together(controller, lib):
    world = world_of(10)
    team = Team.for_controller(controller, world, lib)
    runner = TeamRunner(controller, team)
    log: list[tuple[str | None, float, float, float]] = []

    def record(obs: np.ndarray) -> None:
        stored = obs[:, world.column_index["food-stored-in-me"]]
        inside = obs[:, world.column_index["inside-station"]]
        log.append((team.command_names()[0], stored.mean(), stored.max(),
                    inside.mean()))

    run(runner, world, 5, 500, record)
    assert world.food_ledger()["deposited"] > 0
    deposit = team.actions.index("deposit")
    assert team.issued[0, deposit] >= 2  # recalled, and out again, and recalled
    # recalled when mostly full, out again only when all are empty
    for (was, *_), (now, mean, mx, _) in itertools.pairwise(log):
        if was == "harvest" and now == "deposit":
            assert mean >= 0.7 * world.config.capacity
        if was == "deposit" and now == "harvest":
            assert mx == 0
    # together: the whole team is in the station at once during a recall
    assert max(inside for *_, inside in log) == 1.0


# -------------------------------------------------- controllers of controllers


def test_controllers_of_controllers(controller, lib):
    world = world_of(6)
    squads = Team(world, ["harvest", "deposit"], teams=[[0, 1, 2], [3, 4, 5]],
                  library=lib)
    both = Library([*(h for n, h in lib.items() if n != NAME), controller])
    colony = Team(squads, [NAME, "deposit"], library=both)
    assert colony.commands[0].behavior == controller  # a controller behavior
    assert colony.commands[1].behavior == "deposit"  # the squads' own command
    assert "team-mean-team-mean(food-stored-in-me)" in colony.columns
    assert colony.n_teams == 1 and list(colony.agents) == list(range(6))
    top = hand_written("colony", [("forage", NAME)], [], {"start": "forage"})
    runner = TeamRunner(top, colony)
    run(runner, world, 6, 400)
    assert world.food_ledger()["deposited"] > 0
    # each squad's own controller commanded it: both harvested and deposited
    assert (squads.issued >= 1).all()
    # a command of the colony reaches every squad
    obs = world.observe()
    colony.sense(obs)
    colony.command([colony.actions.index("deposit")])
    assert squads.command_names() == ["deposit", "deposit"]


def test_a_team_is_a_world_that_steps_its_bottom_world(lib):
    """The World protocol: reset, observe and step on the teams' rows, rewards
    summed over each team, the same trajectory as sensing and commanding by hand."""
    from hfa_marl.grounding import World

    world, other = world_of(6), world_of(6)
    teams = [[0, 1, 2], [3, 4, 5]]
    team = Team(world, ["harvest", "deposit"], teams=teams, library=lib)
    ref = Team(other, ["harvest", "deposit"], teams=teams, library=lib)
    assert isinstance(team, World)
    rows = team.reset(4)
    obs = other.reset(4)
    ref.reset_members(4)
    assert np.array_equal(rows, ref.sense(obs))
    h, d = team.actions.index("harvest"), team.actions.index("deposit")
    total = np.zeros(2)
    for k in range(400):
        cmd = [h, d] if k < 200 else [d, h]
        rows, rewards, terms, truncs = team.step(cmd)
        a = np.full(6, other.actions.index("idle"))
        a[ref.agents] = ref.command(cmd)
        obs, r, *_ = other.step(a)
        assert np.array_equal(rows, ref.sense(obs))
        assert np.allclose(rewards, [r[m].sum() for m in teams])
        total += rewards
    assert total.sum() > 0 and total.sum() == world.food_ledger()["deposited"]
    assert rows.shape == (2, len(team.columns)) and terms.shape == truncs.shape == (2,)
    assert np.array_equal(team.observe(), rows)
    assert world.food_ledger() == other.food_ledger()
