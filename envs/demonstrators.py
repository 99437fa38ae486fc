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

    def __init__(
        self,
        target: str,
        *,
        turn_rate: float = math.pi / 8,
        arrive: float = ARRIVE,
        **kw,
    ):
        super().__init__(**kw)
        self.target, self.tol, self.arrive = target, 0.75 * turn_rate, arrive

    def acceptable(self, f: Mapping[str, float], state: str, wish: str) -> bool:
        """While correcting: turning toward A, or going forward roughly at it, is
        fine; what matters is turning away, stopping early, or never stopping."""
        a = f[f"angle-to({self.target})"]
        if wish == "done" or state == "done":
            return state == wish
        if state == "forward":
            return abs(a) < 2 * self.tol
        if state == "rotate-left":
            return a > 0.25 * self.tol
        if state == "rotate-right":
            return a < -0.25 * self.tol
        return False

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
    """Keep a wall (or an obstacle) on the right: turn left when something is ahead
    or closing in ahead-right, turn right when the wall falls away, go straight in
    the open until something is found. Along the arena's walls this runs
    counter-clockwise; round an obstacle, clockwise."""

    choices = ("forward", "rotate-left", "rotate-right")

    def __init__(
        self,
        *,
        sensor_range: float = 20.0,
        front: float = 6.0,
        close: float = 4.0,
        far: float = 8.0,
        **kw,
    ):
        super().__init__(**kw)
        self.range, self.front, self.close, self.far = sensor_range, front, close, far

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        ahead, right, ahead_right = (
            f["range-ahead"],
            f["range-right"],
            f["range-ahead-right"],
        )
        if ahead < self.front or ahead_right < self.close:
            return "rotate-left"
        if right >= self.range and ahead_right >= self.range:
            return "forward"  # nothing in sight: go and find a wall
        if right > self.far and ahead_right > self.far + 1:
            return "rotate-right"
        return "forward"


class Orbit(ScriptedDemonstrator):
    """Circle the target A at radius ``radius``: counter-clockwise with A on the left
    (``side=+1``) or clockwise with A on the right (``side=-1``). The wanted bearing
    of A is 90 degrees to that side, less when farther out, so the agent spirals in
    onto the circle."""

    choices = ("rotate-left", "rotate-right", "forward")

    def __init__(
        self,
        target: str,
        side: int,
        *,
        radius: float = 8.0,
        turn_rate: float = math.pi / 8,
        **kw,
    ):
        super().__init__(**kw)
        self.target, self.side, self.radius = target, side, radius
        self.tol = 0.75 * turn_rate

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        d = f[f"distance-to({self.target})"]
        a = f[f"angle-to({self.target})"]
        bearing = np.clip(
            math.pi / 2 - 0.15 * (d - self.radius), math.pi / 6, 5 * math.pi / 6
        )
        err = (a - self.side * bearing + math.pi) % (2 * math.pi) - math.pi
        if err > self.tol:
            return "rotate-left"
        if err < -self.tol:
            return "rotate-right"
        return "forward"


