"""Learning an HFA from demonstration.

A :class:`TrainingSession` trains one new HFA. The trainer picks its states (atomic
behaviors and library behaviors with bindings) and its selected features; each
episode grounds the parameters to world targets. Every tick ``act`` runs the tick of
the reference runtime (:class:`~hfa_marl.runtime.Runner`, the one implementation of
the tick in the core) on the session's HFA: its children take their own learned
transitions, and the transition of the demonstrated level is the demonstrator's
choice. On a change it records ``<S_i, f, S_j>`` and the default ``<S_j, f, S_j>``,
``f`` being what the learned transition function will be asked about at that point:
the selected features of the world as the last action left it, and the done flag of
the child.

The parts live apart: the examples and the settings that fit trees from them in
:mod:`hfa_marl.examples`, the log in :mod:`hfa_marl.journal` (every record appended
as it is made, so a session killed at any point resumes with nothing lost), and the
search for the examples behind a corrected mistake in :mod:`hfa_marl.unlearning`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hfa_marl.errors import GroundingError, HFAError, ValidationError
from hfa_marl.examples import Example, ExampleStore, TrainingSettings, fit_tree
from hfa_marl.features import Feature
from hfa_marl.grounding import check_bind, column_kinds, schema_of
from hfa_marl.journal import LOG_VERSION, Journal
from hfa_marl.model import (
    DONE_BEHAVIOR,
    HFA,
    START,
    Constant,
    State,
    Transition,
    Tree,
)
from hfa_marl.others import Others, OthersSpec
from hfa_marl.rng import agent_keys
from hfa_marl.runtime import Node, Runner
from hfa_marl.spec import SessionSpec, staying
from hfa_marl.unlearning import Correction, culprits, with_partners

if TYPE_CHECKING:
    from hfa_marl.feedback import TrainingReport
    from hfa_marl.tree import DecisionTree

__all__ = ["Choice", "Correction", "Example", "TrainingSession"]

#: What a demonstrator answers each tick: a state name, None (keep the current
#: state), or ``choice(done) -> name | None``, called once the current child has
#: taken its transition (so it sees the done flag the child has just raised).
Choice = str | None | Callable[[bool], str | None]


class TrainingSession:
    """Train the HFA ``name`` from demonstrations.

    ``states``: atomic behavior names, library behavior names, ``(name, bindings)``
    pairs such as ``("go-to", {"A": "nearest-food"})``, or :class:`State` objects
    (to choose the state's name). ``done`` is always available. ``features``: the
    HFA's selected features, names (their kind is read from the world at ``start``)
    or ``(name, kind)`` pairs, parameterized ones included (``distance-to(A)``).

    ``settings`` (keywords, see :class:`~hfa_marl.examples.TrainingSettings`):
    ``seed``, ``min_leaf``, ``confidence``, ``prune``, ``unlearn``, ``radius``. With
    ``log`` every record is appended to that file as it is made; a session built on
    a log that already holds records carries on from it (settings not given are the
    log's), and :meth:`resume` rebuilds one from the log alone.
    """

    def __init__(
        self,
        name: str,
        states: Sequence[str | tuple | State | Mapping],
        features: Sequence[str | Feature | tuple[str, str]],
        parameters: Sequence[str] = (),
        library: Mapping[str, HFA] | None = None,
        *,
        log: str | Path | None = None,
        description: str = "",
        **settings: Any,
    ):
        #: what is trained: states, features, parameters (written to the log)
        self.spec = SessionSpec.of(name, states, features, parameters, description)
        self.library = library
        self.states = self.spec.states_in(library)
        self.features: tuple[Feature, ...] | None = self.spec.known_features()
        unknown = sorted(set(settings) - {f.name for f in
                                          dataclasses.fields(TrainingSettings)})
        if unknown:
            raise ValidationError(
                f"session {name!r}: unknown setting {unknown[0]!r}; settings: "
                f"{[f.name for f in dataclasses.fields(TrainingSettings)]}"
            )
        self.settings = TrainingSettings(**settings)
        self._store = ExampleStore()
        self.corrections: list[Correction] = []
        self.episode = -1
        #: ticks run in the current episode
        self.tick = 0
        self._episode_open = False
        self._runner: Runner | None = None
        self._pending: str | None = None
        #: the learned HFA that runs while autonomous (None: demonstrating)
        self.learned: HFA | None = None
        self._learned_t: list[Transition] = []
        #: the learned decision of this tick while autonomous (what a correction fixes)
        self.upcoming: str | None = None
        self._latest: HFA | None = None  # what train() or autonomous() made last
        self._others_spec: OthersSpec | None = None
        self._others: Others | None = None
        self._journal = Journal(log) if log is not None else None
        if self._journal is not None and self._journal.has_records():
            self._replay(settings)
        elif self._journal is not None:
            self._journal.append({"type": "session", **self._header()})

    # -- settings -----------------------------------------------------------------

    def _set(self, **changes: Any) -> None:
        """Change settings; logged, so :meth:`resume` restores them."""
        new = dataclasses.replace(self.settings, **changes)
        if new != self.settings:
            self.settings = new
            self._log({"type": "settings", "settings": new.to_json()})

    seed = property(lambda self: self.settings.seed)
    min_leaf = property(lambda self: self.settings.min_leaf)
    confidence = property(lambda self: self.settings.confidence)
    prune = property(lambda self: self.settings.prune)

    @property
    def unlearn(self) -> bool:
        """Whether a correction removes the examples behind the mistake."""
        return self.settings.unlearn

    @unlearn.setter
    def unlearn(self, value: bool) -> None:
        self._set(unlearn=value)

    @property
    def radius(self) -> float:
        """How near an example must be to a correction to count as its culprit."""
        return self.settings.radius

    @radius.setter
    def radius(self, value: float) -> None:
        self._set(radius=value)

    # -- definition ---------------------------------------------------------------

    @property
    def name(self) -> str:
        return self.spec.name

    @property
    def parameters(self) -> tuple[str, ...]:
        return self.spec.parameters

    @property
    def description(self) -> str:
        return self.spec.description

    def use_library(self, library: Mapping[str, HFA]) -> None:
        """Resolve the library states against ``library`` (for example after a child
        behavior was retrained); the examples stay as they are."""
        if self._episode_open:
            raise HFAError(f"session {self.name!r}: end the episode first")
        self.library = library
        self.states = self.spec.states_in(library)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    def _header(self) -> dict:
        return {"version": LOG_VERSION, **self.spec.header(),
                "settings": self.settings.to_json()}

    # -- episodes -----------------------------------------------------------------

    def start(
        self,
        env: object,
        agent: str | int = 0,
        bind: Mapping[str, str] | None = None,
        *,
        others: Any = ...,
    ) -> None:
        """Begin an episode on ``agent`` of ``env``; ``bind`` grounds the parameters
        for this episode only.

        ``others`` says what every other agent of ``env`` does (see
        :mod:`hfa_marl.others`): None (the caller moves them; :meth:`act` takes and
        returns the demonstrated agent's row and action), ``"mirror"``,
        ``"learned"``, or a behavior (an HFA or a library name, or ``(behavior,
        bindings)``); with any of these, :meth:`act` takes the env's whole
        observation and returns every agent's action, in the same form. Left out, it
        is the previous episode's (the log keeps it, so a resumed session goes on in
        the same mode)."""
        if self._episode_open:
            self.end_episode()
        spec = self._others_spec if others is ... else OthersSpec.parse(others)
        columns, actions = schema_of(env)
        bind = check_bind(bind, f"session {self.name!r}")
        missing = [p for p in self.parameters if p not in bind]
        if missing:
            raise GroundingError(
                f"session {self.name!r}: parameter(s) {missing} need a ground target "
                "for this episode: start(..., bind={...})"
            )
        extra = [p for p in bind if p not in self.parameters]
        if extra:
            raise GroundingError(
                f"session {self.name!r}: bind names {extra}, which are not its "
                f"parameters {list(self.parameters)}"
            )
        if self.features is None:
            self.features = self.spec.ground_kinds(columns, column_kinds(env), bind)
        hfa = staying(self.name, self.states, self.features, self.parameters)
        runner = Runner(hfa, (columns, actions), bind=bind, stochastic=True)
        episode, seed = self.episode + 1, self.settings.seed
        others = None
        if spec is not None:  # built before anything changes: a bad agent fails here
            ids = _agent_ids(env)
            if agent in ids and not isinstance(agent, bool):
                index = ids.index(agent)
            elif isinstance(agent, int) and 0 <= agent < len(ids):
                index = agent
            else:
                raise GroundingError(
                    f"session {self.name!r}: agent {agent!r} is not an agent of this "
                    f"env (it has {len(ids)}: {ids[:3]}...)")
            rows = np.delete(np.arange(len(ids)), index)
            keys = agent_keys(None if seed is None else [seed, episode, 1],
                              len(ids))[rows]
            others = Others(spec, hfa, env, bind, rows, keys, self.library,
                            self._latest)
            self._ids, self._index = ids, index
        key = agent_keys(None if seed is None else [seed, episode], 1)[0]
        runner.reset(int(key))
        self._runner, self._others_spec, self._others = runner, spec, others
        self.binding = bind
        self.columns, self.actions = columns, actions
        self.agent = agent
        self.episode = episode
        self._episode_open = True
        self.tick = 0
        self._pending = None
        self.upcoming = None
        self._log({"type": "episode", "episode": self.episode, "bind": bind,
                   "features": [f.to_json() for f in self.features],
                   "others": None if spec is None else spec.to_json()})

    def _open(self) -> Runner:
        if not self._episode_open or self._runner is None:
            raise HFAError(f"session {self.name!r}: call start(env, agent) first")
        return self._runner

    @property
    def _root(self) -> Node:
        return self._open().root

    @property
    def current(self) -> str:
        """The state the demonstrated HFA is in."""
        if self._runner is None:
            return START
        return self.states[self._runner.root.state].name

    @property
    def done(self) -> bool:
        """The demonstrated HFA's own done flag (raised by performing ``done``)."""
        return bool(self._runner.root.done) if self._runner is not None else False

    @property
    def child_done(self) -> bool:
        """The done flag of the current state's child HFA (False if atomic)."""
        if self._runner is None:
            return False
        root = self._runner.root
        child = root.children.get(root.state)
        return bool(child.done) if child is not None else False

    def path(self) -> list[str]:
        """The active states from the session's HFA down to the atomic level."""
        if self._runner is None:
            return [START]
        return self._runner.root.path()

    def selected(self, row: Sequence[float] | np.ndarray) -> tuple[float, ...]:
        """The selected feature values of an observation row, in order."""
        return self._root.selected(row)

    def act(self, obs: Any, choice: Choice = None) -> Any:
        """One tick, as the runtime runs it: first the transition (the current child
        HFA takes its own; this HFA's is the demonstrator's ``choice``), then the
        behavior of the state it is in. Returns the action index for the agent.

        ``choice`` is a state name, None (keep the current state), or a callable
        ``choice(done) -> name | None`` (see :data:`Choice`). ``obs`` is the
        agent's observation row (all world columns): the world as the last action
        left it, which is what the transition functions read. Start costs the first
        tick; a name pressed then is kept and taken at the first transition.

        With ``others`` (see :meth:`start`), ``obs`` is the env's whole observation
        (a PettingZoo dict or the batched core's array) and the result every agent's
        action in the same form: ``env.step(session.act(obs, choice))``.
        """
        if self._others is None:
            return self._act_one(obs, choice)
        arr = (np.stack([obs[a] for a in self._ids]) if isinstance(obs, Mapping)
               else np.asarray(obs))
        mine = self._act_one(arr[self._index], choice)
        out = np.empty(len(self._ids), dtype=np.int64)
        out[self._others.rows] = self._others.act(arr, self._open().root.state)
        out[self._index] = mine
        if isinstance(obs, Mapping):
            return dict(zip(self._ids, out.tolist(), strict=True))
        return out

    @property
    def others(self) -> str | None:
        """What the other agents do this episode ("mirror", "learned", a behavior's
        name), or None."""
        return None if self._others_spec is None else self._others_spec.label

    def _act_one(self, obs_row: Sequence[float] | np.ndarray, choice: Choice) -> int:
        runner = self._open()
        if len(obs_row) != len(self.columns):
            raise ValueError(
                f"session {self.name!r}: an observation row has {len(self.columns)} "
                f"values (the world's columns), got {len(obs_row)}"
            )
        if isinstance(choice, str):
            self._state_of(choice)  # a bad key fails before anything moves
        if runner.ticks == 0:
            if isinstance(choice, str):
                self._pending = choice
            action = runner.step(obs_row)
        else:
            action = runner.step(obs_row, self._hook(choice))
        self.tick = runner.ticks
        return action

    def _hook(self, choice: Choice) -> Callable[[Node, Sequence[float], bool], int]:
        """This tick's transition of the demonstrated level (see :meth:`act`)."""

        def transition(node: Node, row: Sequence[float], done: bool) -> int:
            s = node.state
            at_done = self.states[s].behavior == DONE_BEHAVIOR
            f = node.selected(row)
            self.upcoming = None
            if self.learned is not None and not at_done:
                runner = self._open()
                k = node.next_state(row, done, runner.key, runner.ticks, True,
                                    self._learned_t[s])
                self.upcoming = self.states[k].name
            pressed = choice(done) if callable(choice) else choice
            if pressed is None:
                pressed = self._pending
            self._pending = None
            if at_done:
                return 0  # done always goes to start, whatever was pressed
            if self.upcoming is not None:  # autonomous: a press is a correction
                if pressed is not None and pressed != self.upcoming:
                    nxt = self._state_of(pressed)
                    self.correct(s, f, done, self.upcoming, pressed)
                    return nxt
                return self._state_of(self.upcoming) if self.upcoming != START else s
            if pressed is None:
                return s
            nxt = self._state_of(pressed)
            if nxt != s:
                self._record(s, f, done, nxt, default=False)
                if self.states[nxt].behavior != DONE_BEHAVIOR:
                    self._record(nxt, f, False, nxt, default=True)
            return nxt

        return transition

    def _state_of(self, choice: str) -> int:
        names = self.state_names
        if choice not in names or choice == START:
            raise ValidationError(
                f"session {self.name!r}: {choice!r} is not a state the demonstrator "
                f"can choose; choices: {[n for n in names if n != START]}"
            )
        return names.index(choice)

    def _record(
        self,
        s: int,
        f: tuple[float, ...],
        done: bool,
        nxt: int,
        default: bool,
        correction: bool = False,
    ) -> Example | None:
        """Keep and log one example; None for the done state (its transition is
        fixed by the model: nothing to learn)."""
        if self.states[s].behavior == DONE_BEHAVIOR:
            return None
        ex = self._store.new(self.states[s].name, f, done, self.states[nxt].name,
                             self.episode, self.tick, default=default,
                             correction=correction)
        self._log({"type": "example", **ex.to_json()})
        return ex

    def record(
        self,
        state: str,
        features: Sequence[float],
        next_state: str,
        *,
        done: bool = False,
        default: bool = False,
        tick: int | None = None,
    ) -> Example | None:
        """Add one example by hand (imported data, a scripted curriculum); it is
        logged like any other. Returns None for the done state (nothing to learn)."""
        names = self.state_names
        for n in (state, next_state):
            if n not in names:
                raise ValidationError(
                    f"session {self.name!r}: unknown state {n!r}; states: {list(names)}"
                )
        if next_state == START and state != DONE_BEHAVIOR:
            raise ValidationError(f"session {self.name!r}: only done may go to start")
        if self.features is not None and len(features) != len(self.features):
            raise ValidationError(
                f"session {self.name!r}: {len(features)} feature values given, "
                f"{len(self.features)} selected"
            )
        saved = self.tick
        if tick is not None:
            self.tick = tick
        try:
            return self._record(names.index(state), tuple(float(v) for v in features),
                                done, names.index(next_state), default)
        finally:
            self.tick = saved

    def end_episode(self) -> None:
        if self._episode_open:
            self._log({"type": "end", "episode": self.episode, "ticks": self.tick})
        self._episode_open = False

    # -- examples -----------------------------------------------------------------

    @property
    def examples(self) -> list[Example]:
        """The examples in force, in the order they were made."""
        return self._store.in_force

    @property
    def removed(self) -> list[Example]:
        return self._store.removed

    def remove(self, ids: Iterable[int]) -> None:
        """Remove examples by id (undoable)."""
        try:
            ids = self._store.check_ids(ids)
        except ValidationError as err:
            raise ValidationError(f"session {self.name!r}: {err}") from None
        self._remove(ids)

    def _remove(self, ids: list[int]) -> None:
        self._store.remove(ids)
        self._log({"type": "remove", "ids": ids})

    def undo(self) -> list[int]:
        """Put back the examples of the last removal; returns their ids."""
        ids = self._store.undo()
        if ids:
            self._log({"type": "restore", "ids": ids})
            if self.learned is not None:
                self._run(self.train())
        return ids

    def report(self) -> TrainingReport:
        """What a trainer needs to see: examples per state, how well each state's
        tree fits them, what was never demonstrated, features that never varied,
        and leaves decided by one or two examples."""
        from hfa_marl.feedback import build_report

        return build_report(self)

    # -- autonomy, correction and unlearning ----------------------------------------

    def autonomous(self, hfa: HFA | None = None) -> HFA:
        """Train (or take ``hfa``) and let it run: from now on ``act`` follows the
        learned transitions, and a choice that differs from the learned decision is a
        correction (see :meth:`correct`). :meth:`demonstrate` switches back."""
        self._run(hfa if hfa is not None else self.train())
        assert self.learned is not None
        return self.learned

    def _run(self, hfa: HFA) -> None:
        """Let ``hfa`` (learned on this session's states) take the transitions of
        the demonstrated level; a state it dropped was never left: it stays."""
        names = hfa.state_names
        unknown = [n for n in names if n not in self.state_names]
        if unknown:
            raise ValidationError(
                f"session {self.name!r}: {hfa.name!r} has states {unknown} that the "
                f"session does not; its states: {list(self.state_names)}"
            )
        self.learned = hfa
        self._trained(hfa)
        self._learned_t = [
            hfa.transitions[names.index(s.name)] if s.name in names
            else Constant(s.name)
            for s in self.states
        ]

    def demonstrate(self) -> None:
        """Back to demonstrating: choices are the transitions again."""
        self.learned = None
        self.upcoming = None

    def correct(
        self,
        state: int | str,
        features: Sequence[float],
        done: bool,
        wrong: str,
        right: str,
        *,
        unlearn: bool | None = None,
    ) -> Correction:
        """The trainer overrides a learned decision: in ``state`` with ``features``
        the HFA chose ``wrong``, the trainer says ``right``.

        The correction is recorded as an example of that state (and the default of
        ``right``). With unlearning (the ``unlearn`` setting, on by default; see
        :mod:`hfa_marl.unlearning`) the examples that produced the wrong decision are
        removed first, with the examples recorded at the same key presses. Removal is
        listed in the result and undone by :meth:`undo`. While autonomous, the HFA is
        retrained at once.
        """
        s = state if isinstance(state, int) else self.state_names.index(state)
        f = tuple(float(v) for v in features)
        nxt = self._state_of(right)
        sname = self.states[s].name
        removed: list[Example] = []
        if (self.settings.unlearn if unlearn is None else unlearn) and \
                self.features is not None:
            examples = self.examples
            mine = [e for e in examples if e.state == sname]
            # looked for before the correction is added: in the tree that decided
            found = culprits(mine, [*f, 1.0 if done else 0.0], wrong, self.features,
                             self.settings)
            removed = with_partners(found, examples)
        added = [self._record(s, f, done, nxt, default=False, correction=True)]
        if self.states[nxt].behavior != DONE_BEHAVIOR:
            added.append(
                self._record(nxt, f, False, nxt, default=True, correction=True))
        if removed:
            self._remove([e.id for e in removed])
        c = Correction(sname, f, done, wrong, right,
                       "noise" if removed else "undersampling", tuple(removed),
                       tuple(a for a in added if a is not None))
        self.corrections.append(c)
        self._log({"type": "correction", **c.to_json()})
        if self.learned is not None:
            self._run(self.train())
        return c

    # -- training -----------------------------------------------------------------

    def fit_tree(self, examples: Sequence[Example]) -> DecisionTree:
        """The tree this session's settings grow on ``examples`` of one state."""
        if self.features is None:
            raise HFAError(
                f"session {self.name!r}: feature kinds are unknown until start() "
                "has seen the world, or give features as (name, kind) pairs"
            )
        return fit_tree(examples, self.features, self.settings)

    def train(self) -> HFA:
        """One tree per state from its examples; states never reached are dropped; the
        parameters stay unbound."""
        if self.features is None:
            raise HFAError(
                f"session {self.name!r}: feature kinds are unknown until start() "
                "has seen the world, or give features as (name, kind) pairs"
            )
        examples = self.examples
        reached = {START} | {e.next for e in examples}
        kept = [s for s in self.states if s.name in reached]
        by_state: dict[str, list[Example]] = {}
        for e in examples:
            by_state.setdefault(e.state, []).append(e)
        transitions: list[Transition] = []
        for s in kept:
            if s.behavior == DONE_BEHAVIOR:
                transitions.append(Constant(START))
                continue
            exs = by_state.get(s.name, [])
            if not exs and s.name == START:
                # start must go somewhere: where demonstrations went most often
                entered = [e.next for e in examples if e.next != START]
                if not entered:
                    raise HFAError(
                        f"session {self.name!r}: no examples to train from; "
                        "demonstrate at least one choice"
                    )
                # ties go to the state entered first, whatever the hash order
                transitions.append(Constant(max(dict.fromkeys(entered),
                                                key=entered.count)))
                continue
            if not exs:
                transitions.append(Constant(s.name))  # never left it: stay put
                continue
            labels = [e.next for e in exs]
            if len(set(labels)) == 1:
                transitions.append(Constant(labels[0]))
                continue
            transitions.append(Tree(self.fit_tree(exs)))
        hfa = HFA(
            name=self.name,
            states=tuple(kept),
            features=self.features,
            transitions=tuple(transitions),
            parameters=self.parameters,
            description=self.description,
        )
        self._trained(hfa)
        return hfa

    def _trained(self, hfa: HFA) -> None:
        """The latest HFA: the others of a "learned" episode run it at once."""
        self._latest = hfa
        if self._others is not None:
            self._others.retrained(hfa)

    # -- the log ------------------------------------------------------------------

    @property
    def log_path(self) -> Path | None:
        return self._journal.path if self._journal is not None else None

    def _log(self, record: dict) -> None:
        if self._journal is not None:
            self._journal.append(record)

    def close(self) -> None:
        """End the episode and release the log file."""
        self.end_episode()
        if self._journal is not None:
            self._journal.close()

    def _replay(self, given: Mapping[str, Any]) -> None:
        """Carry on from the log: its examples, removals, corrections and settings
        (a setting given to the constructor wins, and is logged)."""
        assert self._journal is not None
        path = self._journal.path
        records = self._journal.read()
        header = records[0]
        problem = self.spec.mismatch(header)
        if problem is not None:
            raise ValidationError(f"{path}: line 1: {problem}")
        logged = TrainingSettings.from_json(header.get("settings", {}),
                                            f"{path}: line 1: settings")
        for lineno, r in enumerate(records[1:], 2):
            kind = r.get("type")
            try:
                if kind == "episode":
                    self.episode = int(r["episode"])
                    self._others_spec = OthersSpec.from_json(r.get("others"))
                    if self.features is None:
                        self.features = tuple(
                            Feature(f["name"], f["kind"]) for f in r["features"]
                        )
                elif kind == "example":
                    self._store.add(Example.from_json(r))
                elif kind == "remove":
                    self._store.remove([int(i) for i in r["ids"]])
                elif kind == "restore":
                    self._store.restore([int(i) for i in r["ids"]])
                elif kind == "correction":
                    get = self._store.get
                    self.corrections.append(Correction(
                        str(r["state"]), tuple(float(v) for v in r["features"]),
                        bool(r["done"]), str(r["wrong"]), str(r["right"]),
                        str(r["kind"]),
                        tuple(e for e in map(get, map(int, r["removed"])) if e),
                        tuple(e for e in map(get, map(int, r["added"])) if e),
                    ))
                elif kind == "settings":
                    logged = TrainingSettings.from_json(r["settings"],
                                                        f"{path}: line {lineno}")
                elif kind in ("end", "session"):
                    pass
                else:
                    raise ValidationError(f"unknown record type {kind!r}")
            except (KeyError, TypeError, ValueError) as err:
                raise ValidationError(
                    f"{path}: line {lineno}: bad record: {err}"
                ) from err
        self.settings = logged
        if given:
            self._set(**given)

    @classmethod
    def resume(
        cls, log: str | Path, library: Mapping[str, HFA] | None = None, **settings: Any
    ) -> TrainingSession:
        """Rebuild a session from its log alone; ``settings`` override the log's."""
        path = Path(log)
        header = Journal(path).read()[0]
        try:
            name = header["name"]
            states = header["states"]
            features = [tuple(f) if f[1] is not None else f[0]
                        for f in header["features"]]
        except (KeyError, TypeError, IndexError) as err:
            raise ValidationError(
                f"{path}: line 1: not a session header ({type(err).__name__}: {err}); "
                "expected name, states and features"
            ) from None
        return cls(name, states, features, header.get("parameters", ()), library,
                   log=log, description=header.get("description", ""), **settings)


def _agent_ids(env: object) -> list:
    """The agents of ``env`` in the order of its arrays: PettingZoo ids, or row
    numbers for the batched core."""
    for obj in (env, getattr(env, "unwrapped", None)):
        ids = getattr(obj, "possible_agents", None)
        if ids:
            return list(ids)
    n = getattr(env, "n_agents", None)
    if isinstance(n, int | np.integer):
        return list(range(int(n)))
    raise GroundingError(
        f"{type(env).__name__} says neither its possible_agents nor n_agents")


