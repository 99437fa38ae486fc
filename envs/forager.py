"""Scripted policies: the hand-coded forager (the baseline learned behaviors are
measured against, and the demonstrator that trains them) and a random policy.

Both are written against the column table and action names only, so they run on any
world that offers the foraging columns, and act on all agents at once::

    forager = HandCodedForager(world.columns, world.actions, capacity=5)
    forager.reset(world.n_agents)
    obs = world.reset(seed=0)
    while ...:
        obs, rewards, *_ = world.step(forager.act(obs))
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from hfa_marl.errors import GroundingError

__all__ = ["DEPOSIT", "HARVEST", "HandCodedForager", "RandomPolicy"]

#: Values of :attr:`HandCodedForager.mode`.
HARVEST, DEPOSIT = 0, 1

_COLUMNS = (
    "angle-to(station)",
    "inside-station",
    "distance-to(nearest-food)",
    "angle-to(nearest-food)",
    "food-below-me",
    "food-stored-in-me",
)
_ACTIONS = (
    "forward",
    "rotate-left",
    "rotate-right",
    "load-food",
    "unload-food",
    "idle",
)


class HandCodedForager:
    """Go to the nearest food, load until full (or, if the patch empties first, go to
    the next nearest food), go to the station, unload until empty; repeat.

    Each agent has a mode (:data:`HARVEST` until full, then :data:`DEPOSIT` until
    empty). Steering is bang-bang: rotate toward the target while
    ``|angle| > turn_rate / 2``, else go forward. ``no_food_distance``, if given, is
    the world's ``distance-to(nearest-food)`` sentinel: when no food is left an agent
    carrying some goes to deposit it, and an empty one idles. Without it agents keep
    "harvesting" (straight ahead, the sentinel's angle being 0).

    Obstacles: when the world offers ``range-ahead`` and ``range-ahead-right``, an
    agent about to go forward with ``range-ahead < avoid_range`` rotates left instead,
    and one about to rotate right toward its target with ``range-ahead-right <
    2 * avoid_range`` goes forward instead: it works its way round an obstacle keeping
    it on its right. In an open arena this (almost) never fires, because targets lie
    well inside the walls. ``avoid_range=None`` turns it off.
    """

    def __init__(
        self,
        columns: Sequence[str],
        actions: Sequence[str],
        capacity: int,
        turn_rate: float = math.pi / 8,
        no_food_distance: float | None = None,
        avoid_range: float | None = 1.5,
    ) -> None:
        columns = list(columns)
        missing = [c for c in _COLUMNS if c not in columns]
        if missing:
            raise GroundingError(
                f"HandCodedForager needs columns {missing}, which the world does not "
                f"offer; it offers: {columns}"
            )
        missing = [a for a in _ACTIONS if a not in actions]
        if missing:
            raise GroundingError(
                f"HandCodedForager needs actions {missing}; the world offers "
                f"{list(actions)}"
            )
        self._col = {c: columns.index(c) for c in _COLUMNS}
        self._act = {a: list(actions).index(a) for a in _ACTIONS}
        self.capacity = capacity
        self.turn_rate = turn_rate
        self.no_food_distance = no_food_distance
        self.avoid_range = avoid_range
        rays = ("range-ahead", "range-ahead-right")
        self._rays = (
            tuple(columns.index(r) for r in rays)
            if all(r in columns for r in rays)
            else None
        )
        self.mode = np.zeros(0, dtype=np.int8)

    def reset(self, n_agents: int) -> None:
        """Every agent starts harvesting (an agent already full switches to
        depositing on its first tick)."""
        self.mode = np.full(n_agents, HARVEST, dtype=np.int8)

    def act(self, obs: np.ndarray) -> np.ndarray:
        """One action index per agent for observations ``obs`` (n, d)."""
        obs = np.asarray(obs)
        if len(self.mode) != len(obs):
            raise ValueError(
                f"HandCodedForager was reset for {len(self.mode)} agents but got "
                f"observations for {len(obs)}; call reset(n_agents)."
            )
        col, act = self._col, self._act
        stored = obs[:, col["food-stored-in-me"]]
        empty = stored <= 0
        full = stored >= self.capacity
        if self.no_food_distance is not None:
            no_food = obs[:, col["distance-to(nearest-food)"]] >= self.no_food_distance
        else:
            no_food = np.zeros(len(obs), dtype=bool)
        depositing = np.where(self.mode == DEPOSIT, ~empty, full | (no_food & ~empty))
        self.mode = depositing.astype(np.int8)
        angle = np.where(
            depositing,
            obs[:, col["angle-to(station)"]],
            obs[:, col["angle-to(nearest-food)"]],
        )
        half = self.turn_rate / 2
        steer = np.where(
            angle > half,
            act["rotate-left"],
            np.where(angle < -half, act["rotate-right"], act["forward"]),
        )
        if self.avoid_range is not None and self._rays is not None:
            ahead = obs[:, self._rays[0]]
            ahead_right = obs[:, self._rays[1]]
            hug = (steer == act["rotate-right"]) & (ahead_right < 2 * self.avoid_range)
            steer[hug] = act["forward"]
            blocked = (steer == act["forward"]) & (ahead < self.avoid_range)
            steer[blocked] = act["rotate-left"]
        loading = obs[:, col["food-below-me"]] > 0  # harvesting means not full
        unloading = obs[:, col["inside-station"]] > 0.5
        out = np.where(
            depositing,
            np.where(unloading, act["unload-food"], steer),
            np.where(loading, act["load-food"], steer),
        )
        out[~depositing & no_food] = act["idle"]
        return out.astype(np.intp)


class RandomPolicy:
    """Uniformly random actions from its own seeded generator."""

    def __init__(self, n_actions: int, seed: int | None = None) -> None:
        self.n_actions = n_actions
        self.rng = np.random.default_rng(seed)

    def reset(self, n_agents: int) -> None:
        """Nothing to reset; present so scripted policies are interchangeable."""

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.rng.integers(0, self.n_actions, size=len(obs), dtype=np.intp)
