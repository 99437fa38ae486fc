"""Lessons: how each behavior of the shipped library is taught in the foraging world,
and the curricula that teach them bottom-up.

A :class:`Lesson` is a session (the states, features and parameters a person would
pick, the paper's Figure 3), a scripted demonstrator (:mod:`hfa_marl.envs.scripted`)
and a generator of situations to demonstrate in
(:class:`~hfa_marl.envs.episodes.Situation`), corner cases included.
:meth:`Lesson.teach` demonstrates; :meth:`Lesson.correct` lets the learned HFA run
while an error-free demonstrator corrects it. Each behavior is trained on the ones
before it, as the paper did: go-to(A) on a marker, harvest and deposit on go-to,
forage on harvest and deposit; figure-eight on the orbits.

:data:`LESSONS` is the one registry of lessons (behavior -> its maker and the
library behaviors it is trained on), used by the curricula here and by the
interactive trainer (:func:`lesson` makes one by name). The team controller's lesson
is :func:`hfa_marl.envs.coach.forage_team_lesson`.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hfa_marl.demonstrators import ScriptedDemonstrator
from hfa_marl.envs import search as _search
from hfa_marl.envs.config import ForagingConfig, Layout, draw_layout
from hfa_marl.envs.episodes import Situation, demonstrate, holding
from hfa_marl.envs.scripted import (
    BACKOFF,
    CROWDED,
    SPACING,
    Aggregate,
    Deposit,
    Disperse,
    FigureEight,
    Forage,
    GoTo,
    GoToCrowd,
    Harvest,
    Orbit,
    WallFollow,
)
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.errors import HFAError
from hfa_marl.library import Library
from hfa_marl.model import HFA
from hfa_marl.training import TrainingSession

__all__ = [
    "CROWD_HIERARCHY",
    "FORAGE",
    "GROUP",
    "GROUP_EPISODES",
    "LESSONS",
    "NAVIGATION",
    "Budget",
    "Lesson",
    "LessonMaker",
    "correct_hierarchy",
    "corrector",
    "crowd_hierarchy",
    "deposit_lesson",
    "figure_eight_lesson",
    "forage_curriculum",
    "forage_lesson",
    "go_to_crowd_lesson",
    "go_to_lesson",
    "group_lesson",
    "harvest_lesson",
    "lesson",
    "orbit_lesson",
    "train_forage_hierarchy",
    "train_go_to",
    "train_group",
    "train_navigation",
    "wall_follow_lesson",
]


@dataclass(frozen=True)
class Budget:
    """Episodes demonstrated per behavior (the paper trained each "in a manner of
    minutes"; these are small on purpose)."""

    go_to: int = 10
    harvest: int = 8
    deposit: int = 6
    forage: int = 2


@dataclass
class Lesson:
    """How one behavior is taught: its session, its demonstrator, and a generator of
    situations (``situations(rng, n)``: training and correction episodes come from
    the same generator, with different random streams)."""

    session: TrainingSession
    demonstrator: ScriptedDemonstrator
    situations: Callable[[np.random.Generator, int], list[Situation]]
    #: retrain after every demonstrated episode (so that others="learned" run what
    #: was learned so far: the group in the loop)
    retrain: bool = False

    def teach(self, rng: np.random.Generator, n: int) -> TrainingSession:
        """Demonstrate ``n`` episodes drawn from ``rng``."""
        for situation in self.situations(rng, n):
            demonstrate(self.session, situation, self.demonstrator)
            if self.retrain and self.session.examples:
                self.session.train()
        return self.session

    def correct(
        self,
        rng: np.random.Generator,
        n: int,
        trainer: ScriptedDemonstrator,
        max_corrections: int,
        *,
        unlearn: bool,
    ) -> int:
        """Let the learned HFA run on ``n`` new episodes while ``trainer`` corrects
        it, up to ``max_corrections`` in all; returns the corrections made."""
        s = self.session
        s.unlearn = unlearn
        before = len(s.corrections)
        s.autonomous()
        for situation in self.situations(rng, n):
            if len(s.corrections) >= max_corrections:
                break
            demonstrate(s, situation, trainer, max_corrections=max_corrections)
        s.demonstrate()
        return len(s.corrections) - before


def corrector(demonstrator: ScriptedDemonstrator) -> ScriptedDemonstrator:
    """The same demonstrator without mistakes, watching a learned HFA: the trainer
    correcting knows better, and lets harmless differences go."""
    clean = copy.copy(demonstrator)
    clean.error_rate = 0.0
    clean.correcting = True
    return clean


# ------------------------------------------------------------------- the lessons


def _seeds(rng: np.random.Generator, n: int) -> list[int]:
    return [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]


def _log(log_dir: str | Path | None, name: str) -> Path | None:
    return None if log_dir is None else Path(log_dir) / f"{name}.jsonl"


def _one_agent(config: ForagingConfig | None) -> ForagingConfig:
    return dataclasses.replace(config or ForagingConfig(), n_agents=1, layout=None)


def go_to_lesson(
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
) -> Lesson:
    """go-to(A): A is a marker (a waypoint) for the session; features distance-to(A)
    and angle-to(A); the agent starts anywhere, every fifth time already at A."""
    cfg = dataclasses.replace(_one_agent(config), n_food_patches=0, n_waypoints=1)
    world = ForagingWorld(cfg)
    session = TrainingSession(
        "go-to",
        ["rotate-left", "rotate-right", "forward"],
        ["distance-to(A)", "angle-to(A)"],
        parameters=["A"],
        description="Turn toward A, go forward, done when close (bang-bang servo).",
        log=_log(log_dir, "go-to"),
    )

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            setup = None
            if k % 5 == 4:  # corner case: already at the marker

                def setup(w: ForagingWorld, s=s) -> None:
                    off = np.random.default_rng(s).uniform(-1, 1, 2)
                    w.place(
                        0, position=np.clip(w.waypoints[0] + off, 0, cfg.arena_size)
                    )

            out.append(Situation(world, s, {"A": "waypoint-1"}, setup, 300))
        return out

    demo = GoTo("waypoint-1", turn_rate=cfg.turn_rate, error_rate=error_rate, seed=seed)
    return Lesson(session, demo, situations)


def harvest_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
) -> Lesson:
    """harvest: go-to bound to nearest-food, load-food, done; features food-below-me
    and food-stored-in-me. Corner cases rotate through the episodes: empty, partly
    loaded, already full, and patches too small to fill up at one."""
    cfg = _one_agent(config)
    session = TrainingSession(
        "harvest",
        [("go-to", {"A": "nearest-food"}), "load-food"],
        ["food-below-me", "food-stored-in-me"],
        library=library,
        description="Go to the nearest food and load until full; done when full.",
        log=_log(log_dir, "harvest"),
    )
    plain = ForagingWorld(cfg)

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            case = k % 4
            world = plain
            if case == 3:  # the patch runs dry before the agent is full
                lay = draw_layout(cfg, np.random.default_rng(s))
                small = tuple(
                    (x, y, float(max(1, cfg.capacity // 2))) for x, y, _ in lay.patches
                )
                world = ForagingWorld(
                    dataclasses.replace(
                        cfg,
                        layout=Layout(
                            station=lay.station,
                            patches=small,
                            obstacles=lay.obstacles,
                            waypoints=lay.waypoints,
                        ),
                    )
                )
            # empty, partly loaded (any amount), already full, empty on small patches
            partly = int(np.random.default_rng([s, 1]).integers(1, cfg.capacity))
            stored = {0: 0, 1: partly, 2: cfg.capacity, 3: 0}[case]
            out.append(Situation(world, s, None, holding(stored), 800))
        return out

    return Lesson(
        session, Harvest(cfg.capacity, error_rate=error_rate, seed=seed), situations
    )


def deposit_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
) -> Lesson:
    """deposit: go-to bound to station, unload-food, done; features food-stored-in-me
    and distance-to(station). Corner case: already empty (done at once)."""
    cfg = _one_agent(config)
    session = TrainingSession(
        "deposit",
        [("go-to", {"A": "station"}), "unload-food"],
        ["food-stored-in-me", "distance-to(station)"],
        library=library,
        description="Go to the station and unload; done when empty.",
        log=_log(log_dir, "deposit"),
    )
    world = ForagingWorld(cfg)

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            stored = [cfg.capacity, 0, max(1, cfg.capacity // 2)][k % 3]
            out.append(Situation(world, s, None, holding(stored), 400))
        return out

    return Lesson(
        session,
        Deposit(cfg.station_radius, error_rate=error_rate, seed=seed),
        situations,
    )


def forage_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    trips: int = 2,
) -> Lesson:
    """forage: harvest and deposit, cycled on their done flags; no other feature."""
    cfg = _one_agent(config)
    session = TrainingSession(
        "forage",
        ["harvest", "deposit"],
        [],
        library=library,
        description="Harvest until full, deposit, repeat.",
        log=_log(log_dir, "forage"),
    )
    world = ForagingWorld(cfg)
    goal = trips * cfg.capacity

    def enough(w: ForagingWorld) -> bool:
        return w.food_ledger()["deposited"] >= goal

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        return [
            Situation(world, s, None, None, 3000, False, enough) for s in _seeds(rng, n)
        ]

    return Lesson(session, Forage(error_rate=error_rate, seed=seed), situations)


def wall_follow_lesson(
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    obstacle: bool = False,
) -> Lesson:
    """wall-follow (counter-clockwise along the arena's walls) or, with ``obstacle``,
    circumnavigate (clockwise round one obstacle); features: the range sensors ahead,
    ahead-right and right. The agent starts near the wall (or obstacle) most times,
    anywhere else sometimes."""
    cfg = dataclasses.replace(_one_agent(config), n_food_patches=0, n_waypoints=0)
    name = "circumnavigate" if obstacle else "wall-follow"
    session = TrainingSession(
        name,
        ["forward", "rotate-left", "rotate-right"],
        ["range-ahead", "range-ahead-right", "range-right"],
        description=(
            "Go round an obstacle, keeping it on the right."
            if obstacle
            else "Follow the walls counter-clockwise, keeping them on the right."
        ),
        log=_log(log_dir, name),
    )
    size = cfg.arena_size

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for s in _seeds(rng, n):
            r = np.random.default_rng(s)
            if obstacle:
                c = r.uniform(0.35, 0.65, 2) * size
                rad = float(r.uniform(6, 12))
                ang = float(r.uniform(-math.pi, math.pi))
                gap = rad + float(r.uniform(2, 8))
                pos = c + gap * np.array([math.cos(ang), math.sin(ang)])
                heading = ang - math.pi / 2 + float(r.normal(0, 0.4))
                lay = Layout(
                    station=(0.05 * size, 0.05 * size),
                    obstacles=((float(c[0]), float(c[1]), rad),),
                    agents={"positions": (tuple(pos),), "headings": (heading,)},
                )
            else:
                pos = r.uniform(0.1, 0.9, 2) * size
                heading = float(r.uniform(-math.pi, math.pi))
                lay = Layout(
                    station=(0.5 * size, 0.5 * size),
                    agents={"positions": (tuple(pos),), "headings": (heading,)},
                )
            world = ForagingWorld(dataclasses.replace(cfg, layout=lay))
            out.append(Situation(world, s, None, None, 500, False, None))
        return out

    demo = WallFollow(sensor_range=cfg.sensor_range, error_rate=error_rate, seed=seed)
    return Lesson(session, demo, situations)


def orbit_lesson(
    side: int,
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
) -> Lesson:
    """orbit-left(A) / orbit-right(A): circle A at a fixed radius, counter-clockwise
    or clockwise; features distance-to(A) and angle-to(A)."""
    cfg = dataclasses.replace(_one_agent(config), n_food_patches=0, n_waypoints=1)
    world = ForagingWorld(cfg)
    name = "orbit-left" if side > 0 else "orbit-right"
    session = TrainingSession(
        name,
        ["rotate-left", "rotate-right", "forward"],
        ["distance-to(A)", "angle-to(A)"],
        parameters=["A"],
        description=f"Circle A {'counter-clockwise' if side > 0 else 'clockwise'}.",
        log=_log(log_dir, name),
    )

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        # short episodes from everywhere: the approach from every bearing matters
        # more than many laps of the circle
        return [
            Situation(world, s, {"A": "waypoint-1"}, None, 100, False, None)
            for s in _seeds(rng, n)
        ]

    demo = Orbit(
        "waypoint-1", side, turn_rate=cfg.turn_rate, error_rate=error_rate, seed=seed
    )
    return Lesson(session, demo, situations)


def figure_eight_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
) -> Lesson:
    """figure-eight(A, B): orbit-left bound to A and orbit-right bound to B, switched
    when the other target is dead ahead; features distance and angle to both."""
    cfg = _one_agent(config)
    session = TrainingSession(
        "figure-eight",
        [("orbit-left", {"A": "A"}), ("orbit-right", {"A": "B"})],
        ["distance-to(A)", "angle-to(A)", "distance-to(B)", "angle-to(B)"],
        parameters=["A", "B"],
        library=library,
        description="Trace a figure eight round A and B.",
        log=_log(log_dir, "figure-eight"),
    )
    size = cfg.arena_size

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for s in _seeds(rng, n):
            r = np.random.default_rng(s)
            mid = r.uniform(0.4, 0.6, 2) * size
            ang = float(r.uniform(-math.pi, math.pi))
            half = float(r.uniform(12, 18)) * np.array([math.cos(ang), math.sin(ang)])
            lay = Layout(
                station=(0.05 * size, 0.05 * size),
                waypoints={
                    "waypoint-1": tuple(mid - half),
                    "waypoint-2": tuple(mid + half),
                },
            )
            world = ForagingWorld(dataclasses.replace(cfg, layout=lay))
            out.append(
                Situation(
                    world,
                    s,
                    {"A": "waypoint-1", "B": "waypoint-2"},
                    None,
                    700,
                    False,
                    None,
                )
            )
        return out

    demo = FigureEight("waypoint-1", "waypoint-2", error_rate=error_rate, seed=seed)
    return Lesson(session, demo, situations)


# ------------------------------------------------------------ group behaviors
#
# Behaviors that only mean something among other agents, taught with the group in
# the loop: while one agent is demonstrated, the others run what was learned so far
# (others="learned", retrained after every episode; the first episode they mirror).
# ``others`` and ``n_agents`` are the study's knobs (benchmarks/group_training.py):
# others=None demonstrates beside agents that stand still, n_agents=(1,) alone.

#: The group behaviors, in training order.
GROUP = ("disperse", "aggregate", "go-to-crowd")
#: The group sizes the group behaviors are demonstrated at, one per episode in turn.
GROUP_SIZES = (8, 16, 32)
_NEEDS_SENSES = (
    " Needs a world with sense_agents=True (the nearest-agent and crowd columns)."
)


def group_world(
    n_agents: int,
    *,
    density: float = 0.01,
    config: ForagingConfig | None = None,
    **options: Any,
) -> ForagingWorld:
    """A world for disperse and aggregate: no food, the crowd senses on, an arena
    whose size keeps ``density`` agents per unit area whatever the group size (so
    behaviors learned at one size meet the same neighbourhoods at another)."""
    size = max(20.0, math.sqrt(n_agents / density))
    cfg = dataclasses.replace(
        config or ForagingConfig(),
        n_agents=n_agents,
        arena_size=size,
        n_food_patches=0,
        n_waypoints=0,
        sense_agents=True,
        max_cycles=100_000,
        layout=None,
        **options,
    )
    return ForagingWorld(cfg)


def cluster(
    world: ForagingWorld, rng: np.random.Generator, spread: float = 0.8
) -> None:
    """Put every agent into one tight cluster (a disk of radius ``spread *
    sqrt(n)``, about one agent per 2 units of area) at the arena's centre, random
    headings."""
    n = world.n_agents
    size = world.config.arena_size
    r = spread * math.sqrt(n) * np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(-math.pi, math.pi, n)
    pos = np.stack([r * np.cos(t), r * np.sin(t)], axis=1) + size / 2
    world.place(
        np.arange(n),
        position=np.clip(pos, 0.5, size - 0.5),
        heading=rng.uniform(-math.pi, math.pi, n),
    )


def group_lesson(
    behavior: str,
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    others: Any = "learned",
    n_agents: tuple[int, ...] = GROUP_SIZES,
    ticks: int = 60,
) -> Lesson:
    """disperse or aggregate, demonstrated on agent 0 of a group (``n_agents``,
    each episode the next size) while the others run ``others``.

    disperse: features distance-to(nearest-agent), angle-to(nearest-agent) and
    range-ahead; the group starts in one tight cluster. aggregate: the nearest
    agent, agents-near-me and the crowd's centroid; the group starts spread out
    (density 0.005, uniformly). States: the atomic moves and idle. ``ticks``: each
    episode's length."""
    if behavior == "disperse":
        features = [
            "distance-to(nearest-agent)",
            "angle-to(nearest-agent)",
            "range-ahead",
        ]
        demo: ScriptedDemonstrator = Disperse(error_rate=error_rate, seed=seed)
        text = (
            f"Spread out from a cluster until the nearest agent is {SPACING:g} "
            "away, then stand."
        )
        density = 0.01
    elif behavior == "aggregate":
        features = [
            "distance-to(nearest-agent)",
            "angle-to(nearest-agent)",
            "agents-near-me",
            "distance-to(crowd)",
            "angle-to(crowd)",
        ]
        demo = Aggregate(error_rate=error_rate, seed=seed)
        text = (
            "Come together with the nearest agents and stay in the crowd, "
            "without piling up."
        )
        density = 0.005
    else:
        raise HFAError(f"group_lesson teaches disperse or aggregate, not {behavior!r}")
    session = TrainingSession(
        behavior,
        ["rotate-left", "rotate-right", "forward", "idle"],
        features,
        description=text + _NEEDS_SENSES,
        log=_log(log_dir, behavior),
    )
    worlds = [group_world(n, density=density, config=config) for n in n_agents]

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            world = worlds[k % len(worlds)]
            setup = None
            if behavior == "disperse":

                def setup(w: ForagingWorld, s=s) -> None:
                    cluster(w, np.random.default_rng([s, 2]))

            out.append(
                Situation(
                    world,
                    s,
                    None,
                    setup,
                    ticks,
                    False,
                    None,
                    others if world.n_agents > 1 else None,
                )
            )
        return out

    return Lesson(session, demo, situations, retrain=others == "learned")


#: forage-crowd's world: bodies, the crowd senses, and a crowd at the station.
CROWD_WORLD = {"agent_radius": 0.5, "sense_agents": True}


def crowd_config(
    n_agents: int, config: ForagingConfig | None = None, **kw: Any
) -> ForagingConfig:
    """A foraging world with bodies (radius 0.5) and the crowd senses; ``kw``
    override (arena_size, food_per_patch, ...)."""
    return dataclasses.replace(
        config or ForagingConfig(),
        n_agents=n_agents,
        layout=None,
        **{**CROWD_WORLD, **kw},
    )


def go_to_crowd_lesson(
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    others: Any = "learned",
    n_agents: tuple[int, ...] = (40,),
    ticks: int = 200,
) -> Lesson:
    """go-to-crowd(A): go-to with a random back-off in a crowd; features
    distance-to(A), angle-to(A) and agents-near-me. Demonstrated on agent 0 of a
    group with bodies (40 agents in a 40 x 40 arena, A a waypoint) while the others
    run ``others`` bound to the same A: they all converge on it, so the crowd
    forms where the demonstrated agent is going."""
    session = TrainingSession(
        "go-to-crowd",
        ["rotate-left", "rotate-right", "forward", "idle"],
        ["distance-to(A)", "angle-to(A)", "agents-near-me"],
        parameters=["A"],
        description=(
            "go-to(A) among bodies: turn toward A, go forward, done when close; in a "
            f"crowd ({CROWDED} or more agents near) wait a tick at random, "
            f"{BACKOFF:g} of the time, so that bodies pushing at once do not lock."
            + _NEEDS_SENSES
            + " Trained with agent_radius=0.5."
        ),
        log=_log(log_dir, "go-to-crowd"),
    )
    worlds = [
        ForagingWorld(
            crowd_config(n, config, arena_size=40.0, n_food_patches=0, n_waypoints=1)
        )
        for n in n_agents
    ]
    cfg = worlds[0].config

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            w = worlds[k % len(worlds)]
            out.append(
                Situation(
                    w,
                    s,
                    {"A": "waypoint-1"},
                    None,
                    ticks,
                    True,
                    None,
                    others if w.n_agents > 1 else None,
                )
            )
        return out

    demo = GoToCrowd(
        "waypoint-1", turn_rate=cfg.turn_rate, error_rate=error_rate, seed=seed
    )
    return Lesson(session, demo, situations, retrain=others == "learned")


#: The crowd forager's hierarchy, bottom-up: behavior -> the library behavior it
#: copies (with go-to-crowd for go-to, and these for harvest and deposit).
CROWD_HIERARCHY = {
    "harvest-crowd": "harvest",
    "deposit-crowd": "deposit",
    "forage-crowd": "forage",
}


def crowd_hierarchy(library: Mapping[str, HFA], go_to_crowd: HFA) -> Library:
    """harvest-crowd, deposit-crowd and forage-crowd: the library's harvest,
    deposit and forage (their learned transitions read food and done flags only,
    nothing of other agents) with go-to-crowd in place of go-to, bottom-up: the
    paper's reuse of a behavior as a state of higher ones."""
    lib = Library([go_to_crowd])
    swap = {"go-to": "go-to-crowd", **{b: n for n, b in CROWD_HIERARCHY.items()}}
    for name, base in CROWD_HIERARCHY.items():
        data = library[base].to_json()
        data["name"] = name
        for st in data["states"]:
            if st.get("hfa") in swap:
                st["hfa"] = swap[st["hfa"]]
        data["description"] = (
            f"{library[base].description} Among bodies: {base} with go-to-crowd "
            "in place of go-to (a random back-off in a crowd)." + _NEEDS_SENSES
        )
        lib.add(HFA.from_json(data, lib))
    return lib


# ------------------------------------------------------------------ the registry


@dataclass(frozen=True)
class LessonMaker:
    """A behavior's entry in :data:`LESSONS`: its lesson maker, the library
    behaviors it is trained on (the maker then takes the library first), and fixed
    keywords of the maker (``side`` of an orbit)."""

    maker: Callable[..., Lesson]
    needs: tuple[str, ...] = ()
    options: Mapping[str, Any] = field(default_factory=dict)

    def make(self, library: Mapping[str, HFA] | None = None, **kw: Any) -> Lesson:
        if self.needs:
            return self.maker(library, **self.options, **kw)
        return self.maker(**self.options, **kw)


#: Every behavior a lesson teaches: behavior -> how its lesson is made.
LESSONS: Mapping[str, LessonMaker] = {
    "go-to": LessonMaker(go_to_lesson),
    "harvest": LessonMaker(harvest_lesson, ("go-to",)),
    "deposit": LessonMaker(deposit_lesson, ("go-to",)),
    "forage": LessonMaker(forage_lesson, ("harvest", "deposit")),
    "wall-follow": LessonMaker(wall_follow_lesson),
    "circumnavigate": LessonMaker(wall_follow_lesson, options={"obstacle": True}),
    "orbit-left": LessonMaker(orbit_lesson, options={"side": +1}),
    "orbit-right": LessonMaker(orbit_lesson, options={"side": -1}),
    "figure-eight": LessonMaker(figure_eight_lesson, ("orbit-left", "orbit-right")),
    "disperse": LessonMaker(group_lesson, options={"behavior": "disperse"}),
    "aggregate": LessonMaker(group_lesson, options={"behavior": "aggregate"}),
    "go-to-crowd": LessonMaker(go_to_crowd_lesson),
    **_search.search_lessons(LessonMaker),
}
#: Episodes each group behavior is demonstrated in (train_group, the library).
GROUP_EPISODES = {"disperse": 6, "aggregate": 10, "go-to-crowd": 4}
#: The forage hierarchy, in training order.
FORAGE = ("go-to", "harvest", "deposit", "forage")
#: The navigation behaviors, in training order.
NAVIGATION = (
    "wall-follow",
    "circumnavigate",
    "orbit-left",
    "orbit-right",
    "figure-eight",
)


def lesson(
    behavior: str, library: Mapping[str, HFA] | None = None, **kw: Any
) -> Lesson:
    """The lesson of ``behavior`` from :data:`LESSONS`, on the behaviors of
    ``library`` it is trained on; ``kw`` go to its maker (``seed``, ``error_rate``,
    ``config``, ``log_dir``)."""
    if behavior not in LESSONS:
        raise HFAError(f"there is no lesson for {behavior!r}; lessons: {list(LESSONS)}")
    entry = LESSONS[behavior]
    missing = [n for n in entry.needs if library is None or n not in library]
    if missing:
        raise HFAError(
            f"{behavior} is trained on {', '.join(entry.needs)}; the library lacks "
            f"{', '.join(missing)} (train it first, or pass --library)"
        )
    return entry.make(library, **kw)


# ------------------------------------------------------------------ curricula


def train_go_to(seed: int = 0, *, episodes: int = 10, **kw: Any) -> TrainingSession:
    """go-to alone, ``episodes`` episodes (its lesson's keywords in ``kw``)."""
    return go_to_lesson(seed=seed, **kw).teach(
        np.random.default_rng([seed, 1]), episodes
    )


def forage_curriculum(
    seed: int = 0,
    *,
    budget: Budget | None = None,
    error_rate: float = 0.0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[Library, dict[str, Lesson]]:
    """Teach go-to, harvest, deposit and forage bottom-up, each on the ones before it;
    returns the library and the lessons (their sessions hold the examples)."""
    b = budget or Budget()
    say = progress or (lambda _msg: None)
    lib = Library()
    kw = {"error_rate": error_rate, "config": config, "log_dir": log_dir}
    taught = {}
    for k, name in enumerate(FORAGE, 1):
        say(name)
        les = lesson(name, lib, seed=seed, **kw)
        les.teach(np.random.default_rng([seed, k]), getattr(b, name.replace("-", "_")))
        lib.add(les.session.train())
        taught[name] = les
    return lib, taught


def train_forage_hierarchy(seed: int = 0, **kw: Any) -> Library:
    """go-to, harvest, deposit and forage, each trained on the ones before it (the
    keywords of :func:`forage_curriculum`)."""
    return forage_curriculum(seed, **kw)[0]


def correct_hierarchy(
    lessons: Mapping[str, Lesson],
    corrections: int,
    *,
    unlearn: bool,
    seed: int = 0,
    episodes: int = 10,
) -> tuple[Library, int]:
    """The trainer watches each learned behavior of the forage hierarchy, bottom-up,
    and corrects it (an error-free scripted demonstrator of the same behavior),
    until ``corrections`` have been made in all; each behavior is retrained and the
    library rebuilt on the corrected children. Returns the new library and the
    corrections made."""
    lib = Library()
    made = 0
    for k, name in enumerate(FORAGE, 1):
        les = lessons[name]
        les.session.use_library(lib)
        trainer = corrector(les.demonstrator)
        # the budget is shared out evenly, bottom-up, what one leaves passing on
        share = -(-(corrections - made) // (len(FORAGE) - k + 1))
        if share > 0:
            made += les.correct(
                np.random.default_rng([seed, 100 + k]),
                episodes,
                trainer,
                share + len(les.session.corrections),
                unlearn=unlearn,
            )
        lib.add(les.session.train())
    return lib, made


def train_navigation(
    seed: int = 0, *, episodes: int = 8, progress: Callable[[str], None] | None = None
) -> Library:
    """wall-follow, circumnavigate, orbit-left, orbit-right and figure-eight."""
    say = progress or (lambda _msg: None)
    lib = Library()
    for k, name in enumerate(NAVIGATION, 10):
        say(name)
        n = 3 * episodes if name.startswith("orbit") else episodes
        les = lesson(name, lib, seed=seed)
        les.teach(np.random.default_rng([seed, k]), n)
        if name == "figure-eight":
            # demonstrations only show where to switch, never where to keep circling
            # near A (a default is recorded only on entry): the trainer watches the
            # learned eight and corrects it, as the paper's trainers did
            # (plain corrections: these demonstrations had no mistakes to unlearn)
            les.correct(
                np.random.default_rng([seed, k, 1]),
                2 * episodes,
                corrector(les.demonstrator),
                80,
                unlearn=False,
            )
        lib.add(les.session.train())
    return lib


def train_group(
    library: Mapping[str, HFA],
    seed: int = 0,
    *,
    episodes: Mapping[str, int] | None = None,
    progress: Callable[[str], None] | None = None,
    **kw: Any,
) -> Library:
    """disperse, aggregate and go-to-crowd, each demonstrated with the group in the
    loop, and the crowd forager built on go-to-crowd and ``library``'s harvest,
    deposit and forage (:func:`crowd_hierarchy`); ``kw`` go to every lesson
    (``others``, ``n_agents``)."""
    say = progress or (lambda _msg: None)
    n_eps = {**GROUP_EPISODES, **(episodes or {})}
    lib = Library()
    for k, name in enumerate(GROUP, 30):
        say(name)
        les = lesson(name, library, seed=seed, **kw)
        les.teach(np.random.default_rng([seed, k]), n_eps[name])
        lib.add(les.session.train())
    for b in crowd_hierarchy(library, lib["go-to-crowd"]).values():
        if b.name not in lib:
            lib.add(b)
    return lib
