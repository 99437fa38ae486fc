"""A scripted coach for team controllers in the foraging world, and the session that
trains the shipped ``forage-team`` controller with it.

The coach stands in for a person steering a whole team (see
:mod:`hfa_marl.controllers`): it reads the team's aggregate columns and presses
``harvest`` or ``deposit``, the team's commands, exactly as the behavior
demonstrators of :mod:`hfa_marl.envs.scripted` press a single agent's keys. The
team is a world (:class:`~hfa_marl.controllers.Team`: one row per team, its
aggregates as columns, its commands as actions), so the coach demonstrates through
the same episode loop (:mod:`hfa_marl.envs.episodes`) and the same kind of
:class:`~hfa_marl.envs.lessons.Lesson` as every behavior::

    lib = load_library()
    controller = train_team_controller(lib)          # an ordinary HFA
    runner = runner_for(controller, world, library=lib)   # a TeamRunner
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path

import numpy as np

from hfa_marl.controllers import Team, TeamRunner
from hfa_marl.demonstrators import ScriptedDemonstrator
from hfa_marl.envs.config import ForagingConfig
from hfa_marl.envs.episodes import Situation
from hfa_marl.envs.lessons import Lesson
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.model import HFA
from hfa_marl.training import TrainingSession

__all__ = [
    "COMMANDS",
    "FEATURES",
    "NAME",
    "RECRUIT",
    "RECRUIT_COMMANDS",
    "RECRUIT_FEATURES",
    "RecruitCoach",
    "TeamCoach",
    "colony_runner",
    "coordinator",
    "forage_recruit_lesson",
    "forage_team_lesson",
    "train_team_controller",
    "train_team_session",
]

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

    def __init__(
        self,
        capacity: int,
        *,
        full: float = 0.8,
        done_fraction: float | None = None,
        **kw: object,
    ):
        super().__init__(**kw)  # type: ignore[arg-type]
        self.capacity, self.full, self.done_fraction = capacity, full, done_fraction

    def mostly_full(self, f: Mapping[str, float]) -> bool:
        if f["team-mean(food-stored-in-me)"] >= self.full * self.capacity:
            return True
        return (
            self.done_fraction is not None
            and f["team-done-fraction"] >= self.done_fraction
        )

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        if current == "deposit":
            return "harvest" if f["team-max(food-stored-in-me)"] <= 0 else "deposit"
        return "deposit" if self.mostly_full(f) else "harvest"


def _loads(
    rng: np.random.Generator, n: int, capacity: int, lo: float, hi: float
) -> np.ndarray:
    """Stored food of ``n`` members with a team mean in [lo, hi) x capacity."""
    for _ in range(10_000):
        stored = rng.binomial(capacity, rng.uniform(lo, min(hi, 1.0)), size=n)
        if lo * capacity <= stored.mean() < hi * capacity:
            return stored
    raise ValueError(f"cannot draw loads with a mean in [{lo}, {hi}) x {capacity}")


def _team_holding(stored: np.ndarray) -> Callable[[Team], None]:
    """A situation's setup on a team world: the members start with ``stored``."""

    def setup(t: Team) -> None:
        w = t.bottom
        w.place(np.arange(w.n_agents), stored=stored)

    return setup


def forage_team_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    n_agents: int = 10,
    max_ticks: int = 600,
    full: float = 0.8,
) -> Lesson:
    """``forage-team`` on one team of ``n_agents`` foragers running the library's
    harvest and deposit (``seed``: the coach's). Corner cases rotate through the
    situations, as a person would set them up: the team starts empty; partly loaded
    but not yet mostly full (so that "keep harvesting" is shown close to the recall
    point); and mostly full (recalled at once). Without the second case the learned
    recall point would sit anywhere between empty and mostly full."""
    base = config or ForagingConfig(food_per_patch=100)
    cfg = dataclasses.replace(
        base,
        n_agents=n_agents,
        layout=None,
        max_cycles=max(base.max_cycles, max_ticks + 1),
    )
    session = TrainingSession(
        NAME,
        list(COMMANDS),
        list(FEATURES),
        description=(
            "Team controller: harvest; recall everyone to deposit when the "
            "team is mostly full; out again when all are empty."
        ),
        log=None if log_dir is None else Path(log_dir) / f"{NAME}.jsonl",
    )
    coach = TeamCoach(cfg.capacity, full=full, error_rate=error_rate, seed=seed)
    team = Team(ForagingWorld(cfg), COMMANDS, library=library)

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(rng.integers(0, 2**31 - 1, size=n).tolist()):
            case = k % 3
            setup = None
            if case:
                lo, hi = (0.9 * full, full) if case == 1 else (full, 1.0 + 1e-9)
                stored = _loads(
                    np.random.default_rng([s, case]), n_agents, cfg.capacity, lo, hi
                )
                setup = _team_holding(stored)

            out.append(Situation(team, int(s), None, setup, max_ticks, False))
        return out

    return Lesson(session, coach, situations)


def train_team_session(
    library: Mapping[str, HFA],
    seed: int = 0,
    *,
    episodes: int = 6,
    n_agents: int = 10,
    error_rate: float = 0.0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    max_ticks: int = 600,
    full: float = 0.8,
) -> TrainingSession:
    """Demonstrate ``forage-team`` in ``episodes`` episodes of its lesson
    (:func:`forage_team_lesson`), deterministically from ``seed``."""
    rng = np.random.default_rng([seed, 5])
    coach_seed = int(rng.integers(2**31))  # drawn first, then the episodes' seeds
    lesson = forage_team_lesson(
        library,
        error_rate=error_rate,
        seed=coach_seed,
        config=config,
        log_dir=log_dir,
        n_agents=n_agents,
        max_ticks=max_ticks,
        full=full,
    )
    return lesson.teach(rng, episodes)


