"""Scripted demonstrators of the foraging world: stand-ins for a person at the keys.

Each one reads the world's columns (everything a person sees on screen, not only the
features the HFA selects), decides which state it wants, and presses a key when that
differs from what the agent is doing (see
:class:`~hfa_marl.demonstrators.ScriptedDemonstrator`). They are policies only: the
episode loop that runs them is :mod:`hfa_marl.envs.episodes`, the lessons that use
them to train the library's behaviors are in :mod:`hfa_marl.envs.lessons`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from hfa_marl.demonstrators import ScriptedDemonstrator

__all__ = [
    "ARRIVE",
    "GROUP_CHOICES",
    "Aggregate",
    "CrowdForager",
    "Deposit",
    "Disperse",
    "FigureEight",
    "Forage",
    "GoTo",
    "GoToCrowd",
    "GroupPolicy",
    "Harvest",
    "Orbit",
    "WallFollow",
    "aggregate_rule",
    "disperse_rule",
    "give_way",
]


#: go-to raises done within this distance of its target: inside every patch and the
#: station with the default radii, so loading and unloading work where it stops.
ARRIVE = 2.0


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


# ----------------------------------------------------------- group behaviors
#
# Behaviors that only mean something among other agents. Each rule is written once,
# vectorized over numpy arrays of the world's columns: the scripted demonstrator
# applies it to the one demonstrated agent's row, and the hand-coded group policy
# (the study's yardstick, benchmarks/group_training.py) to every agent at once. They
# read the crowd senses of a world with ``sense_agents=True``.

#: disperse: the distance to the nearest agent a dispersed agent wants (the study's
#: metric caps the nearest-neighbour distance there).
SPACING = 5.0
#: aggregate: no nearer than this to the nearest agent (closer is piling up) ...
GAP = 2.0
#: ... and within this of the crowd's centroid (else it walks into the crowd).
CROWD_NEAR = 3.0
#: disperse: a wall (or obstacle) this close ahead turns the agent.
WALL = 3.0
#: forage-crowd: this many agents within the crowd radius make a crowd ...
CROWDED = 4
#: ... in which an agent waits a tick with this probability.
BACKOFF = 0.3
GROUP_CHOICES = ("rotate-left", "rotate-right", "forward", "idle")
_RL, _RR, _FW, _ID = range(4)


def _away(angle: np.ndarray) -> np.ndarray:
    """Steer away from a bearing: forward once it is behind (outside +-135
    degrees), else turn the other way."""
    return np.where(np.abs(angle) > 0.75 * math.pi, _FW, np.where(angle >= 0, _RR, _RL))


def _toward(angle: np.ndarray, tol: float) -> np.ndarray:
    return np.where(angle > tol, _RL, np.where(angle < -tol, _RR, _FW))


def disperse_rule(
    nearest: np.ndarray,
    angle: np.ndarray,
    ahead: np.ndarray,
    *,
    spacing: float = SPACING,
    wall: float = WALL,
) -> np.ndarray:
    """disperse, as indices into :data:`GROUP_CHOICES`: idle once the nearest agent
    is ``spacing`` away; else turn left from a wall ahead, else turn away from the
    nearest agent and go forward once it is behind."""
    out = _away(np.asarray(angle))
    out = np.where(np.asarray(ahead) < wall, _RL, out)
    return np.where(np.asarray(nearest) >= spacing, _ID, out)


def aggregate_rule(
    nearest: np.ndarray,
    angle: np.ndarray,
    near_me: np.ndarray,
    crowd: np.ndarray,
    crowd_angle: np.ndarray,
    *,
    gap: float = GAP,
    crowd_near: float = CROWD_NEAR,
    turn_rate: float = math.pi / 8,
) -> np.ndarray:
    """aggregate, as indices into :data:`GROUP_CHOICES`: back off from an agent
    nearer than ``gap``; with nobody within the crowd radius, go to the nearest
    agent; farther than ``crowd_near`` from the crowd's centroid, go to it; else
    stay (idle)."""
    tol = 0.75 * turn_rate
    out = np.where(
        np.asarray(crowd) > crowd_near, _toward(np.asarray(crowd_angle), tol), _ID
    )
    out = np.where(np.asarray(near_me) < 0.5, _toward(np.asarray(angle), tol), out)
    return np.where(np.asarray(nearest) < gap, _away(np.asarray(angle)), out)


def give_way(
    near_me: np.ndarray,
    draw: np.ndarray,
    *,
    crowded: float = CROWDED,
    backoff: float = BACKOFF,
) -> np.ndarray:
    """forage-crowd's traffic rule, a random back-off: in a crowd (at least
    ``crowded`` other agents within the crowd radius) stand still this tick with
    probability ``backoff`` (``draw``: uniform [0, 1) numbers, one an agent). Bodies
    that all push at once lock (two moves that would overlap are both undone, every
    tick the same); agents that sometimes wait let the others through."""
    return (np.asarray(near_me) >= crowded) & (np.asarray(draw) < backoff)


class _GroupRule(ScriptedDemonstrator):
    choices = GROUP_CHOICES

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        return GROUP_CHOICES[int(self.rule(f))]


class Disperse(_GroupRule):
    """Spread out from a tight cluster (:func:`disperse_rule`)."""

    def __init__(self, *, spacing: float = SPACING, wall: float = WALL, **kw):
        super().__init__(**kw)
        self.spacing, self.wall = spacing, wall

    def rule(self, f: Mapping[str, float]) -> int:
        return int(
            disperse_rule(
                np.float64(f["distance-to(nearest-agent)"]),
                np.float64(f["angle-to(nearest-agent)"]),
                np.float64(f["range-ahead"]),
                spacing=self.spacing,
                wall=self.wall,
            )
        )


class Aggregate(_GroupRule):
    """Come together and stay together without piling up
    (:func:`aggregate_rule`)."""

    def __init__(
        self,
        *,
        gap: float = GAP,
        crowd_near: float = CROWD_NEAR,
        turn_rate: float = math.pi / 8,
        **kw,
    ):
        super().__init__(**kw)
        self.gap, self.crowd_near, self.turn_rate = gap, crowd_near, turn_rate

    def rule(self, f: Mapping[str, float]) -> int:
        return int(
            aggregate_rule(
                np.float64(f["distance-to(nearest-agent)"]),
                np.float64(f["angle-to(nearest-agent)"]),
                np.float64(f["agents-near-me"]),
                np.float64(f["distance-to(crowd)"]),
                np.float64(f["angle-to(crowd)"]),
                gap=self.gap,
                crowd_near=self.crowd_near,
                turn_rate=self.turn_rate,
            )
        )


class GoToCrowd(GoTo):
    """go-to among bodies: :class:`GoTo`, but in a crowd wait (idle) a tick at
    random (:func:`give_way`). Its draws come from its own generator (``seed``)."""

    choices = ("rotate-left", "rotate-right", "forward", "idle", "done")

    def __init__(
        self,
        target: str,
        *,
        crowded: float = CROWDED,
        backoff: float = BACKOFF,
        seed: int | None = None,
        **kw,
    ):
        super().__init__(target, seed=seed, **kw)
        self.crowded, self.backoff = crowded, backoff
        self._draws = np.random.default_rng([0 if seed is None else seed, 77])

    def want(self, f: Mapping[str, float], current: str, done: bool) -> str:
        wish = super().want(f, current, done)
        if wish != "done" and bool(
            give_way(
                np.float64(f["agents-near-me"]),
                self._draws.random(),
                crowded=self.crowded,
                backoff=self.backoff,
            )
        ):
            return "idle"
        return wish


class GroupPolicy:
    """A hand-coded group rule on every agent at once (vectorized numpy): the
    yardstick a learned group behavior is measured against. ``rule`` is
    ``"disperse"`` or ``"aggregate"``; ``columns`` and ``actions`` are the
    world's."""

    def __init__(
        self, rule: str, columns: Sequence[str], actions: Sequence[str], **kw: float
    ) -> None:
        self.rule, self.kw = rule, kw
        self._c = {c: k for k, c in enumerate(columns)}
        self._a = np.array([list(actions).index(a) for a in GROUP_CHOICES])

    def reset(self, n_agents: int) -> None:
        pass

    def act(self, obs: np.ndarray) -> np.ndarray:
        c = self._c

        def col(name: str) -> np.ndarray:
            return obs[:, c[name]].astype(np.float64)

        near, ang = col("distance-to(nearest-agent)"), col("angle-to(nearest-agent)")
        if self.rule == "disperse":
            k = disperse_rule(near, ang, col("range-ahead"), **self.kw)
        else:
            k = aggregate_rule(
                near,
                ang,
                col("agents-near-me"),
                col("distance-to(crowd)"),
                col("angle-to(crowd)"),
                **self.kw,
            )
        return self._a[k]


