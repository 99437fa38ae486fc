"""The episode loop: one demonstrated episode, a tick at a time.

Every demonstration runs here: the lessons' scripted demonstrators
(:mod:`hfa_marl.envs.lessons`), the team coach (:mod:`hfa_marl.envs.coach`, on a
:class:`~hfa_marl.controllers.Team` world) and the person at the keys of the
interactive trainer (:mod:`hfa_marl.envs.trainer`, with a
:class:`~hfa_marl.demonstrators.KeyboardDemonstrator`). It needs nothing of a world
but the :class:`~hfa_marl.grounding.World` protocol (``columns``, ``actions``,
``n_agents``, ``reset``, ``observe``, ``step``)::

    situation = Situation(world, seed=3, bind={"A": "waypoint-1"}, max_ticks=300)
    ticks = demonstrate(session, situation, GoTo("waypoint-1"))

    demo = Demonstration(session, situation, keyboard)   # or step it yourself
    while demo.tick():
        ...                                              # draw, read keys

Each tick the demonstrated agent acts through ``session.act`` (the session records
the demonstrator's choices, or, while it is autonomous, the demonstrator's
corrections); the demonstrator is asked from inside the tick, once the current child
has taken its transitions, and sees every world column of the agent's row by name,
``session.current``, the child's done flag and, while autonomous, the learned
decision ``session.upcoming``. The other agents idle, or, with a situation's
``others`` (``"mirror"``, ``"learned"``, a behavior or ``(behavior, bindings)``, see
:mod:`hfa_marl.others`), the session moves them too: the group in the loop. Then
the world steps.
"""

from __future__ import annotations

import dataclasses
import enum
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from hfa_marl.demonstrators import Demonstrator
from hfa_marl.grounding import World
from hfa_marl.model import IDLE, START
from hfa_marl.training import TrainingSession

__all__ = ["Demonstration", "Ending", "Situation", "demonstrate", "holding"]


@dataclass(frozen=True)
class Situation:
    """One situation to demonstrate in: a world, its reset seed, the session's
    binding for the episode, how to set the agent up after the reset
    (``setup(world)``), and when the episode ends: after ``max_ticks`` ticks (None:
    no limit), once the demonstrated HFA has performed done (``stop_on_done``), or
    when ``stop(world)`` holds. ``others``: what the other agents do (None: they
    idle; else what :meth:`TrainingSession.start
    <hfa_marl.training.TrainingSession.start>` takes as ``others``: ``"mirror"``,
    ``"learned"``, a behavior or ``(behavior, bindings)``)."""

    world: World
    seed: int
    bind: Mapping[str, str] | None = None
    setup: Callable[[Any], None] | None = None
    max_ticks: int | None = 400
    stop_on_done: bool = True
    stop: Callable[[Any], bool] | None = None
    others: Any = None


class Ending(enum.Enum):
    """Why a demonstrated episode ended."""

    DONE = "done"  # the demonstrated HFA performed done (stop_on_done)
    GOAL = "goal"  # the situation's stop(world) held
    TERMINATED = "terminated"  # the world terminated the agent
    TRUNCATED = "truncated"  # the world's time limit
    MAX_TICKS = "max_ticks"  # the situation's max_ticks
    ENDED = "ended"  # ended from outside (Demonstration.end)


