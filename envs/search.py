"""Searching a world with limited sight: the demonstrators and lessons of ``explore``,
``harvest-at`` and ``forage-search``.

With a finite ``sight_range`` an agent sees food only near it (``food-in-sight``; its
``nearest-food`` reads as nothing beyond sight), so a forager must look for food
before it can harvest, and forgets where the food was once it leaves for the
station. Three behaviors, each taught by a scripted demonstrator through the one
episode loop (:mod:`hfa_marl.envs.episodes`), each a
:class:`~hfa_marl.envs.lessons.Lesson` registered in
:data:`~hfa_marl.envs.lessons.LESSONS`:

- ``explore``: a stochastic wander that covers ground. States forward, rotate-left,
  rotate-right; feature ``range-ahead``. The demonstrator goes forward, turns at a
  wall (a random side, until nothing is in range ahead) and now and then turns at
  random in the open. A demonstration records a state's examples only when it is
  left or entered, so the learned leaves are mixed: at a wall left or right at
  random, in the open mostly forward with a small chance of a turn, a random turn
  of a couple of ticks (the paper's stochastic leaves make random search trainable).
- ``harvest-at(A)``: harvest at a target: go-to bound to A, load-food, done when
  full. Trained with A = ``nearest-food``; a team controller commands it bound to
  the team target ``team-food`` (``harvest-at__A__team-food``: every member goes to
  the patch some member sees).
- ``forage-search``: the independent forager of a world with limited sight: explore
  while no food is in sight, harvest when some is, deposit when full (states
  explore, harvest, deposit; features food-in-sight, food-stored-in-me and the
  children's done flags).

The team controller that recruits its team to what one member found,
``forage-recruit``, is taught by the coach of :mod:`hfa_marl.envs.coach`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hfa_marl.demonstrators import ScriptedDemonstrator
from hfa_marl.envs.config import ForagingConfig
from hfa_marl.envs.episodes import Situation, holding
from hfa_marl.envs.scripted import Harvest
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.model import HFA
from hfa_marl.training import TrainingSession

if TYPE_CHECKING:
    from hfa_marl.envs.lessons import Lesson

__all__ = [
    "SEARCH",
    "SEARCH_EPISODES",
    "SEARCH_WORLD",
    "Explore",
    "ForageSearch",
    "explore_lesson",
    "forage_recruit_lesson",
    "forage_search_lesson",
    "harvest_at_lesson",
    "search_config",
    "search_lessons",
    "train_search",
]

#: The search behaviors, in training order (forage-recruit, the controller, last).
SEARCH = ("explore", "harvest-at", "forage-search", "forage-recruit")
#: Episodes each is demonstrated in when the library is built.
SEARCH_EPISODES = {
    "explore": 6,
    "harvest-at": 8,
    "forage-search": 6,
    "forage-recruit": 6,
}
#: The world the search behaviors are taught in: limited sight, few rich patches.
SEARCH_WORLD = {
    "arena_size": 150.0,
    "sight_range": 20.0,
    "n_food_patches": 4,
    "food_per_patch": 300,
}
#: explore: a wall this close ahead makes the agent turn ...
WALL = 5.0
#: ... and, in the open, it turns at random this often (a share of the ticks).
TURN_SHARE = 0.002
#: a turn (in the open) ends with this chance each tick.
TURN_END = 0.5


def search_config(
    n_agents: int = 1, config: ForagingConfig | None = None, **kw: Any
) -> ForagingConfig:
    """The search world (:data:`SEARCH_WORLD`) for ``n_agents`` agents; ``kw``
    override."""
    return dataclasses.replace(
        config or ForagingConfig(),
        n_agents=n_agents,
        layout=None,
        **{**SEARCH_WORLD, **kw},
    )


def _seeds(rng: np.random.Generator, n: int) -> list[int]:
    return [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]


def _log(log_dir: str | Path | None, name: str) -> Path | None:
    return None if log_dir is None else Path(log_dir) / f"{name}.jsonl"


def _lesson(*args: Any) -> Lesson:
    from hfa_marl.envs.lessons import Lesson  # lessons imports this module

    return Lesson(*args)


# ------------------------------------------------------------------ explore


class Explore(ScriptedDemonstrator):
    """A random search: forward; with a wall (or obstacle) nearer than ``wall``
    ahead, turn to a random side until nothing is in range ahead; in the open, start
    a turn to a random side on ``turn_share`` of the ticks, which ends with chance
    ``turn_end`` each tick."""

    choices = ("forward", "rotate-left", "rotate-right")

    def __init__(
        self,
        *,
        sensor_range: float = 20.0,
        wall: float = WALL,
        turn_share: float = TURN_SHARE,
        turn_end: float = TURN_END,
        **kw: Any,
    ):
        super().__init__(**kw)
        self.range, self.wall = sensor_range, wall
        self.turn_share, self.turn_end = turn_share, turn_end
        self.walk = np.random.default_rng(self.rng.integers(2**63))

    def _side(self) -> str:
        return "rotate-left" if self.walk.random() < 0.5 else "rotate-right"

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        ahead = f["range-ahead"]
        if current in ("rotate-left", "rotate-right"):
            if ahead < self.range:  # not clear yet: keep turning
                return current
            return "forward" if self.walk.random() < self.turn_end else current
        if ahead < self.wall:
            return self._side()
        if current == "forward" and self.walk.random() < self.turn_share:
            return self._side()
        return "forward"


def explore_lesson(
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    ticks: int = 1500,
) -> Lesson:
    """explore: forward / rotate-left / rotate-right on range-ahead, demonstrated on
    one agent in the search world without food (long episodes: walls are met
    often, random turns seldom)."""
    cfg = search_config(1, config, n_food_patches=0, max_cycles=ticks + 1)
    world = ForagingWorld(cfg)
    session = TrainingSession(
        "explore",
        ["forward", "rotate-left", "rotate-right"],
        ["range-ahead"],
        description=(
            "Wander to cover ground: mostly forward, now and then a random turn; "
            "at a wall turn to a random side until the way ahead is clear."
        ),
        log=_log(log_dir, "explore"),
    )

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        return [Situation(world, s, None, None, ticks, False) for s in _seeds(rng, n)]

    demo = Explore(sensor_range=cfg.sensor_range, error_rate=error_rate, seed=seed)
    return _lesson(session, demo, situations)


# --------------------------------------------------------------- harvest-at


def harvest_at_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
) -> Lesson:
    """harvest-at(A): go-to bound to A, load-food, done; features food-below-me and
    food-stored-in-me; demonstrated with A = nearest-food (everything in sight).
    Corner cases rotate: empty, partly loaded (one unit short of full first, then
    less), already full, and patches too small to fill up at one; the patches' food
    varies from episode to episode (20, 60, 300 units), so that only the load, not
    the food left below, tells when to stop."""
    cfg = dataclasses.replace(config or ForagingConfig(), n_agents=1, layout=None)
    cap = cfg.capacity
    worlds = {
        food: ForagingWorld(dataclasses.replace(cfg, food_per_patch=food))
        for food in (20, 60, 300, max(1, cap // 2))
    }
    session = TrainingSession(
        "harvest-at",
        [("go-to", {"A": "A"}), "load-food"],
        ["food-below-me", "food-stored-in-me"],
        parameters=["A"],
        library=library,
        description=(
            "Go to A (a patch: nearest-food, or a team's team-food) and "
            "load until full; done when full."
        ),
        log=_log(log_dir, "harvest-at"),
    )

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            case = k % 4
            partly = cap - 1 - (k // 4) % max(1, cap - 1)
            stored = (0, max(partly, 0), cap, 0)[case]
            food = max(1, cap // 2) if case == 3 else (20, 60, 300)[k % 3]

            out.append(Situation(worlds[food], s, {"A": "nearest-food"},
                                 holding(stored), 800))
        return out

    return _lesson(
        # the rule is harvest's (go to A, load until full, done when full)
        session, Harvest(cap, error_rate=error_rate, seed=seed), situations
    )


# ------------------------------------------------------------ forage-search


class ForageSearch(ScriptedDemonstrator):
    """Explore while no food is in sight; harvest when some is; deposit when
    harvest is done (full); after deposit, harvest if food is in sight, else
    explore. A patch that runs dry (nothing in sight) sends it exploring again,
    with what it holds."""

    choices = ("explore", "harvest", "deposit")

    def __init__(self, capacity: int, **kw: Any):
        super().__init__(**kw)
        self.capacity = capacity

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        seen = f["food-in-sight"] > 0.5
        if current == "deposit":
            if not done:
                return "deposit"
            return "harvest" if seen else "explore"
        if current == "harvest" and done:
            return "deposit"
        if f["food-stored-in-me"] >= self.capacity:
            return "deposit"
        return "harvest" if seen else "explore"


def forage_search_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir: str | Path | None = None,
    trips: int = 3,
    ticks: int = 3000,
) -> Lesson:
    """forage-search: explore, harvest and deposit on food-in-sight and
    food-stored-in-me, in the search world (one agent, sight 20); an episode ends
    after ``trips`` loads are deposited. Corner cases rotate: the agent starts
    empty; one unit short of full (so that "keep harvesting" is shown up to the
    last unit); empty among many tiny patches (3 units: patches run dry under it,
    and it explores on with what it holds)."""
    cfg = search_config(1, config, max_cycles=ticks + 1)
    tiny = dataclasses.replace(cfg, n_food_patches=24, food_per_patch=3)
    worlds = (ForagingWorld(cfg), ForagingWorld(tiny))
    session = TrainingSession(
        "forage-search",
        ["explore", "harvest", "deposit"],
        ["food-in-sight", "food-stored-in-me"],
        library=library,
        description=(
            "Forage with limited sight: explore until food is in sight, harvest, "
            "deposit when full, repeat. Needs a world with a finite sight_range "
            "(the food-in-sight column)."
        ),
        log=_log(log_dir, "forage-search"),
    )
    goal = trips * cfg.capacity

    def enough(w: ForagingWorld) -> bool:
        return w.food_ledger()["deposited"] >= goal

    def situations(rng: np.random.Generator, n: int) -> list[Situation]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            case = k % 3
            setup: Callable[[ForagingWorld], None] | None = None
            if case == 1:

                def setup(w: ForagingWorld, part: int = cfg.capacity - 1) -> None:
                    w.place(0, stored=part)

            out.append(
                Situation(worlds[case == 2], s, None, setup, ticks, False, enough)
            )
        return out

    return _lesson(
        session,
        ForageSearch(cfg.capacity, error_rate=error_rate, seed=seed),
        situations,
    )


def forage_recruit_lesson(library: Mapping[str, HFA], **kw: Any) -> Lesson:
    """The ``forage-recruit`` controller's lesson (its coach is in
    :mod:`hfa_marl.envs.coach`: :func:`hfa_marl.envs.coach.forage_recruit_lesson`)."""
    from hfa_marl.envs.coach import forage_recruit_lesson as make

    return make(library, **kw)


# ----------------------------------------------------------------- curriculum


def train_search(
    library: Mapping[str, HFA],
    seed: int = 0,
    *,
    episodes: Mapping[str, int] | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, HFA]:
    """explore, harvest-at (on ``library``'s go-to), forage-search (on explore and
    the library's harvest and deposit) and forage-recruit (on explore, harvest-at
    and deposit), in that order; returns the four trained behaviors."""
    say = progress or (lambda _msg: None)
    n_eps = {**SEARCH_EPISODES, **(episodes or {})}
    lib: dict[str, HFA] = dict(library)
    out: dict[str, HFA] = {}
    makers = {
        "explore": lambda: explore_lesson(seed=seed),
        "harvest-at": lambda: harvest_at_lesson(lib, seed=seed),
        "forage-search": lambda: forage_search_lesson(lib, seed=seed),
        "forage-recruit": lambda: forage_recruit_lesson(lib, seed=seed),
    }
    for k, name in enumerate(SEARCH, 40):
        say(name)
        les = makers[name]()
        les.teach(np.random.default_rng([seed, k]), n_eps[name])
        out[name] = lib[name] = les.session.train()
    return out


def search_lessons(maker: Any) -> dict[str, Any]:
    """The search behaviors' entries of :data:`hfa_marl.envs.lessons.LESSONS`
    (``maker``: its :class:`~hfa_marl.envs.lessons.LessonMaker`)."""
    return {
        "explore": maker(explore_lesson),
        "harvest-at": maker(harvest_at_lesson, ("go-to",)),
        "forage-search": maker(forage_search_lesson, ("explore", "harvest", "deposit")),
        "forage-recruit": maker(
            forage_recruit_lesson, ("explore", "harvest-at", "deposit")
        ),
    }