class CrowdForager:
    """The hand-coded forager (:class:`~hfa_marl.envs.forager.HandCodedForager`)
    with go-to-crowd's give-way rule (a random back-off in a crowd, while moving:
    not while loading or unloading), on every agent at once; ``seed`` seeds its
    draws."""

    def __init__(
        self,
        columns: Sequence[str],
        actions: Sequence[str],
        capacity: int,
        *,
        crowded: float = CROWDED,
        backoff: float = BACKOFF,
        seed: int = 0,
        **kw,
    ) -> None:
        from hfa_marl.envs.forager import HandCodedForager

        self.base = HandCodedForager(columns, actions, capacity, **kw)
        self.capacity, self.crowded, self.backoff = capacity, crowded, backoff
        self.seed = seed
        self._c = {c: k for k, c in enumerate(columns)}
        self._idle = list(actions).index("idle")

    def reset(self, n_agents: int) -> None:
        self.base.reset(n_agents)
        self._rng = np.random.default_rng([self.seed, n_agents])

    def act(self, obs: np.ndarray) -> np.ndarray:
        out = self.base.act(obs)
        c = self._c
        stored = obs[:, c["food-stored-in-me"]]
        busy = ((obs[:, c["food-below-me"]] > 0) & (stored < self.capacity)) | (
            (obs[:, c["inside-station"]] > 0.5) & (stored > 0)
        )
        wait = give_way(
            obs[:, c["agents-near-me"]],
            self._rng.random(len(obs)),
            crowded=self.crowded,
            backoff=self.backoff,
        )
        out[wait & ~busy] = self._idle
        return out
