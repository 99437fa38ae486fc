"""Demonstrators: who chooses the behavior while a session records.

Two kinds share one interface, :meth:`Demonstrator.choose`, which the session calls
once a tick (after the current behavior has ticked, so the done flag a child just
raised is visible) and which answers a state name when a key is pressed, else None:

- :class:`ScriptedDemonstrator` stands in for a person: it looks at the features,
  decides what it wants, and presses a key only when its wish differs from what the
  agent is doing, optionally pressing a wrong key at a given rate (seeded).
- :class:`KeyboardDemonstrator` is a person: the interactive trainer queues the keys
  they press and the session takes them one a tick.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Mapping, Sequence

import numpy as np


class Demonstrator(ABC):
    """Chooses the demonstrated HFA's next state, or None to leave it as it is."""

    @abstractmethod
    def choose(
        self, features: Mapping[str, float], current: str, done: bool,
        upcoming: str | None = None,
    ) -> str | None:
        """``features``: every world column by name; ``current``: the state the agent
        is in; ``done``: the done flag its current child raised (False if atomic);
        ``upcoming``: while a learned HFA runs, the state it is about to go to."""

    def reset(self) -> None:  # noqa: B027 - optional hook
        """A new episode begins."""


class ScriptedDemonstrator(Demonstrator):
    """A stand-in for a person, written as :meth:`want` (the wish at each tick).

    ``error_rate`` is the chance that a key press picks a wrong state (uniformly among
    the others in ``choices``); the demonstrator then sees the agent doing the wrong
    thing and presses the right key on a later tick, as a person would.
    """

    #: States the demonstrator may press (the session's states, minus start).
    choices: Sequence[str] = ()

    def __init__(self, *, error_rate: float = 0.0, seed: int | None = None):
        if not 0.0 <= error_rate < 1.0:
            raise ValueError(
                f"The 'error_rate' parameter must be a float in [0, 1). "
                f"Got {error_rate!r} instead."
            )
        self.error_rate = error_rate
        self.rng = np.random.default_rng(seed)
        #: True while watching a learned HFA: press only when what it is about to do
        #: is not :meth:`acceptable` (a person lets harmless differences go)
        self.correcting = False
        self.presses = 0
        self.mistakes = 0

    @abstractmethod
    def want(self, features: Mapping[str, float], current: str, done: bool) -> str:
        """The state the demonstrator wants the agent in now."""

    def acceptable(self, features: Mapping[str, float], state: str, wish: str) -> bool:
        """Whether ``state`` is good enough when the wish is ``wish`` (while
        correcting). By default only the wish itself is."""
        return state == wish

    def choose(
        self, features: Mapping[str, float], current: str, done: bool,
        upcoming: str | None = None,
    ) -> str | None:
        wish = self.want(features, current, done)
        # watching a learned HFA, judge what it is about to do
        target = current if upcoming is None else upcoming
        if wish == target:
            return None
        if self.correcting and self.acceptable(features, target, wish):
            return None
        self.presses += 1
        if self.error_rate and self.rng.random() < self.error_rate:
            wrong = [c for c in self.choices if c not in (wish, current)]
            if wrong:
                self.mistakes += 1
                return str(wrong[int(self.rng.integers(len(wrong)))])
        return wish


class KeyboardDemonstrator(Demonstrator):
    """Key presses queued by a user interface, taken one a tick."""

    def __init__(self) -> None:
        self.pending: deque[str] = deque()

    def press(self, state: str) -> None:
        self.pending.append(state)

    def choose(
        self, features: Mapping[str, float], current: str, done: bool,
        upcoming: str | None = None,
    ) -> str | None:
        return self.pending.popleft() if self.pending else None

    def reset(self) -> None:
        self.pending.clear()
