"""Team targets: what a team builds from what its members see (team-food), through
the world's spatial protocol; members read it from their own positions; targets
compose through a coordinator that shares its own."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hfa_marl import GroundingError, ValidationError, load_library
from hfa_marl.controllers import Command, Team, TeamRunner
from hfa_marl.envs import ForagingWorld, Layout
from hfa_marl.grounding import Spatial


@pytest.fixture(scope="module")
def lib():
    return load_library()


def sighted(n: int = 6, sight: float = 20.0, **kw) -> ForagingWorld:
    layout = Layout(station=(50.0, 50.0),
                    patches=((10.0, 10.0, 50), (90.0, 90.0, 50), (90.0, 10.0, 50)))
    return ForagingWorld(n_agents=n, sight_range=sight, layout=layout,
                         max_cycles=10**6, **kw)


def brute_team_food(world: ForagingWorld, members: list[int]):
    """The patch with food nearest to the members' centroid among those any member
    sees (within sight), or None."""
    pos = world.positions.astype(np.float64)
    centroid = pos[members].mean(axis=0)
    seen = []
    for m in members:
        d = [math.dist(pos[m], c) if a > 0 else math.inf
             for c, a in zip(world.patch_centers, world.patch_amounts, strict=True)]
        k = int(np.argmin(d))
        if d[k] <= world.config.sight_range:
            seen.append(tuple(world.patch_centers[k]))
    if not seen:
        return None
    return min(seen, key=lambda c: math.dist(c, centroid))


def test_the_foraging_world_offers_the_spatial_protocol():
    world = sighted()
    world.reset(0)
    assert isinstance(world, Spatial)
    world.place([0, 1], position=[(12.0, 12.0), (50.0, 50.0)])
    world.observe()
    xy, ok = world.target_positions("nearest-food")
    assert ok.tolist()[:2] == [True, False]  # agent 1 sees no patch within 20
    assert np.allclose(xy[0], (10.0, 10.0))
    d, a = world.relative(np.array([[10.0, 10.0]] * 6), np.array([True] * 6))
    obs = world.observe()
    col = world.column_index
    assert np.isclose(d[0], obs[0, col["distance-to(nearest-food)"]])
    assert np.isclose(a[0], obs[0, col["angle-to(nearest-food)"]])
    d, a = world.relative(xy, ok)
    assert d[1] == world.no_food_distance and a[1] == 0.0
    with pytest.raises(ValueError, match="target"):
        world.target_positions("nowhere")


def test_team_food_is_what_any_member_sees_nearest_the_centroid(lib):
    world = sighted(6)
    team = Team(world, ["harvest", "go-to__A__team-food"], teams=[[0, 1, 2],
                [3, 4, 5]], library=lib)
    assert team.targets == {"team-food": "nearest-food"}
    assert "team-sees-food" in team.columns
    assert team.view_columns[-3:] == ("distance-to(team-food)",
                                      "angle-to(team-food)", "team-sees-food")
    rng = np.random.default_rng(1)
    for trial in range(20):
        world.reset(trial)
        world.place(np.arange(6), position=rng.uniform(0, 100, (6, 2)))
        obs = world.observe()
        team.reset_members(trial)
        rows = team.sense(obs)
        member_rows = team._rows
        for t, members in enumerate([[0, 1, 2], [3, 4, 5]]):
            want = brute_team_food(world, members)
            sees = rows[t, team.columns.index("team-sees-food")]
            assert sees == (want is not None), trial
            for i, m in enumerate(members):
                r = member_rows[3 * t + i]
                if want is None:
                    assert r[-3] == world.no_food_distance and r[-2] == 0.0
                    assert r[-1] == 0.0
                else:  # from the member's own position
                    assert math.isclose(r[-3], math.dist(world.positions[m], want),
                                        rel_tol=1e-5)
                    assert r[-1] == 1.0


def test_a_team_recruits_its_members_to_what_one_member_found(lib):
    world = sighted(4, sight=15.0)
    world.reset(0)
    team = Team(world, ["go-to__A__team-food"], library=lib)
    world.place(np.arange(4), position=[(14.0, 14.0), (40.0, 60.0), (60.0, 40.0),
                                        (50.0, 80.0)])
    cmd = team.actions.index("go-to__A__team-food")
    team.reset_members(0)
    obs = world.observe()
    start = np.hypot(*(world.positions[1:] - (10.0, 10.0)).T)
    idle = world.actions.index("idle")
    for _ in range(120):
        team.sense(obs)
        a = np.full(4, idle)
        a[team.agents] = team.command([cmd])
        obs, *_ = world.step(a)
    now = np.hypot(*(world.positions[1:] - (10.0, 10.0)).T)
    assert np.all(now < start - 30)  # none of them saw it; all went


def test_a_coordinator_shares_its_targets_with_its_squads(lib):
    world = sighted(6, sight=15.0)
    world.reset(0)
    squads = Team(world, ["go-to__A__team-food", "harvest"], teams=[[0, 1, 2],
                  [3, 4, 5]], library=lib)
    # the colony's command is the squads' own command "go-to__A__team-food"
    colony = Team(squads, [Command("gather", "go-to__A__team-food")], share=True,
                  library=lib)
    world.place(np.arange(6), position=[(12.0, 12.0), (40.0, 50.0), (45.0, 55.0),
                                        (60.0, 60.0), (65.0, 55.0), (55.0, 65.0)])
    obs = world.observe()
    squads.reset_members(0)
    colony.reset_members(0)
    rows = colony.sense(obs)
    assert rows[0, colony.columns.index("team-sees-food")] == 1.0
    # squad 1 sees nothing itself, but takes its coordinator's team-food
    assert squads._rows[3:, -1].tolist() == [1.0, 1.0, 1.0]
    assert np.allclose(squads._rows[3:, -3],
                       np.hypot(*(world.positions[3:] - (10.0, 10.0)).T), rtol=1e-5)
    alone = Team(world, ["go-to__A__team-food"], teams=[[0, 1, 2], [3, 4, 5]],
                 library=lib)
    alone.sense(obs)
    assert alone._rows[3:, -1].tolist() == [0.0, 0.0, 0.0]


def test_worlds_without_the_protocol_offer_no_team_targets(world, lib):
    world.n_agents = 3
    team = Team(world, ["forward"], library=lib)
    assert team.targets == {} and "team-sees-food" not in team.columns
    with pytest.raises(GroundingError, match="Spatial"):
        Team(world, ["forward"], targets={"team-food": "nearest-food"})
    with pytest.raises(ValidationError, match="Team"):
        Team(world, ["forward"], share=True)


def test_a_controller_runs_on_team_targets_end_to_end(lib):
    from hfa_marl import hand_written

    world = sighted(10, sight=15.0)
    ctrl = hand_written("recruit", [("go", "go-to__A__team-food")], [],
                        {"start": "go"})
    runner = TeamRunner(ctrl, Team.for_controller(ctrl, world, lib,
                                                  teams=[range(5), range(5, 10)]))
    obs = world.reset(3)
    runner.reset(3)
    for _ in range(50):
        obs, *_ = world.step(runner.act_array(obs))
    assert runner.team.command_names() == ["go-to__A__team-food"] * 2


def test_arena_worlds_give_each_agent_its_own_arenas_targets():
    """An ArenaWorld's targets are, row for row, those of one world per arena (the
    base class's tables hold one layout only); the indexed form's arrays are
    read-only views of the world's state."""
    from hfa_marl.envs import ForagingWorld
    from hfa_marl.envs.arenas import ArenaWorld
    from hfa_marl.envs.config import ForagingConfig

    for sight in (float("inf"), 15.0):
        cfg = ForagingConfig(n_agents=6, n_waypoints=2, sight_range=sight)
        seeds = [3, 8, 21]
        arenas = ArenaWorld(cfg, n_arenas=3)
        arenas.reset(seeds=seeds)
        act = np.random.default_rng(0).integers(0, 6, size=(30, 18))
        singles = [ForagingWorld(cfg) for _ in seeds]
        for w, s in zip(singles, seeds, strict=True):
            w.reset(s)
        for t in range(30):
            arenas.step(act[t])
            for k, w in enumerate(singles):
                w.step(act[t, 6 * k : 6 * k + 6])
        for target in ("station", "nearest-food", *arenas.waypoint_names):
            pos, ok = arenas.target_positions(target)
            for k, w in enumerate(singles):
                want_pos, want_ok = w.target_positions(target)
                np.testing.assert_array_equal(ok[6 * k : 6 * k + 6], want_ok)
                np.testing.assert_array_equal(pos[6 * k : 6 * k + 6], want_pos)
    world = ForagingWorld(n_agents=5)
    world.reset(0)
    for a in world.target_positions("nearest-food", indexed=True):
        assert not a.flags.writeable
