"""Scripted demonstrators for the paper's behaviors in the foraging world, and the
curriculum that trains the shipped library with them, bottom-up.

Each demonstrator stands in for a person at the keys: it reads the world's columns
(everything a person sees on screen, not only the features the HFA selects), decides
which state it wants, and presses a key when that differs from what the agent is
doing. Each behavior is trained on the ones before it, exactly as the paper did:
go-to(A) on a marker, harvest and deposit on go-to, forage on harvest and deposit.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hfa_marl.demonstrators import Demonstrator, ScriptedDemonstrator
from hfa_marl.envs.config import ForagingConfig, Layout, draw_layout
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.library import Library, default_library_path
from hfa_marl.model import HFA
from hfa_marl.training import TrainingSession

#: go-to raises done within this distance of its target: inside every patch and the
#: station with the default radii, so loading and unloading work where it stops.
ARRIVE = 2.0


# ------------------------------------------------------------------ demonstrators


class GoTo(ScriptedDemonstrator):
    """Bang-bang servoing: turn toward A until it is ahead, go forward, done when close.

    Like a person, it corrects the heading only once it is clearly off (more than 3/4
    of a turn step), so one turn lands well inside the dead band: a dead band of half a
    turn step makes every correction overshoot to the other edge and chatter.
    """

    choices = ("rotate-left", "rotate-right", "forward", "done")

    def __init__(self, target: str, *, turn_rate: float = math.pi / 8,
                 arrive: float = ARRIVE, **kw):
        super().__init__(**kw)
        self.target, self.tol, self.arrive = target, 0.75 * turn_rate, arrive

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        if f[f"distance-to({self.target})"] < self.arrive:
            return "done"
        a = f[f"angle-to({self.target})"]
        if a > self.tol:
            return "rotate-left"
        if a < -self.tol:
            return "rotate-right"
        return "forward"


class Harvest(ScriptedDemonstrator):
    """Go to the nearest food, load until full; if the patch runs dry first, go on to
    the next; done when full (at once if already full)."""

    choices = ("go-to", "load-food", "done")

    def __init__(self, capacity: int, **kw):
        super().__init__(**kw)
        self.capacity = capacity

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        if f["food-stored-in-me"] >= self.capacity:
            return "done"
        if f["food-below-me"] > 0:
            return "load-food"
        return "go-to"


class Deposit(ScriptedDemonstrator):
    """Go to the station, unload, done; done at once if already empty."""

    choices = ("go-to", "unload-food", "done")

    def __init__(self, station_radius: float, **kw):
        super().__init__(**kw)
        self.inside = 0.9 * station_radius

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        if f["food-stored-in-me"] <= 0:
            return "done"
        if f["distance-to(station)"] < self.inside:
            return "unload-food"
        return "go-to"


class Forage(ScriptedDemonstrator):
    """Harvest; when harvest is done, deposit; when deposit is done, harvest again."""

    choices = ("harvest", "deposit")

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        if current == "start":
            return "harvest"
        if done:
            return "deposit" if current == "harvest" else "harvest"
        return current


class WallFollow(ScriptedDemonstrator):
    """Counter-clockwise wall following: keep the wall on the right at a set distance."""

    choices = ("forward", "rotate-left", "rotate-right")

    def __init__(self, *, near: float = 3.0, far: float = 6.0, front: float = 5.0, **kw):
        super().__init__(**kw)
        self.near, self.far, self.front = near, far, front

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        if f["range-ahead"] < self.front:
            return "rotate-left"
        right = f["range-right"]
        if right > self.far:
            return "rotate-right"
        if right < self.near:
            return "rotate-left"
        return "forward"


# ---------------------------------------------------------------------- episodes


def run_episode(
    session: TrainingSession,
    world: ForagingWorld,
    demonstrator: Demonstrator,
    *,
    seed: int,
    bind: Mapping[str, str] | None = None,
    setup: Callable[[ForagingWorld], None] | None = None,
    max_ticks: int = 400,
    agent: int = 0,
    stop_on_done: bool = True,
    stop: Callable[[ForagingWorld], bool] | None = None,
) -> int:
    """One demonstrated episode of ``agent`` (the other agents idle). Ends when the
    demonstrated HFA has performed ``done``, ``stop(world)`` holds, or ``max_ticks``.
    Returns the ticks run."""
    obs = world.reset(seed)
    if setup is not None:
        setup(world)
        obs = world.observe()
    demonstrator.reset()
    session.start(world, agent, bind=bind)
    cols = world.columns
    idle = world.actions.index("idle")
    actions = np.full(world.n_agents, idle, dtype=np.int64)
    ticks = 0
    for ticks in range(1, max_ticks + 1):
        row = obs[agent]
        named = dict(zip(cols, row.tolist(), strict=True))
        current = session.current

        def choice(done: bool, named=named, current=current) -> str | None:
            return demonstrator.choose(named, current, done)

        actions[agent] = session.act(row, choice)
        obs, _, term, trunc = world.step(actions)
        if stop_on_done and session.current == "start" and session.done:
            break
        if stop is not None and stop(world):
            break
        if term[agent] or trunc[agent]:
            break
    session.end_episode()
    return ticks


# -------------------------------------------------------------------- curriculum


@dataclass(frozen=True)
class Budget:
    """Episodes demonstrated per behavior (the paper trained each "in a manner of
    minutes"; these are small on purpose)."""

    go_to: int = 10
    harvest: int = 8
    deposit: int = 6
    forage: int = 2


def _seeds(rng: np.random.Generator, n: int) -> list[int]:
    return [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]


def _session_kwargs(log_dir, name: str) -> dict:
    return {"log": None if log_dir is None else log_dir / f"{name}.jsonl"}


def train_go_to(
    seed: int = 0, *, episodes: int = 10, error_rate: float = 0.0,
    config: ForagingConfig | None = None, log_dir=None,
) -> TrainingSession:
    """go-to(A): A is a marker (a waypoint) for the session; features distance-to(A)
    and angle-to(A); the agent starts anywhere, sometimes already at A."""
    cfg = config or ForagingConfig()
    cfg = dataclasses.replace(cfg, n_agents=1, n_food_patches=0, n_waypoints=1,
                              layout=None)
    world = ForagingWorld(cfg)
    rng = np.random.default_rng([seed, 1])
    session = TrainingSession(
        "go-to", ["rotate-left", "rotate-right", "forward"],
        ["distance-to(A)", "angle-to(A)"], parameters=["A"],
        description="Turn toward A, go forward, done when close (bang-bang servo).",
        **_session_kwargs(log_dir, "go-to"),
    )
    demo = GoTo("waypoint-1", turn_rate=cfg.turn_rate, error_rate=error_rate,
                seed=int(rng.integers(2**31)))
    for k, s in enumerate(_seeds(rng, episodes)):
        setup = None
        if k % 5 == 4:  # corner case: already at the marker

            def setup(w: ForagingWorld, s=s) -> None:
                wp = w.waypoints[0]
                off = np.random.default_rng(s).uniform(-1, 1, 2)
                w.place(0, position=np.clip(wp + off, 0, cfg.arena_size))

        run_episode(session, world, demo, seed=s, bind={"A": "waypoint-1"},
                    setup=setup, max_ticks=300)
    return session


def _one_agent(config: ForagingConfig | None) -> ForagingConfig:
    return dataclasses.replace(config or ForagingConfig(), n_agents=1, layout=None)


def train_harvest(
    library: Mapping[str, HFA], seed: int = 0, *, episodes: int = 8,
    error_rate: float = 0.0, config: ForagingConfig | None = None, log_dir=None,
) -> TrainingSession:
    """harvest: go-to bound to nearest-food, load-food, done; features food-below-me
    and food-stored-in-me. Corner cases rotate through the episodes: empty, partly
    loaded, already full, and patches too small to fill up at one."""
    cfg = _one_agent(config)
    rng = np.random.default_rng([seed, 2])
    session = TrainingSession(
        "harvest", [("go-to", {"A": "nearest-food"}), "load-food"],
        ["food-below-me", "food-stored-in-me"], library=library,
        description="Go to the nearest food and load until full; done when full.",
        **_session_kwargs(log_dir, "harvest"),
    )
    demo = Harvest(cfg.capacity, error_rate=error_rate, seed=int(rng.integers(2**31)))
    for k, s in enumerate(_seeds(rng, episodes)):
        case = k % 4
        world_cfg = cfg
        if case == 3:  # the patch runs dry before the agent is full
            lay = draw_layout(cfg, np.random.default_rng(s))
            small = tuple((x, y, float(max(1, cfg.capacity // 2)))
                          for x, y, _ in lay.patches)
            world_cfg = dataclasses.replace(cfg, layout=Layout(
                station=lay.station, patches=small, obstacles=lay.obstacles,
                waypoints=lay.waypoints))
        stored = {0: 0, 1: cfg.capacity // 2, 2: cfg.capacity, 3: 0}[case]

        def setup(w: ForagingWorld, stored=stored) -> None:
            w.place(0, stored=stored)

        run_episode(session, ForagingWorld(world_cfg), demo, seed=s, setup=setup,
                    max_ticks=800)
    return session


def train_deposit(
    library: Mapping[str, HFA], seed: int = 0, *, episodes: int = 6,
    error_rate: float = 0.0, config: ForagingConfig | None = None, log_dir=None,
) -> TrainingSession:
    """deposit: go-to bound to station, unload-food, done; features food-stored-in-me
    and distance-to(station). Corner case: already empty (done at once)."""
    cfg = _one_agent(config)
    rng = np.random.default_rng([seed, 3])
    session = TrainingSession(
        "deposit", [("go-to", {"A": "station"}), "unload-food"],
        ["food-stored-in-me", "distance-to(station)"], library=library,
        description="Go to the station and unload; done when empty.",
        **_session_kwargs(log_dir, "deposit"),
    )
    demo = Deposit(cfg.station_radius, error_rate=error_rate,
                   seed=int(rng.integers(2**31)))
    world = ForagingWorld(cfg)
    for k, s in enumerate(_seeds(rng, episodes)):
        stored = [cfg.capacity, 0, max(1, cfg.capacity // 2)][k % 3]

        def setup(w: ForagingWorld, stored=stored) -> None:
            w.place(0, stored=stored)

        run_episode(session, world, demo, seed=s, setup=setup, max_ticks=400)
    return session


def train_forage(
    library: Mapping[str, HFA], seed: int = 0, *, episodes: int = 2,
    error_rate: float = 0.0, config: ForagingConfig | None = None, log_dir=None,
    trips: int = 2,
) -> TrainingSession:
    """forage: harvest and deposit, cycled on their done flags; no other feature."""
    cfg = _one_agent(config)
    rng = np.random.default_rng([seed, 4])
    session = TrainingSession(
        "forage", ["harvest", "deposit"], [], library=library,
        description="Harvest until full, deposit, repeat.",
        **_session_kwargs(log_dir, "forage"),
    )
    demo = Forage(error_rate=error_rate, seed=int(rng.integers(2**31)))
    world = ForagingWorld(cfg)
    goal = trips * cfg.capacity

    def enough(w: ForagingWorld) -> bool:
        return w.food_ledger()["deposited"] >= goal

    for s in _seeds(rng, episodes):
        run_episode(session, world, demo, seed=s, max_ticks=3000, stop_on_done=False,
                    stop=enough)
    return session


def train_forage_hierarchy(
    seed: int = 0, *, budget: Budget | None = None, error_rate: float = 0.0,
    config: ForagingConfig | None = None, log_dir=None,
    progress: Callable[[str], None] | None = None,
) -> Library:
    """go-to, harvest, deposit and forage, each trained on the ones before it."""
    b = budget or Budget()
    say = progress or (lambda _msg: None)
    lib = Library()
    kw = {"error_rate": error_rate, "config": config, "log_dir": log_dir}
    say("go-to")
    lib.add(train_go_to(seed, episodes=b.go_to, **kw).train())
    say("harvest")
    lib.add(train_harvest(lib, seed, episodes=b.harvest, **kw).train())
    say("deposit")
    lib.add(train_deposit(lib, seed, episodes=b.deposit, **kw).train())
    say("forage")
    lib.add(train_forage(lib, seed, episodes=b.forage, **kw).train())
    return lib


#: The shipped library's behaviors, in training order.
SHIPPED = ("go-to", "harvest", "deposit", "forage")


def build_library(
    seed: int = 0, out: str | Path | None = None, *,
    progress: Callable[[str], None] | None = None,
) -> Library:
    """Train every shipped behavior from its scripted demonstrator, deterministically
    from ``seed``, and save the library to ``out`` (default: the repository's or the
    installed package's ``library/`` folder)."""
    lib = train_forage_hierarchy(seed, progress=progress)
    target = Path(out) if out is not None else default_library_path()
    lib.save(target)
    return lib