class FigureEight(ScriptedDemonstrator):
    """Circle A counter-clockwise until B is dead ahead, then circle B clockwise until
    A is dead ahead, and so on: the crossing tangents draw an eight."""

    choices = ("orbit-left", "orbit-right")

    def __init__(self, a: str, b: str, *, radius: float = 8.0, **kw):
        super().__init__(**kw)
        self.a, self.b, self.radius = a, b, radius

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        near = 1.6 * self.radius
        if current == "orbit-left":
            if (
                abs(f[f"angle-to({self.b})"]) < 0.2
                and f[f"distance-to({self.a})"] < near
            ):
                return "orbit-right"
            return current
        if current == "orbit-right":
            if (
                abs(f[f"angle-to({self.a})"]) < 0.2
                and f[f"distance-to({self.b})"] < near
            ):
                return "orbit-left"
            return current
        return "orbit-left"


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
    max_corrections: int | None = None,
) -> int:
    """One demonstrated episode of ``agent`` (the other agents idle). Ends when the
    demonstrated HFA has performed ``done``, ``stop(world)`` holds, or ``max_ticks``.
    While the session is autonomous the demonstrator acts as the trainer watching
    the learned HFA: it presses a key (a correction) when the HFA is about to do
    something it does not want, until the session holds ``max_corrections``.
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
    while ticks < max_ticks:
        ticks += 1
        row = obs[agent]
        named = dict(zip(cols, row.tolist(), strict=True))

        def choice(done: bool, named=named) -> str | None:
            # while autonomous, the trainer judges what the HFA is about to do
            if (
                max_corrections is not None
                and len(session.corrections) >= max_corrections
            ):
                return None
            return demonstrator.choose(
                named, session.current, done, upcoming=session.upcoming
            )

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


@dataclass(frozen=True)
class Episode:
    """One situation to demonstrate in: a world, its reset seed, the session's
    binding, how to set the agent up, and when the episode ends."""

    world: ForagingWorld
    seed: int
    bind: Mapping[str, str] | None = None
    setup: Callable[[ForagingWorld], None] | None = None
    max_ticks: int = 400
    stop_on_done: bool = True
    stop: Callable[[ForagingWorld], bool] | None = None


@dataclass
class Lesson:
    """How one behavior is taught: its session, its demonstrator, and a generator of
    episodes (training and correction episodes come from the same generator, with
    different random streams)."""

    session: TrainingSession
    demonstrator: ScriptedDemonstrator
    episodes: Callable[[np.random.Generator, int], list[Episode]]

    def teach(self, rng: np.random.Generator, n: int) -> TrainingSession:
        for ep in self.episodes(rng, n):
            run(self.session, self.demonstrator, ep)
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
        for ep in self.episodes(rng, n):
            if len(s.corrections) >= max_corrections:
                break
            run(s, trainer, ep, max_corrections=max_corrections)
        s.demonstrate()
        return len(s.corrections) - before


def run(
    session: TrainingSession,
    demonstrator: Demonstrator,
    ep: Episode,
    max_corrections: int | None = None,
) -> int:
    return run_episode(
        session,
        ep.world,
        demonstrator,
        seed=ep.seed,
        bind=ep.bind,
        setup=ep.setup,
        max_ticks=ep.max_ticks,
        stop_on_done=ep.stop_on_done,
        stop=ep.stop,
        max_corrections=max_corrections,
    )


def _seeds(rng: np.random.Generator, n: int) -> list[int]:
    return [int(s) for s in rng.integers(0, 2**31 - 1, size=n)]


def _log(log_dir: str | Path | None, name: str) -> Path | None:
    return None if log_dir is None else Path(log_dir) / f"{name}.jsonl"


def _holding(stored: int) -> Callable[[ForagingWorld], None]:
    """An episode setup: the agent starts with ``stored`` units (a corner case)."""

    def setup(w: ForagingWorld) -> None:
        w.place(0, stored=stored)

    return setup


def _one_agent(config: ForagingConfig | None) -> ForagingConfig:
    return dataclasses.replace(config or ForagingConfig(), n_agents=1, layout=None)


def go_to_lesson(
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir=None,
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

    def episodes(rng: np.random.Generator, n: int) -> list[Episode]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            setup = None
            if k % 5 == 4:  # corner case: already at the marker

                def setup(w: ForagingWorld, s=s) -> None:
                    off = np.random.default_rng(s).uniform(-1, 1, 2)
                    w.place(
                        0, position=np.clip(w.waypoints[0] + off, 0, cfg.arena_size)
                    )

            out.append(Episode(world, s, {"A": "waypoint-1"}, setup, 300))
        return out

    demo = GoTo("waypoint-1", turn_rate=cfg.turn_rate, error_rate=error_rate, seed=seed)
    return Lesson(session, demo, episodes)


def harvest_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir=None,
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

    def episodes(rng: np.random.Generator, n: int) -> list[Episode]:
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
            out.append(Episode(world, s, None, _holding(stored), 800))
        return out

    return Lesson(
        session, Harvest(cfg.capacity, error_rate=error_rate, seed=seed), episodes
    )


def deposit_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir=None,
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

    def episodes(rng: np.random.Generator, n: int) -> list[Episode]:
        out = []
        for k, s in enumerate(_seeds(rng, n)):
            stored = [cfg.capacity, 0, max(1, cfg.capacity // 2)][k % 3]
            out.append(Episode(world, s, None, _holding(stored), 400))
        return out

    return Lesson(
        session, Deposit(cfg.station_radius, error_rate=error_rate, seed=seed), episodes
    )


def forage_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir=None,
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

    def episodes(rng: np.random.Generator, n: int) -> list[Episode]:
        return [
            Episode(world, s, None, None, 3000, False, enough) for s in _seeds(rng, n)
        ]

    return Lesson(session, Forage(error_rate=error_rate, seed=seed), episodes)


def wall_follow_lesson(
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir=None,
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

    def episodes(rng: np.random.Generator, n: int) -> list[Episode]:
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
            out.append(Episode(world, s, None, None, 500, False, None))
        return out

    demo = WallFollow(sensor_range=cfg.sensor_range, error_rate=error_rate, seed=seed)
    return Lesson(session, demo, episodes)


def orbit_lesson(
    side: int,
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir=None,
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

    def episodes(rng: np.random.Generator, n: int) -> list[Episode]:
        # short episodes from everywhere: the approach from every bearing matters
        # more than many laps of the circle
        return [
            Episode(world, s, {"A": "waypoint-1"}, None, 100, False, None)
            for s in _seeds(rng, n)
        ]

    demo = Orbit(
        "waypoint-1", side, turn_rate=cfg.turn_rate, error_rate=error_rate, seed=seed
    )
    return Lesson(session, demo, episodes)


def figure_eight_lesson(
    library: Mapping[str, HFA],
    *,
    error_rate: float = 0.0,
    seed: int = 0,
    config: ForagingConfig | None = None,
    log_dir=None,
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

    def episodes(rng: np.random.Generator, n: int) -> list[Episode]:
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
                Episode(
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
    return Lesson(session, demo, episodes)


def train_go_to(seed: int = 0, *, episodes: int = 10, **kw) -> TrainingSession:
    return go_to_lesson(seed=seed, **kw).teach(
        np.random.default_rng([seed, 1]), episodes
    )


def train_harvest(
    library: Mapping[str, HFA], seed: int = 0, *, episodes: int = 8, **kw
) -> TrainingSession:
    return harvest_lesson(library, seed=seed, **kw).teach(
        np.random.default_rng([seed, 2]), episodes
    )


def train_deposit(
    library: Mapping[str, HFA], seed: int = 0, *, episodes: int = 6, **kw
) -> TrainingSession:
    return deposit_lesson(library, seed=seed, **kw).teach(
        np.random.default_rng([seed, 3]), episodes
    )


def train_forage(
    library: Mapping[str, HFA], seed: int = 0, *, episodes: int = 2, **kw
) -> TrainingSession:
    return forage_lesson(library, seed=seed, **kw).teach(
        np.random.default_rng([seed, 4]), episodes
    )


LESSONS = (
    ("go-to", "go_to"),
    ("harvest", "harvest"),
    ("deposit", "deposit"),
    ("forage", "forage"),
)


def forage_curriculum(
    seed: int = 0,
    *,
    budget: Budget | None = None,
    error_rate: float = 0.0,
    config: ForagingConfig | None = None,
    log_dir=None,
    progress: Callable[[str], None] | None = None,
) -> tuple[Library, dict[str, Lesson]]:
    """Teach go-to, harvest, deposit and forage bottom-up, each on the ones before it;
    returns the library and the lessons (their sessions hold the examples)."""
    b = budget or Budget()
    say = progress or (lambda _msg: None)
    lib = Library()
    kw = {"error_rate": error_rate, "config": config, "log_dir": log_dir}
    makers = {
        "go-to": lambda: go_to_lesson(seed=seed, **kw),
        "harvest": lambda: harvest_lesson(lib, seed=seed, **kw),
        "deposit": lambda: deposit_lesson(lib, seed=seed, **kw),
        "forage": lambda: forage_lesson(lib, seed=seed, **kw),
    }
    lessons = {}
    for k, (name, field_name) in enumerate(LESSONS, 1):
        say(name)
        lesson = makers[name]()
        lesson.teach(np.random.default_rng([seed, k]), getattr(b, field_name))
        lib.add(lesson.session.train())
        lessons[name] = lesson
    return lib, lessons


def train_forage_hierarchy(seed: int = 0, **kw) -> Library:
    """go-to, harvest, deposit and forage, each trained on the ones before it."""
    return forage_curriculum(seed, **kw)[0]


def correct_hierarchy(
    lessons: Mapping[str, Lesson],
    corrections: int,
    *,
    unlearn: bool,
    seed: int = 0,
    episodes: int = 10,
) -> tuple[Library, int]:
    """The trainer watches each learned behavior, bottom-up, and corrects it (an
    error-free scripted demonstrator of the same behavior), until ``corrections``
    have been made in all; each behavior is retrained and the library rebuilt on the
    corrected children. Returns the new library and the corrections made."""
    lib = Library()
    made = 0
    for k, (name, _) in enumerate(LESSONS, 1):
        lesson = lessons[name]
        lesson.session.use_library(lib)
        trainer = _clean(lesson.demonstrator)
        # the budget is shared out evenly, bottom-up, what one leaves passing on
        share = -(-(corrections - made) // (len(LESSONS) - k + 1))
        if share > 0:
            made += lesson.correct(
                np.random.default_rng([seed, 100 + k]),
                episodes,
                trainer,
                share + len(lesson.session.corrections),
                unlearn=unlearn,
            )
        lib.add(lesson.session.train())
    return lib, made


def _clean(demo: ScriptedDemonstrator) -> ScriptedDemonstrator:
    """The same demonstrator without mistakes: the trainer correcting knows better."""
    import copy

    clean = copy.copy(demo)
    clean.error_rate = 0.0
    clean.correcting = True
    return clean


def train_navigation(
    seed: int = 0, *, episodes: int = 8, progress: Callable[[str], None] | None = None
) -> Library:
    """wall-follow, circumnavigate, orbit-left, orbit-right and figure-eight."""
    say = progress or (lambda _msg: None)
    lib = Library()
    steps = [
        ("wall-follow", lambda: wall_follow_lesson(seed=seed)),
        ("circumnavigate", lambda: wall_follow_lesson(seed=seed, obstacle=True)),
        ("orbit-left", lambda: orbit_lesson(+1, seed=seed)),
        ("orbit-right", lambda: orbit_lesson(-1, seed=seed)),
        ("figure-eight", lambda: figure_eight_lesson(lib, seed=seed)),
    ]
    for k, (name, make) in enumerate(steps, 10):
        say(name)
        n = 3 * episodes if name.startswith("orbit") else episodes
        lesson = make()
        lesson.teach(np.random.default_rng([seed, k]), n)
        if name == "figure-eight":
            # demonstrations only show where to switch, never where to keep circling
            # near A (a default is recorded only on entry): the trainer watches the
            # learned eight and corrects it, as the paper's trainers did
            # (plain corrections: these demonstrations had no mistakes to unlearn)
            lesson.correct(
                np.random.default_rng([seed, k, 1]),
                2 * episodes,
                _clean(lesson.demonstrator),
                80,
                unlearn=False,
            )
        lib.add(lesson.session.train())
    return lib


#: The shipped library's behaviors, in training order.
SHIPPED = (
    "go-to",
    "harvest",
    "deposit",
    "forage",
    "forage-team",
    "wall-follow",
    "circumnavigate",
    "orbit-left",
    "orbit-right",
    "figure-eight",
)


def build_library(
    seed: int = 0,
    out: str | Path | None = None,
    *,
    progress: Callable[[str], None] | None = None,
) -> Library:
    """Train every shipped behavior from its scripted demonstrator, deterministically
    from ``seed``, and save the library to ``out`` (default: the repository's or the
    installed package's ``library/`` folder)."""
    from hfa_marl.envs.coach import train_team_controller

    say = progress or (lambda _msg: None)
    lib = train_forage_hierarchy(seed, progress=progress)
    say("forage-team")
    lib.add(train_team_controller(lib, seed))
    for b in train_navigation(seed, progress=progress).values():
        lib.add(b)
    target = Path(out) if out is not None else default_library_path()
    lib.save(target)
    return lib