def train_team_controller(
    library: Mapping[str, HFA], seed: int = 0, **kwargs: object
) -> HFA:
    """The trained ``forage-team`` controller (see :func:`train_team_session`); its
    states are its commands, atomic, so it saves to the library as any behavior."""
    return train_team_session(library, seed, **kwargs).train()  # type: ignore[arg-type]


# ------------------------------------------------------------- forage-recruit
#
# A team that shares what its members see (a world with limited sight): it explores
# spread out, and when any member sees food the whole team goes to the patch some
# member sees nearest the team's centroid (the team target team-food), harvests,
# deposits together, and explores again. See hfa_marl.envs.search for explore and
# harvest-at, and benchmarks/teams.py for when this pays off.

#: The recruiting controller's name in the library.
RECRUIT = "forage-recruit"
#: Its commands: behaviors of the foraging world, harvest-at bound to team-food.
RECRUIT_COMMANDS = ("explore", "harvest-at__A__team-food", "deposit")
#: The aggregates it selects.
RECRUIT_FEATURES = (
    "team-sees-food",
    "team-mean(food-stored-in-me)",
    "team-max(food-stored-in-me)",
)


class RecruitCoach(ScriptedDemonstrator):
    """Explore while no member sees food; when one does, send the whole team to it
    (``harvest-at__A__team-food``); recall everyone to deposit when the team is
    mostly full (mean stored >= ``full`` x capacity); once all are empty, harvest
    again if food is in the team's sight, else explore."""

    choices = RECRUIT_COMMANDS

    def __init__(self, capacity: int, *, full: float = 0.8, **kw: object):
        super().__init__(**kw)  # type: ignore[arg-type]
        self.capacity, self.full = capacity, full

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        seen = f["team-sees-food"] > 0.5
        if current == "deposit" and f["team-max(food-stored-in-me)"] > 0:
            return "deposit"
        if (
            current != "deposit"
            and f["team-mean(food-stored-in-me)"] >= self.full * self.capacity
        ):
            return "deposit"
        return RECRUIT_COMMANDS[1] if seen else "explore"


def forage_recruit_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    n_agents: int = 10,
    max_ticks: int = 800,
    full: float = 0.8,
) -> Lesson:
    """``forage-recruit`` on one team of ``n_agents`` in the search world
    (:data:`hfa_marl.envs.search.SEARCH_WORLD`: sight 20), its members running the
    library's explore, harvest-at and deposit (``seed``: the coach's). Corner cases
    rotate through the situations: the team starts empty, partly loaded (below the
    recall point) and mostly full; and, every fourth time, empty among many poor
    patches (24 of 10 units), which run dry under the team (it explores again with
    what it holds)."""
    from hfa_marl.envs.search import search_config

    cfg = search_config(n_agents, config, max_cycles=max(1000, max_ticks + 1))
    session = TrainingSession(
        RECRUIT,
        list(RECRUIT_COMMANDS),
        list(RECRUIT_FEATURES),
        description=(
            "Team controller for limited sight: explore; when any member sees food "
            "send the whole team to it (team-food); recall everyone to deposit when "
            "the team is mostly full; explore again."
        ),
        log=None if log_dir is None else Path(log_dir) / f"{RECRUIT}.jsonl",
    )
    coach = RecruitCoach(cfg.capacity, full=full, error_rate=error_rate, seed=seed)
    team = Team(ForagingWorld(cfg), RECRUIT_COMMANDS, library=library)
    poor = Team(
        ForagingWorld(dataclasses.replace(cfg, n_food_patches=24, food_per_patch=10)),
        RECRUIT_COMMANDS,
        library=library,
    )

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(rng.integers(0, 2**31 - 1, size=n).tolist()):
            case = k % 4
            setup = None
            if case == 3:
                out.append(Situation(poor, int(s), None, None, max_ticks, False))
                continue
            if case:
                lo, hi = (0.3, full) if case == 1 else (full, 1.0 + 1e-9)
                stored = _loads(
                    np.random.default_rng([s, case]), n_agents, cfg.capacity, lo, hi
                )
                setup = _team_holding(stored)

            out.append(Situation(team, int(s), None, setup, max_ticks, False))
        return out

    return Lesson(session, coach, situations)


def coordinator() -> HFA:
    """The coordinator of the two-level team: it always commands forage-recruit on
    its squads (what it adds is the squads' shared team-food)."""
    from hfa_marl import hand_written

    return hand_written("coordinate", [("lead", "forage-recruit")], [],
                        {"start": "lead"})


def colony_runner(lib: Mapping[str, HFA], world: ForagingWorld, squad: int,
                  per: int | None = None, **team_kw: object) -> TeamRunner:
    """Squads of ``squad`` agents led by forage-recruit under coordinators over
    ``per`` squads each (None: one over all), ``Team(squads, ..., share=True)``:
    a squad's team-food is then what any agent of its coordinator's team sees."""
    n = world.n_agents
    recruit = lib["forage-recruit"]
    squads = Team.for_controller(recruit, world, lib, teams=[
        range(a, min(a + squad, n)) for a in range(0, n, squad)], **team_kw)
    per = per or squads.n_teams
    colony = Team(squads, [recruit], teams=[
        range(a, min(a + per, squads.n_teams)) for a in range(0, squads.n_teams, per)],
        share=True, library=lib, aggregate=[], stats=())
    return TeamRunner(coordinator(), colony, library=lib)
