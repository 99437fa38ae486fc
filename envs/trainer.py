"""The interactive trainer: demonstrate a behavior at the keyboard, in a matplotlib
window, as the paper's testbed did.

The lesson picks the states, the features and the grounding of the parameters (the
paper's Figure 3); the trainer then "drives" the agent by pressing the key of a state,
and the session records an example at every change. One key trains the HFA and lets
it run on its own; keys then *correct* it (with unlearning: the examples behind a
mistake are removed, and ``u`` puts them back). One key saves the learned HFA, with
its children, into a library folder.

Keys (shown in the window; the key map is :mod:`hfa_marl.envs.keymap`)::

    1 .. 9, 0, a, b, ...   the states, in the session's order (start excluded)
    space                  pause / resume
    n                      one tick (while paused)
    e                      end the episode: the next situation, the agent re-placed
    t                      train and run autonomously (state keys then correct)
    d                      back to demonstrating
    u                      undo the last unlearning removal
    o                      the other agents: none (they idle) / mirror / learned
    s                      save the learned HFA and its children into the library
    + / -                  faster / slower
    q                      quit

A left click on another agent demonstrates that one from now on (the world goes on;
the session starts a new episode on it); a left click on empty ground, or a
shift+click anywhere, moves the demonstrated agent there; a right click turns it
toward the click (the paper "placed the agent in various situations"). The whole
group is drawn, the demonstrated agent highlighted (with its sight disk when the
world's ``sight_range`` is finite; bodies at their size with ``agent_radius``).

The other agents (``o`` cycles, the panel shows it): none (they idle), ``mirror``
(each performs the demonstrated agent's state from its own observation) or
``learned`` (they run what the last ``t`` trained; mirror until then): the group in
the loop (:mod:`hfa_marl.others`).

Three pieces: this module is the controller (:class:`Trainer`: what a key does, the
episode under way, which is a :class:`~hfa_marl.envs.episodes.Demonstration` ticked
with a :class:`~hfa_marl.demonstrators.KeyboardDemonstrator`, training, correction,
undo, saving, and the state of the window: paused, the message);
:mod:`hfa_marl.envs.trainer_view` draws the window; :mod:`hfa_marl.envs.keymap` is
the key map. Headless (the Agg canvas: tests, servers) the same figure is driven by
:meth:`Trainer.press` or by synthetic key events and advanced by
:meth:`Trainer.tick`; with a display, :meth:`Trainer.run` opens it in a pyplot
window with a timer that ticks.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from itertools import count
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from hfa_marl.controllers import Team
from hfa_marl.demonstrators import KeyboardDemonstrator
from hfa_marl.envs.episodes import Demonstration, Ending, Situation
from hfa_marl.envs.keymap import CONTROL_KEYS, canonical, state_keys
from hfa_marl.envs.lessons import LESSONS, Lesson, lesson
from hfa_marl.envs.trainer_view import TrainerView
from hfa_marl.envs.world import ForagingWorld
from hfa_marl.errors import HFAError
from hfa_marl.library import Library, load_library
from hfa_marl.model import HFA
from hfa_marl.training import TrainingSession

__all__ = ["CONTROL_KEYS", "OTHERS_CYCLE", "Trainer", "endless", "main", "state_keys"]

#: What ``o`` cycles the other agents through (None: they idle).
OTHERS_CYCLE: tuple[str | None, ...] = (None, "mirror", "learned")


def endless(
    situations: Callable[[np.random.Generator, int], list[Situation]],
    rng: np.random.Generator,
    chunk: int = 20,
) -> Iterator[Situation]:
    """A lesson's situation generator as an endless stream (drawn ``chunk`` at a
    time, so its rotation of corner cases is kept: go-to every 5th, harvest every
    4th)."""
    while True:
        yield from situations(rng, chunk)


class Trainer:
    """Demonstrate, train, correct and save one behavior in a matplotlib figure.

    ``session``: the :class:`TrainingSession` to record into. The situations come
    from ``episodes`` (an iterable of :class:`~hfa_marl.envs.episodes.Situation`,
    such as a lesson's, see :meth:`from_lesson`), or else from ``world`` reset with
    seeds ``seed, seed + 1, ...`` and then ``setup(world)``. ``bind`` grounds the
    session's parameters where a situation does not. ``library`` (the behaviors the
    states run) re-resolves the session's library states. ``out``: the library
    folder ``s`` saves into. ``agent`` is the agent under training (a click on
    another agent picks that one). ``others``: what the other agents do (None: they
    idle; ``"mirror"``, ``"learned"``, a behavior; left out: what each situation
    says; ``o`` cycles none, mirror, learned). ``max_ticks`` ends an episode early
    (None, the default: only done, the situation's own ``stop``, the world's time
    limit or ``e`` end it; the situations' ``max_ticks``, budgets for scripted
    demonstrators, are not used: a person needs time).

    ``show=True`` draws on a pyplot window (needs a display; see :meth:`run`);
    otherwise the figure is an Agg canvas that is only rendered when saved. The
    window is :attr:`view` (a :class:`~hfa_marl.envs.trainer_view.TrainerView`).
    """

    def __init__(
        self,
        session: TrainingSession,
        world: ForagingWorld | None = None,
        *,
        out: str | Path,
        library: Mapping[str, HFA] | None = None,
        bind: Mapping[str, str] | None = None,
        setup: Callable[[ForagingWorld], None] | None = None,
        episodes: Iterable[Situation] | None = None,
        agent: int = 0,
        others: Any = ...,
        seed: int = 0,
        max_ticks: int | None = None,
        show: bool = False,
        interval: int = 100,
        trail: int = 400,
    ) -> None:
        if episodes is None and world is None:
            raise HFAError("Trainer: give a world or episodes to demonstrate in")
        self.session = session
        if library is not None:
            session.end_episode()
            session.use_library(library)
        self.out = Path(out)
        self.bind = dict(bind or {})
        self.agent = agent
        #: the other agents' mode for every episode (``...``: each situation's own)
        self.others = others
        self.max_ticks = max_ticks
        self.interval = int(interval)
        self.keyboard = KeyboardDemonstrator()
        #: key -> state (see :func:`~hfa_marl.envs.keymap.state_keys`)
        self.keys = state_keys(session.state_names)
        self.paused = False
        self.running = True
        #: the last thing that happened (shown under the key map)
        self.message = ""
        #: where the last save went (None: not saved yet)
        self.saved: Path | None = None
        if episodes is not None:
            self._situations: Iterator[Situation] = iter(episodes)
        else:
            assert world is not None
            self._situations = (
                Situation(world, seed + k, None, setup) for k in count()
            )
        self._seen_corrections = len(session.corrections)
        self.demo: Demonstration | None = None
        self.view = TrainerView(
            session.name, session.state_names, show=show, trail=trail
        )
        self.view.connect(self._on_key, self.click, self._on_close)
        self._timer = self.view.timer(self.interval, self._on_timer)
        self.next_episode(None)
        if session.examples:
            self.message = f"resumed {len(session.examples)} examples"
            if session.log_path is not None:
                self.message += f" from {session.log_path}"
        self.refresh()

    @classmethod
    def from_lesson(
        cls, lesson: Lesson, *, out: str | Path, seed: int = 0, **kwargs: Any
    ) -> Trainer:
        """A trainer for a lesson of :mod:`hfa_marl.envs.lessons`: its session and
        its endless stream of situations (seeded by ``seed``)."""
        rng = np.random.default_rng([seed, 7])
        return cls(
            lesson.session,
            out=out,
            episodes=endless(lesson.situations, rng),
            **kwargs,
        )

    # -- state ------------------------------------------------------------------------

    @property
    def fig(self) -> Figure:
        """The window's figure."""
        return self.view.fig

    @property
    def situation(self) -> Situation:
        """The current situation (world, seed, bind, setup, stop)."""
        assert self.demo is not None
        return self.demo.situation

    @property
    def world(self) -> ForagingWorld:
        """The world drawn: the current episode's, or, when a controller is taught
        on a team world, the world its teams' members act in."""
        w = self.situation.world
        return w.bottom if isinstance(w, Team) else w  # type: ignore[return-value]

    @property
    def team(self) -> Team | None:
        """The team world of a controller lesson (the demonstrated "agent" is a
        team, its commands are the state keys), else None."""
        w = self.situation.world
        return w if isinstance(w, Team) else None

    @property
    def shown_agent(self) -> int:
        """The agent of the drawn world highlighted: the demonstrated one, or the
        first member of the demonstrated team."""
        team = self.team
        if team is None:
            return self.agent
        return int(team.members[team._starts[self.agent]])

    @property
    def obs(self) -> np.ndarray:
        """The world's observations as the last action left them."""
        assert self.demo is not None
        return self.demo.obs

    @property
    def mode(self) -> str:
        """One of paused, autonomous (the learned HFA runs; keys correct) and
        demonstrating."""
        if self.paused:
            return "paused"
        return "autonomous" if self.session.learned is not None else "demonstrating"

    def path(self) -> list[str]:
        """The active states from the session's HFA down to the atomic level."""
        return self.session.path()

    @property
    def others_label(self) -> str:
        """What the other agents do this episode: none, mirror, learned or a
        behavior's name."""
        if self.situation.world.n_agents == 1:
            return "none (one agent)" if self.team is None else "none (one team)"
        return self.session.others or "none (idle)"

    # -- episodes ---------------------------------------------------------------------

    def next_episode(self, reason: str | None = "ended by you") -> None:
        """End the episode (if one is open) and start the next situation."""
        s = self.session
        was = s.episode
        if self.demo is not None:
            self.demo.end()
        else:
            s.end_episode()
        situation = next(self._situations)
        situation = dataclasses.replace(
            situation,
            bind=dict(situation.bind) if situation.bind is not None else self.bind,
            max_ticks=self.max_ticks,
        )
        if self.others is not ...:
            situation = dataclasses.replace(situation, others=self.others)
        if not 0 <= self.agent < situation.world.n_agents:
            self.agent = 0
        self.demo = Demonstration(s, situation, self.keyboard, self.agent)
        self.view.show_world(self.world, s.binding, self.shown_agent)
        if reason is not None:
            self.message = (
                f"episode {was} {reason}; episode {s.episode}: agent re-placed"
            )
        self.refresh()

    def place(
        self,
        position: Sequence[float] | None = None,
        heading: float | None = None,
        stored: int | None = None,
    ) -> None:
        """Put the agent under training into a situation (mid-episode)."""
        assert self.demo is not None
        self.world.place(self.shown_agent, position=position, heading=heading,
                         stored=stored)
        self.demo.observe()
        self.view.trace(self.world, self.shown_agent, jump=True)
        self.refresh()

    def select(self, agent: int) -> None:
        """Demonstrate ``agent`` from now on, in the world as it is (the session
        starts a new episode on it)."""
        assert self.demo is not None
        self.demo.switch(agent)
        self.agent = int(agent)
        self.view.follow(self.world, self.shown_agent)
        self.message = f"demonstrating agent {agent} (episode {self.session.episode})"
        self.refresh()

    def cycle_others(self) -> str:
        """``o``: the other agents' next mode (none, mirror, learned), from now on
        and for the next episodes."""
        assert self.demo is not None
        now = self.demo.situation.others
        k = OTHERS_CYCLE.index(now) if now in OTHERS_CYCLE else 0
        mode = OTHERS_CYCLE[(k + 1) % len(OTHERS_CYCLE)]
        self.others = mode
        self.demo.switch(self.agent, others=mode)
        self.message = f"others: {self.others_label}"
        others = self.session._others  # the episode's others (hfa_marl.others)
        if mode == "learned" and others is not None and not others.learning:
            self.message += " (they mirror until t trains)"
        return self.others_label

    # -- ticking ----------------------------------------------------------------------

    def tick(self) -> bool:
        """One tick unless paused or quit; returns whether it ran."""
        if not self.running or self.paused:
            return False
        self._advance()
        return True

    def _advance(self) -> None:
        assert self.demo is not None
        s = self.session
        goes_on = self.demo.tick()
        self.view.trace(self.world, self.shown_agent)
        if len(s.corrections) > self._seen_corrections:
            self._seen_corrections = len(s.corrections)
            self.message = _correction_text(s)
        if goes_on:
            self.refresh()
        else:
            self.next_episode(self._ending_text(self.demo.ending))

    def _ending_text(self, ending: Ending | None) -> str:
        return {
            Ending.DONE: "done",
            Ending.GOAL: "reached its goal",
            Ending.TERMINATED: "ended: the agent terminated",
            Ending.TRUNCATED: "hit the world's time limit",
            Ending.MAX_TICKS: f"ran {self.max_ticks} ticks",
        }.get(ending, "ended")  # type: ignore[arg-type]

    def _on_timer(self) -> None:
        if not self.running:  # a tick queued before the window closed
            return
        try:
            self.tick()
        except (HFAError, ValueError) as err:  # no traceback per tick: say it, pause
            self.paused = True
            self.message = f"error: {err}"
            self.refresh()

    # -- keys and clicks --------------------------------------------------------------

    def press(self, key: str | None) -> str:
        """Handle one key as the window does; returns what it did ("" if nothing)."""
        if not key or not self.running:
            return ""
        key = canonical(key, self.keys)
        s = self.session
        if key in self.keys:
            state = self.keys[key]
            self.keyboard.press(state)
            verb = "correct to" if s.learned is not None else "pressed"
            self.message = f"{verb} {state}"
        elif key == "space":
            self.paused = not self.paused
            self.message = "paused" if self.paused else "resumed"
        elif key == "n":
            self._advance()
            return "step"
        elif key == "e":
            self.next_episode()
        elif key == "t":
            self.train()
        elif key == "d":
            s.demonstrate()
            self.message = "demonstrating: keys choose the behavior"
        elif key == "o":
            self.cycle_others()
        elif key == "u":
            ids = s.undo()
            self.message = (
                f"undo: restored examples {_ids(ids)}" if ids else "nothing to undo"
            )
        elif key == "s":
            self.save()
        elif key in ("+", "-"):
            factor = 0.5 if key == "+" else 2.0
            self.interval = int(min(2000, max(10, self.interval * factor)))
            if self._timer is not None:
                self._timer.interval = self.interval
            self.message = f"{1000 / self.interval:.0f} ticks/s"
        elif key == "q":
            self.quit()
            return "quit"
        else:
            return ""
        self.refresh()
        return key

    def _on_key(self, event: Any) -> None:
        try:
            self.press(event.key)
        except (HFAError, ValueError) as err:  # a message, never a traceback
            self.message = f"error: {err}"
            self.refresh()

    def agent_at(self, x: float, y: float) -> int | None:
        """The agent drawn at ``(x, y)`` (within its body, or 1.5% of the arena for
        points), nearest first; None if there is none."""
        pos = np.asarray(self.world.positions, dtype=np.float64)
        d = np.hypot(pos[:, 0] - x, pos[:, 1] - y)
        cfg = self.world.config
        reach = max(float(getattr(cfg, "agent_radius", 0.0)), 0.015 * cfg.arena_size)
        k = int(np.argmin(d))
        return k if d[k] <= reach else None

    def click(self, x: float, y: float, button: int = 1,
              modifier: str | None = None) -> None:
        """A click in the world at ``(x, y)``: the left button on another agent
        demonstrates that one; on empty ground (or with ``modifier`` "shift") it
        places the demonstrated agent there; the right one turns it toward the
        point."""
        try:
            if button == 3:  # turn toward the click
                p = self.world.positions[self.shown_agent]
                self.place(heading=math.atan2(y - float(p[1]), x - float(p[0])))
            elif button == 1:
                other = None if modifier == "shift" else self.agent_at(x, y)
                team = self.team
                if other is not None and team is not None:  # its team is chosen
                    other = int(team.team_of[np.flatnonzero(team.members == other)[0]])
                if other is not None and other != self.agent:
                    self.select(other)
                else:
                    self.place(position=(x, y))
        except ValueError as err:  # inside an obstacle, outside the arena
            self.message = str(err)
            self.refresh()

    def _on_close(self) -> None:
        if self.running:
            self.quit()

    # -- actions ----------------------------------------------------------------------

    def train(self) -> HFA | None:
        """Train from the examples so far and let the learned HFA run (``t``)."""
        s = self.session
        if not s.examples:
            self.message = "nothing to train yet: demonstrate first (a state key)"
            return None
        try:
            hfa = s.autonomous()
        except HFAError as err:
            self.message = f"cannot train: {err}"
            return None
        self.message = (
            f"trained {hfa.name} on {len(s.examples)} examples "
            f"({len(hfa.states)} states): autonomous, keys now correct"
        )
        return hfa

    def save(self) -> Path | None:
        """Train and save the HFA with its children into ``out`` (``s``)."""
        s = self.session
        if not s.examples:
            self.message = "nothing to save yet: demonstrate first"
            return None
        try:
            lib = Library([s.train()])
            lib.save(self.out)
        except (HFAError, OSError) as err:
            self.message = f"cannot save: {err}"
            return None
        self.saved = self.out
        self.message = f"saved {', '.join(lib.order())} to {self.out}"
        return self.out

    def quit(self) -> None:
        """Stop ticking, close the episode and the window (``q``)."""
        self.running = False
        if self.demo is not None:
            self.demo.end()
        if self._timer is not None:
            self._timer.stop()
        self.message = "quit"
        self.view.close()

    def run(self) -> None:
        """Open the window and tick on a timer until ``q`` or the window closes."""
        if not self.view.live:
            raise HFAError("Trainer.run needs show=True (a pyplot window)")
        assert self._timer is not None
        self._timer.start()
        self.view.block()
        if self.running:  # the window was closed
            self.quit()

    def refresh(self) -> None:
        """Show the current state in the window."""
        self.view.refresh(self)

    def snapshot(self, path: str | Path) -> Path:
        """Render the window to an image file (any format matplotlib writes)."""
        return self.view.snapshot(path)