class Demonstration:
    """One demonstrated episode of ``agent`` in ``situation``, stepped by
    :meth:`tick`.

    Building it resets the world (``seed``, then ``setup``), the demonstrator, and
    starts the session's episode. ``max_corrections``: while the session is
    autonomous, the demonstrator (then the trainer watching the learned HFA) is no
    longer asked once the session holds that many corrections.

    Attributes: ``obs`` (the world's observations as the last action left them),
    ``ticks`` (ticks run), ``ending`` (an :class:`Ending` once the episode is over,
    else None).
    """

    def __init__(
        self,
        session: TrainingSession,
        situation: Situation,
        demonstrator: Demonstrator,
        agent: int = 0,
        max_corrections: int | None = None,
    ) -> None:
        self.session = session
        self.situation = situation
        self.demonstrator = demonstrator
        self.agent = agent
        self.max_corrections = max_corrections
        world = situation.world
        self.obs = world.reset(situation.seed)
        if situation.setup is not None:
            situation.setup(world)
            self.obs = world.observe()
        demonstrator.reset()
        session.start(world, agent, bind=situation.bind, others=situation.others)
        self._idle = world.actions.index(IDLE)
        self.ticks = 0
        self.ending: Ending | None = None

    @property
    def world(self) -> World:
        return self.situation.world

    @property
    def over(self) -> bool:
        return self.ending is not None

    def tick(self) -> bool:
        """One tick; False once the episode is over (then the session's episode is
        ended, and further calls do nothing)."""
        if self.ending is not None:
            return False
        limit = self.situation.max_ticks
        if limit is not None and self.ticks >= limit:
            self.end(Ending.MAX_TICKS)
            return False
        choice = self._choice(self.obs[self.agent])
        self.obs, _, term, trunc = self.world.step(self._actions(choice))
        self.ticks += 1
        ending = self._ending(term, trunc)
        if ending is not None:
            self.end(ending)
        return ending is None

    def _choice(self, row: np.ndarray) -> Callable[[bool], str | None]:
        """This tick's choice of the demonstrated level: the demonstrator asked from
        inside the session's tick, once the child's done flag is known."""
        s = self.session
        named = dict(zip(self.world.columns, row.tolist(), strict=True))

        def choice(done: bool) -> str | None:
            if (
                self.max_corrections is not None
                and len(s.corrections) >= self.max_corrections
            ):
                return None
            return self.demonstrator.choose(named, s.current, done, upcoming=s.upcoming)

        return choice

    def _actions(self, choice: Callable[[bool], str | None]) -> np.ndarray:
        """What every agent does this tick (the one place the other agents' actions
        are chosen): the demonstrated agent acts through the session with
        ``choice``; the others idle, or, with the situation's ``others``, the
        session moves them (:meth:`TrainingSession.act
        <hfa_marl.training.TrainingSession.act>` on the whole observation)."""
        if self.situation.others is not None:
            return np.asarray(self.session.act(self.obs, choice), dtype=np.int64)
        actions = np.full(self.world.n_agents, self._idle, dtype=np.int64)
        actions[self.agent] = self.session.act(self.obs[self.agent], choice)
        return actions

    def switch(self, agent: int, others: Any = ...) -> None:
        """Demonstrate ``agent`` from now on (and, if given, with ``others``), in the
        world as it is: the session's episode ends and a new one starts on that
        agent; the world is not reset and the tick count goes on."""
        if self.ending is not None:
            return
        if not 0 <= int(agent) < self.world.n_agents:
            raise ValueError(
                f"agent {agent!r} is not an agent of this world "
                f"(it has {self.world.n_agents})"
            )
        if others is not ...:
            self.situation = dataclasses.replace(self.situation, others=others)
        self.agent = int(agent)
        self.session.start(
            self.world,
            self.agent,
            bind=self.situation.bind,
            others=self.situation.others,
        )

    def _ending(self, term: np.ndarray, trunc: np.ndarray) -> Ending | None:
        s, sit = self.session, self.situation
        if sit.stop_on_done and s.current == START and s.done:
            return Ending.DONE
        if sit.stop is not None and sit.stop(self.world):
            return Ending.GOAL
        if term[self.agent]:
            return Ending.TERMINATED
        if trunc[self.agent]:
            return Ending.TRUNCATED
        if sit.max_ticks is not None and self.ticks >= sit.max_ticks:
            return Ending.MAX_TICKS
        return None

    def observe(self) -> np.ndarray:
        """Read the observations again, after the world was changed from outside
        (an agent placed by hand)."""
        self.obs = self.world.observe()
        return self.obs

    def end(self, ending: Ending = Ending.ENDED) -> None:
        """End the episode now (if it is not over yet) and the session's episode."""
        if self.ending is None:
            self.ending = ending
        self.session.end_episode()


def demonstrate(
    session: TrainingSession,
    situation: Situation,
    demonstrator: Demonstrator,
    *,
    agent: int = 0,
    max_corrections: int | None = None,
) -> int:
    """Run one demonstrated episode to its end (see :class:`Demonstration`);
    returns the ticks run."""
    demo = Demonstration(session, situation, demonstrator, agent, max_corrections)
    while demo.tick():
        pass
    return demo.ticks


def holding(stored: int, agent: int = 0) -> Callable[[Any], None]:
    """A situation's setup: ``agent`` starts with ``stored`` food units (a corner
    case lessons demonstrate: already full, partly loaded, empty)."""

    def setup(world: Any) -> None:
        world.place(agent, stored=stored)

    return setup
