"""A scripted coach for team controllers in the foraging world, and the session that
trains the shipped ``forage-team`` controller with it.

The coach stands in for a person steering a whole team (see
:mod:`hfa_marl.controllers`): it reads the team's aggregate columns and presses
``harvest`` or ``deposit``, the team's commands, exactly as the behavior
demonstrators of :mod:`hfa_marl.envs.demonstrators` press a single agent's keys::

    lib = load_library()
    controller = train_team_controller(lib)          # an ordinary HFA
    team = Team.for_controller(controller, world, lib)
    runner = TeamRunner(controller, team)
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from hfa_marl.controllers import Team
from hfa_marl.demonstrators import Demonstrator, ScriptedDemonstrator
from hfa_marl.envs.config import ForagingConfig
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.model import HFA
from hfa_marl.training import TrainingSession

#: The controller's name in the library.
NAME = "forage-team"
#: The commands it gives (library behaviors of the foraging world, by name).
COMMANDS = ("harvest", "deposit")
#: The aggregates it selects: the coach's rule reads exactly these.
FEATURES = ("team-mean(food-stored-in-me)", "team-max(food-stored-in-me)")


class TeamCoach(ScriptedDemonstrator):
    """Harvest; recall the whole team to deposit when it is mostly full (mean stored
    food >= ``full`` x capacity, or, if ``done_fraction`` is given, that fraction of
    members has raised harvest's done); send it out again once all are empty (the
    maximum stored is 0).

    ``done_fraction`` is off by default: the shipped harvest raises done at once when
    it starts partly loaded, so the fraction would trigger recalls the mean cannot
    explain, and the controller (which selects only the mean and the maximum) could
    not learn them.
    """

    choices = COMMANDS

    def __init__(self, capacity: int, *, full: float = 0.8,
                 done_fraction: float | None = None, **kw: object):
        super().__init__(**kw)  # type: ignore[arg-type]
        self.capacity, self.full, self.done_fraction = capacity, full, done_fraction

    def mostly_full(self, f: Mapping[str, float]) -> bool:
        if f["team-mean(food-stored-in-me)"] >= self.full * self.capacity:
            return True
        return self.done_fraction is not None and \
            f["team-done-fraction"] >= self.done_fraction

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        if current == "deposit":
            return "harvest" if f["team-max(food-stored-in-me)"] <= 0 else "deposit"
        return "deposit" if self.mostly_full(f) else "harvest"


def run_team_episode(
    session: TrainingSession,
    world: ForagingWorld,
    team: Team,
    coach: Demonstrator,
    *,
    seed: int,
    setup: Callable[[ForagingWorld], None] | None = None,
    max_ticks: int = 600,
    team_index: int = 0,
) -> int:
    """One demonstrated episode of the controller of team ``team_index``: each tick
    the team is observed, the session performs the controller's current command
    (the coach's choice is its transition), and the members act; other teams and
    agents idle. Returns the ticks run."""
    obs = world.reset(seed)
    if setup is not None:
        setup(world)
        obs = world.observe()
    team.reset(seed)
    coach.reset()
    session.start(team, team_index)
    idle_member = world.actions.index("idle")
    actions = np.full(world.n_agents, idle_member, dtype=np.int64)
    commands = np.full(team.n_teams, team.idle, dtype=np.int64)
    ticks = 0
    while ticks < max_ticks:
        ticks += 1
        rows = team.observe(obs)
        row = rows[team_index]
        named = dict(zip(team.columns, row.tolist(), strict=True))
        current = session.current

        def choice(done: bool, named=named, current=current) -> str | None:
            return coach.choose(named, current, done)

        commands[team_index] = session.act(row, choice)
        actions[team.agents] = team.step(commands)
        obs, _, term, trunc = world.step(actions)
        if term.any() or trunc.any():
            break
    session.end_episode()
    return ticks


def _loads(rng: np.random.Generator, n: int, capacity: int, lo: float,
           hi: float) -> np.ndarray:
    """Stored food of ``n`` members with a team mean in [lo, hi) x capacity."""
    for _ in range(10_000):
        stored = rng.binomial(capacity, rng.uniform(lo, min(hi, 1.0)), size=n)
        if lo * capacity <= stored.mean() < hi * capacity:
            return stored
    raise ValueError(f"cannot draw loads with a mean in [{lo}, {hi}) x {capacity}")


def train_team_session(
    library: Mapping[str, HFA], seed: int = 0, *, episodes: int = 6,
    n_agents: int = 10, error_rate: float = 0.0, config: ForagingConfig | None = None,
    log_dir: str | Path | None = None, max_ticks: int = 600, full: float = 0.8,
) -> TrainingSession:
    """Demonstrate ``forage-team`` on a team of ``n_agents`` foragers running the
    library's harvest and deposit. Corner cases rotate through the episodes, as a
    person would set them up: the team starts empty; partly loaded but not yet
    mostly full (so that "keep harvesting" is shown close to the recall point); and
    mostly full (recalled at once). Without the second case the learned recall
    point would sit anywhere between empty and mostly full."""
    base = config or ForagingConfig(food_per_patch=100)
    cfg = dataclasses.replace(base, n_agents=n_agents, layout=None,
                              max_cycles=max(base.max_cycles, max_ticks + 1))
    rng = np.random.default_rng([seed, 5])
    session = TrainingSession(
        NAME, list(COMMANDS), list(FEATURES),
        description=("Team controller: harvest; recall everyone to deposit when the "
                     "team is mostly full; out again when all are empty."),
        log=None if log_dir is None else Path(log_dir) / f"{NAME}.jsonl",
    )
    coach = TeamCoach(cfg.capacity, full=full, error_rate=error_rate,
                      seed=int(rng.integers(2**31)))
    world = ForagingWorld(cfg)
    team = Team(world, COMMANDS, library=library)
    seeds = rng.integers(0, 2**31 - 1, size=episodes).tolist()
    for k, s in enumerate(seeds):
        case = k % 3
        setup = None
        if case:
            lo, hi = (0.9 * full, full) if case == 1 else (full, 1.0 + 1e-9)
            stored = _loads(np.random.default_rng([s, case]), n_agents, cfg.capacity,
                            lo, hi)

            def setup(w: ForagingWorld, stored=stored) -> None:
                w.place(np.arange(w.n_agents), stored=stored)

        run_team_episode(session, world, team, coach, seed=int(s), setup=setup,
                         max_ticks=max_ticks)
    return session


def train_team_controller(library: Mapping[str, HFA], seed: int = 0,
                          **kwargs: object) -> HFA:
    """The trained ``forage-team`` controller (see :func:`train_team_session`); its
    states are its commands, atomic, so it saves to the library as any behavior."""
    return train_team_session(library, seed, **kwargs).train()  # type: ignore[arg-type]