def _ids(ids: Sequence[int]) -> str:
    ids = list(ids)
    return str(ids) if len(ids) <= 12 else f"{ids[:12]} ... ({len(ids)} in all)"


def _correction_text(s: TrainingSession) -> str:
    c = s.corrections[-1]
    head = f"correction in {c.state}: the HFA chose {c.wrong}, you said {c.right}"
    if c.kind == "noise":
        return (
            f"{head}. noise: removed examples {_ids([e.id for e in c.removed])} "
            "(u puts them back)"
        )
    return f"{head}. undersampling: nothing nearby to blame; the correction was added"


# ------------------------------------------------------------------------- main


def main(
    behavior: str,
    *,
    out: str | Path,
    seed: int = 0,
    library: str | Path | None = None,
    show: bool | None = None,
    script: Iterable[str] = (),
    snapshot: str | Path | None = None,
    interval: int = 100,
) -> int:
    """Train ``behavior`` (a lesson of :data:`~hfa_marl.envs.lessons.LESSONS`)
    interactively; ``s`` in the window saves it, with its children, into the library
    folder ``out``. Returns the exit status (0).

    The children come from ``library`` (a folder; None: the shipped library): to build
    on behaviors you trained, pass the folder you saved them to. The demonstration is
    logged to ``out/logs/interactive/<behavior>.jsonl`` as it is made, and a later
    run resumes from that log (delete it to start over).

    ``show``: None opens a window if a display and an interactive matplotlib backend
    exist, and otherwise raises :class:`HFAError` (one line from the command line,
    exit status 2: a person at the keys needs a window). ``show=False`` runs
    headless: it presses the keys of ``script`` with one tick after each, writes
    ``snapshot`` (an image of the window) if given and returns; nothing is saved to
    the library unless the script presses ``s``.
    """
    if behavior not in LESSONS:
        lesson(behavior)  # raises, naming the lessons
    if show is None:
        # importing pyplot settles the backend: Agg when the display can't be reached
        import matplotlib.pyplot  # noqa: F401

        from hfa_marl.envs.render import display_available

        if not display_available():
            raise HFAError(
                "the interactive trainer needs a display and an interactive "
                "matplotlib backend (none found: is DISPLAY set and reachable? is "
                "MPLBACKEND a GUI backend?); train by script instead: drop "
                "--interactive"
            )
        show = True
    needs = LESSONS[behavior].needs
    lib = load_library(library) if needs or library is not None else None
    out = Path(out)
    les = lesson(behavior, lib, seed=seed, log_dir=out / "logs" / "interactive")
    try:
        trainer = Trainer.from_lesson(
            les, out=out, seed=seed, show=show, interval=interval
        )
        if show:
            print(
                f"training {behavior}: keys are shown in the window; s saves to "
                f"{out}, q quits"
            )
            trainer.run()
        else:
            for key in script:
                if trainer.press(key) == "quit":
                    break
                trainer.tick()
        if snapshot is not None:
            trainer.snapshot(snapshot)
        if trainer.running:
            trainer.quit()
    finally:
        les.session.close()  # release the log: a later run resumes from it
    s = trainer.session
    where = (
        f"saved to {trainer.saved}"
        if trainer.saved is not None
        else "not saved (s saves)"
    )
    print(
        f"{behavior}: {len(s.examples)} examples, {len(s.corrections)} corrections; "
        f"{where}; log {s.log_path}"
    )
    return 0
