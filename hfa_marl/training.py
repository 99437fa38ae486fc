"""Learning an HFA from demonstration.

A :class:`TrainingSession` trains one new HFA. The trainer picks its states (atomic
behaviors and library behaviors with bindings) and its selected features; each
episode grounds the parameters to world targets. Every tick ``act`` performs the
current state's behavior exactly as the runtime would (a library behavior ticks its
own hierarchy), taking the demonstrator's choice as this HFA's transition and
recording ``<S_i, f, S_j>`` and the default ``<S_j, f, S_j>`` on a change. ``f`` is
what the learned transition function will be asked about at that point: the selected
features of the world as the last action left it, and the done flag of the child.

Every example is appended to a JSON-lines log as it is made, so a session killed at
any point resumes from its log with nothing lost.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hfa_marl.errors import GroundingError, HFAError, ValidationError
from hfa_marl.features import DONE, Feature, FeatureKind, is_valid_name
from hfa_marl.grounding import (
    check_bind,
    child_binding,
    feature_columns,
    schema_of,
    state_actions,
)
from hfa_marl.model import (
    DONE_BEHAVIOR,
    HFA,
    IDLE,
    START,
    Constant,
    State,
    Transition,
    Tree,
)
from hfa_marl.rng import DRAWS_PER_TICK, agent_keys, uniform
from hfa_marl.runtime import Node
from hfa_marl.tree import DecisionTree

if TYPE_CHECKING:
    from hfa_marl.feedback import TrainingReport

LOG_VERSION = 1

Choice = str | None | Callable[[bool], str | None]


@dataclass(frozen=True)
class Example:
    """One recorded transition ``<state, (features, done), next>`` with provenance."""

    id: int
    state: str
    features: tuple[float, ...]
    done: bool
    next: str
    episode: int
    tick: int
    default: bool = False  # the "keep doing S_j" example recorded after a change
    correction: bool = False  # made while the learned HFA ran autonomously

    def row(self) -> list[float]:
        return [*self.features, 1.0 if self.done else 0.0]


@dataclass(frozen=True)
class Correction:
    """One correction: in ``state`` with ``features`` the HFA chose ``wrong``; the
    trainer said ``right``. ``kind`` is "noise" (bad examples were found nearby and
    removed) or "undersampling" (none nearby: the correction was just added)."""

    state: str
    features: tuple[float, ...]
    done: bool
    wrong: str
    right: str
    kind: str
    removed: tuple[Example, ...]
    added: tuple[Example, ...]


class TrainingSession:
    """Train the HFA ``name`` from demonstrations.

    ``states``: atomic behavior names, library behavior names, ``(name, bindings)``
    pairs such as ``("go-to", {"A": "nearest-food"})``, or :class:`State` objects
    (to choose the state's name). ``done`` is always available. ``features``: the
    HFA's selected features, names (their kind is read from the world at ``start``)
    or ``(name, kind)`` pairs, parameterized ones included (``distance-to(A)``).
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
        seed: int | None = 0,
        min_leaf: int = 1,
        confidence: float = 0.25,
        prune: bool = True,
        description: str = "",
    ):
        if not is_valid_name(name):
            raise ValidationError(f"session name {name!r} is not a valid behavior name")
        self.name = name
        self.parameters = tuple(parameters)
        self.description = description
        self.library = library
        self.min_leaf, self.confidence, self.prune = min_leaf, confidence, prune
        self.seed = seed
        self._state_specs = [_spec(s) for s in states]
        self.states = self._build_states()
        self._feature_specs = [_feature_spec(f) for f in features]
        self.features: tuple[Feature, ...] | None = self._known_features()
        self._examples: list[Example] = []
        self._removed: set[int] = set()
        self._next_id = 0
        self.episode = -1
        self.tick = 0
        self._episode_open = False
        #: the learned HFA that runs while autonomous (None: demonstrating)
        self.learned: HFA | None = None
        #: the learned decision of this tick while autonomous (what a correction fixes)
        self.upcoming: str | None = None
        self.corrections: list[Correction] = []
        self._undo: list[list[int]] = []
        self._log_path = Path(log) if log is not None else None
        if (
            self._log_path is not None
            and self._log_path.exists()
            and self._log_path.stat().st_size > 0
        ):
            self._replay_log()
        elif self._log_path is not None:
            self._append({"type": "session", **self._header()})

    # -- definition -------------------------------------------------------------------

    def _build_states(self) -> tuple[State, ...]:
        out = [State(START, IDLE)]
        names: set[str] = {START}
        raw = []
        for spec in self._state_specs:
            behavior = spec["behavior"]
            lib = self.library
            if lib is not None and behavior in lib:
                b: str | HFA = lib[behavior]
            elif behavior == DONE_BEHAVIOR:
                continue
            elif spec.get("bindings"):
                raise ValidationError(
                    f"session {self.name!r}: state {behavior!r} has bindings but is "
                    "not a library behavior"
                    + ("" if lib is None else f"; library: {sorted(lib)}")
                )
            else:
                b = behavior
            raw.append((spec, b))
        counts: dict[str, int] = {}
        for spec, _ in raw:
            counts[spec["behavior"]] = counts.get(spec["behavior"], 0) + 1
        for spec, b in raw:
            sname = spec.get("name")
            if sname is None:
                sname = spec["behavior"]
                if counts[sname] > 1:  # go-to twice: go-to-A, go-to-B
                    sname = "-".join([sname, *spec.get("bindings", {}).values()])
            if sname in names:
                raise ValidationError(
                    f"session {self.name!r}: two states named {sname!r}; give them "
                    "names with State(name, behavior, bindings)"
                )
            names.add(sname)
            out.append(State(sname, b, spec.get("bindings", {})))
        out.append(State(DONE_BEHAVIOR, DONE_BEHAVIOR))
        # check bindings and recursion now, with a throwaway HFA
        stay = [
            Constant(START)
            if s.behavior == DONE_BEHAVIOR
            else Constant(out[1].name if s.name == START and len(out) > 2 else s.name)
            for s in out
        ]
        if len(out) == 2:  # only start and done: nothing to demonstrate
            raise ValidationError(f"session {self.name!r}: no states to demonstrate")
        HFA(self.name, tuple(out), (), tuple(stay), self.parameters)
        return tuple(out)

    def use_library(self, library: Mapping[str, HFA]) -> None:
        """Resolve the library states against ``library`` (for example after a child
        behavior was retrained); the examples stay as they are."""
        if self._episode_open:
            raise HFAError(f"session {self.name!r}: end the episode first")
        self.library = library
        self.states = self._build_states()

    def _known_features(self) -> tuple[Feature, ...] | None:
        if all(k is not None for _, k in self._feature_specs):
            return tuple(Feature(n, k) for n, k in self._feature_specs)
        return None

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    def _header(self) -> dict:
        return {
            "version": LOG_VERSION,
            "name": self.name,
            "states": self._state_specs,
            "features": [list(f) for f in self._feature_specs],
            "parameters": list(self.parameters),
            "description": self.description,
            "settings": {"seed": self.seed, "min_leaf": self.min_leaf,
                         "confidence": self.confidence, "prune": self.prune},
        }

    # -- episodes ---------------------------------------------------------------------

    def start(
        self, env: object, agent: str | int = 0, bind: Mapping[str, str] | None = None
    ) -> None:
        """Begin an episode on ``agent`` of ``env``; ``bind`` grounds the parameters
        for this episode only."""
        if self._episode_open:
            self.end_episode()
        self.columns, self.actions = schema_of(env)
        world = getattr(env, "unwrapped", env)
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
        self.binding = bind
        self._width = len(self.columns)
        if self.features is None:
            kinds = dict(
                zip(self.columns, getattr(world, "column_kinds", ()), strict=False)
            )
            feats = []
            for n, k in self._feature_specs:
                if k is None:
                    col = Feature(n, "continuous").ground(bind)
                    if col not in kinds:
                        raise GroundingError(
                            f"session {self.name!r}: feature {n!r} grounds to {col!r}, "
                            "which the world does not have; "
                            f"columns: {list(self.columns)}"
                        )
                    k = kinds[col]
                feats.append(Feature(n, k))
            self.features = tuple(feats)
        self._cols = feature_columns(
            _FeatureHolder(self.name, self.features), bind, self.columns
        )
        self._children: dict[int, Node] = {
            i: Node(
                s.behavior,
                child_binding(bind, s.bindings),
                self.columns,
                self.actions,
                depth=1,
            )
            for i, s in enumerate(self.states)
            if isinstance(s.behavior, HFA)
        }
        self._action_of = state_actions(
            _StatesHolder(self.name, self.states), self.actions
        )
        self.agent = agent
        self.episode += 1
        self._episode_open = True
        self.state = 0
        self.done = False
        self.tick = 0
        self._key = int(
            agent_keys(None if self.seed is None else [self.seed, self.episode], 1)[0]
        )
        self._append(
            {
                "type": "episode",
                "episode": self.episode,
                "bind": bind,
                "features": [f.to_json() for f in self.features],
            }
        )

    @property
    def current(self) -> str:
        """The state the demonstrated HFA is in."""
        return self.states[self.state].name

    @property
    def child_done(self) -> bool:
        child = self._children.get(self.state)
        return bool(child.done) if child is not None else False

    def selected(self, row: Sequence[float] | np.ndarray) -> tuple[float, ...]:
        """The selected feature values of an observation row, in order."""
        return tuple(float(row[c]) for c in self._cols)

    def act(self, obs_row: Sequence[float] | np.ndarray, choice: Choice = None) -> int:
        """One tick, as the runtime runs it: first the transition (the current child
        HFA takes its own; this HFA's is the demonstrator's ``choice``), then the
        behavior of the state it is in. Returns the action index for the agent.

        ``choice`` is a state name, None (keep the current state), or a callable
        ``choice(done) -> name | None`` that sees the done flag the current child has
        just raised. ``obs_row`` is the agent's observation (all world columns): the
        world as the last action left it, which is what the transition functions
        read. Start costs the first tick, so a choice is taken from the second on.
        """
        if not self._episode_open:
            raise HFAError(f"session {self.name!r}: call start(env, agent) first")
        if len(obs_row) != self._width:
            raise ValueError(
                f"session {self.name!r}: an observation row has {self._width} values "
                f"(the world's columns), got {len(obs_row)}"
            )
        if isinstance(choice, str):
            self._state_of(choice)  # a bad key fails before anything moves
        if self.tick > 0:
            s = self.state
            child = self._children.get(s)
            if child is not None:
                child.decide(obs_row, self._key, self.tick, True)
            done = bool(child.done) if child is not None else False
            f = self.selected(obs_row)
            self.upcoming = None
            if self.learned is not None and self.states[s].behavior != DONE_BEHAVIOR:
                self.upcoming = self._learned_next(s, f, done)
            if callable(choice):
                choice = choice(done)
            if self.states[s].behavior == DONE_BEHAVIOR:
                nxt = 0  # done always goes to start, whatever was pressed
            elif self.upcoming is not None:  # autonomous: a press is a correction
                if choice is not None and choice != self.upcoming:
                    nxt = self._state_of(choice)
                    self.correct(s, f, done, self.upcoming, choice)
                else:
                    nxt = self._state_of(self.upcoming) if self.upcoming != START else s
            elif choice is None:
                nxt = s
            else:
                nxt = self._state_of(choice)
            if nxt != s:
                if self.upcoming is None:
                    self._record(s, f, done, nxt, default=False)
                    if self.states[nxt].behavior != DONE_BEHAVIOR and nxt != 0:
                        self._record(nxt, f, False, nxt, default=True)
                if nxt in self._children:
                    self._children[nxt].reset()
            self.state = nxt
        self.tick += 1
        return self._perform()

    def _perform(self) -> int:
        child = self._children.get(self.state)
        if child is not None:
            return child.perform()
        if self.states[self.state].behavior == DONE_BEHAVIOR:
            self.done = True
        return self._action_of[self.state]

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
    ) -> Example:
        if self.states[s].behavior == DONE_BEHAVIOR:
            # done -> start is fixed by the model; nothing to learn
            return None  # type: ignore[return-value]
        ex = Example(
            self._next_id,
            self.states[s].name,
            f,
            done,
            self.states[nxt].name,
            self.episode,
            self.tick,
            default,
            correction,
        )
        self._next_id += 1
        self._examples.append(ex)
        self._append({"type": "example", **_example_json(ex)})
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
            return self._record(
                names.index(state),
                tuple(float(v) for v in features),
                done,
                names.index(next_state),
                default,
            )
        finally:
            self.tick = saved

    def end_episode(self) -> None:
        if self._episode_open:
            self._append({"type": "end", "episode": self.episode, "ticks": self.tick})
        self._episode_open = False

    # -- examples ---------------------------------------------------------------------

    @property
    def examples(self) -> list[Example]:
        """The examples in force, in the order they were made."""
        return [e for e in self._examples if e.id not in self._removed]

    # -- autonomy, correction and unlearning ------------------------------------------

    def autonomous(self, hfa: HFA | None = None) -> HFA:
        """Train (or take ``hfa``) and let it run: from now on ``act`` follows the
        learned transitions, and a choice that differs from the learned decision is a
        correction (see :meth:`correct`). ``demonstrate()`` switches back."""
        self.learned = hfa if hfa is not None else self.train()
        return self.learned

    def demonstrate(self) -> None:
        self.learned = None
        self.upcoming = None

    def _learned_next(self, s: int, f: tuple[float, ...], done: bool) -> str:
        hfa = self.learned
        assert hfa is not None
        name = self.states[s].name
        if name not in hfa.state_names:
            return name  # a state the learned HFA dropped: it never left it
        t = hfa.transitions[hfa.state_index(name)]
        if isinstance(t, Constant):
            return t.to
        if isinstance(t, Tree):
            leaf = t.tree.apply_one([*f, 1.0 if done else 0.0])
            u = uniform(self._key, self.tick * DRAWS_PER_TICK)
            return str(t.tree.classes_[t.tree.draw(leaf, u)])
        raise HFAError(f"session {self.name!r}: cannot run transition {t!r}")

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
        ``right``). With unlearning (``self.unlearn``, on by default) the examples that
        produced the wrong decision are looked for: those of the same state, in the
        same leaf of its tree, labelled ``wrong``, within ``self.radius`` of the
        corrected features (per feature, as a share of the spread of that state's
        examples; categorical features and done must match). If there are some, the
        mistake was noise and they are removed, with the examples recorded at the
        same key press (a press makes a pair); if there are none, the tree
        generalized from too few examples and the correction alone is added. Removal
        is listed in the result and undone by :meth:`undo`.
        """
        s = state if isinstance(state, int) else self.state_names.index(state)
        f = tuple(float(v) for v in features)
        nxt = self._state_of(right)
        removed: list[Example] = []
        do_unlearn = self.unlearn if unlearn is None else unlearn
        if do_unlearn:
            # looked for before the correction is added: in the tree that decided
            culprits = self.culprits(self.states[s].name, f, done, wrong)
            removed = self._with_partners(culprits)
        added = [self._record(s, f, done, nxt, default=False, correction=True)]
        if self.states[nxt].behavior != DONE_BEHAVIOR:
            added.append(
                self._record(nxt, f, False, nxt, default=True, correction=True)
            )
        added = [a for a in added if a is not None]
        if removed:
            self._remove([e.id for e in removed])
        kind = "noise" if removed else "undersampling"
        c = Correction(
            self.states[s].name,
            f,
            done,
            wrong,
            right,
            kind,
            tuple(removed),
            tuple(added),
        )
        self.corrections.append(c)
        self._append({
            "type": "correction", "state": c.state, "features": list(c.features),
            "done": c.done, "wrong": c.wrong, "right": c.right, "kind": c.kind,
            "removed": [e.id for e in c.removed], "added": [e.id for e in c.added],
        })
        if self.learned is not None:
            self.learned = self.train()
        return c

    #: neighbourhood of a correction, as a share of each feature's spread
    radius: float = 0.15
    #: whether corrections unlearn (remove the examples behind the mistake)
    unlearn: bool = True

    def culprits(
        self, state: str, f: Sequence[float], done: bool, wrong: str
    ) -> list[Example]:
        """The examples behind a wrong decision (see :meth:`correct`): in the same
        leaf as the corrected features, labelled ``wrong``, and near them on every
        feature the tree tested on the way to that leaf (features the decision did
        not look at cannot have caused it)."""
        exs = [e for e in self.examples if e.state == state]
        bad = [e for e in exs if e.next == wrong and not e.correction]
        if not bad or self.features is None:
            return []
        row = [*f, 1.0 if done else 0.0]
        kinds = [k.kind.value for k in self.features] + ["categorical"]
        tree = self._state_tree(state, exs)
        if tree is not None:
            leaf, used = _leaf_and_path(tree, row)
            bad = [e for e in bad if tree.apply_one(e.row()) == leaf]
        else:  # one class only: the decision looked at nothing, so at everything
            used = set(range(len(row)))
        x = np.array([e.row() for e in exs], dtype=np.float64)
        spread = np.ptp(x, axis=0)
        r = self.radius
        out = []
        for e in bad:
            er = e.row()
            near = True
            for j in sorted(used):  # features the decision did not test can't be it
                a, b = er[j], row[j]
                if kinds[j] == "categorical":
                    near = a == b
                elif kinds[j] == "toroidal":
                    near = abs((a - b + np.pi) % (2 * np.pi) - np.pi) <= r * np.pi
                else:
                    near = abs(a - b) <= r * max(spread[j], 1e-9)
                if not near:
                    break
            if near:
                out.append(e)
        return out

    def _state_tree(self, state: str, exs: list[Example]) -> DecisionTree | None:
        if len({e.next for e in exs}) < 2:
            return None
        return self._fit([e.row() for e in exs], [e.next for e in exs])

    def _with_partners(self, examples: list[Example]) -> list[Example]:
        """A key press records a pair (the transition and its default). A bad press
        takes its default with it ("keep doing the wrong thing" is as wrong); a bad
        default does not take the press that entered its state, which belongs to
        another state's decision, one nobody corrected."""
        if not examples:
            return []
        presses = {(e.episode, e.tick, e.next) for e in examples if not e.default}
        out = {e.id: e for e in examples}
        for e in self.examples:
            if e.default and not e.correction and \
                    (e.episode, e.tick, e.state) in presses:
                out[e.id] = e
        return sorted(out.values(), key=lambda e: e.id)

    def _remove(self, ids: list[int]) -> None:
        self._removed.update(ids)
        self._undo.append(ids)
        self._append({"type": "remove", "ids": ids})

    def remove(self, ids: Iterable[int]) -> None:
        """Remove examples by id (undoable)."""
        ids = [int(i) for i in ids]
        known = {e.id for e in self._examples}
        unknown = [i for i in ids if i not in known]
        if unknown:
            raise ValidationError(
                f"session {self.name!r}: no examples with ids {unknown}"
            )
        self._remove(ids)

    def undo(self) -> list[int]:
        """Put back the examples of the last removal; returns their ids."""
        if not self._undo:
            return []
        ids = self._undo.pop()
        self._removed.difference_update(ids)
        self._append({"type": "restore", "ids": ids})
        if self.learned is not None:
            self.learned = self.train()
        return ids

    @property
    def removed(self) -> list[Example]:
        return [e for e in self._examples if e.id in self._removed]

    def report(self) -> TrainingReport:
        """What a trainer needs to see: examples per state, how well each state's
        tree fits them, what was never demonstrated, features that never varied,
        and leaves decided by one or two examples."""
        from hfa_marl.feedback import build_report

        return build_report(self)

    # -- training ---------------------------------------------------------------------

    def _fit(
        self, rows: Sequence[Sequence[float]], labels: Sequence[str]
    ) -> DecisionTree:
        assert self.features is not None
        kinds = [f.kind.value for f in self.features] + [FeatureKind.CATEGORICAL.value]
        return DecisionTree(
            kinds=kinds,
            stochastic=True,
            min_leaf=self.min_leaf,
            confidence=self.confidence,
            prune=self.prune,
        ).fit(np.array(rows, dtype=np.float64), np.array(labels, dtype=str))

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
            transitions.append(Tree(self._fit([e.row() for e in exs], labels)))
        return HFA(
            name=self.name,
            states=tuple(kept),
            features=self.features,
            transitions=tuple(transitions),
            parameters=self.parameters,
            description=self.description,
        )

    # -- the log ----------------------------------------------------------------------

    @property
    def log_path(self) -> Path | None:
        return self._log_path

    def _append(self, record: dict) -> None:
        if self._log_path is None:
            return
        line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
        self._log_path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self._log_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        try:
            os.write(fd, line)  # one write per record: a kill leaves whole lines
        finally:
            os.close(fd)

    def _replay_log(self) -> None:
        path = self._log_path
        assert path is not None
        records = read_log(path)
        header = records[0]
        mine = self._header()
        for key in ("name", "states", "features", "parameters"):
            if header.get(key) != mine[key]:
                raise ValidationError(
                    f"{path}: line 1: {key}: the log was made by a different session "
                    f"({header.get(key)!r} != {mine[key]!r})"
                )
        for lineno, r in enumerate(records[1:], 2):
            kind = r.get("type")
            try:
                if kind == "episode":
                    self.episode = int(r["episode"])
                    if self.features is None:
                        self.features = tuple(
                            Feature(f["name"], f["kind"]) for f in r["features"]
                        )
                elif kind == "example":
                    ex = Example(
                        id=int(r["id"]),
                        state=str(r["state"]),
                        features=tuple(float(v) for v in r["features"]),
                        done=bool(r["done"]),
                        next=str(r["next"]),
                        episode=int(r["episode"]),
                        tick=int(r["tick"]),
                        default=bool(r.get("default", False)),
                        correction=bool(r.get("correction", False)),
                    )
                    self._examples.append(ex)
                    self._next_id = max(self._next_id, ex.id + 1)
                elif kind == "remove":
                    ids = [int(i) for i in r["ids"]]
                    self._removed.update(ids)
                    self._undo.append(ids)
                elif kind == "restore":
                    ids = [int(i) for i in r["ids"]]
                    self._removed.difference_update(ids)
                    if self._undo and sorted(self._undo[-1]) == sorted(ids):
                        self._undo.pop()
                elif kind == "correction":
                    by_id = {e.id: e for e in self._examples}
                    self.corrections.append(Correction(
                        str(r["state"]), tuple(float(v) for v in r["features"]),
                        bool(r["done"]), str(r["wrong"]), str(r["right"]),
                        str(r["kind"]),
                        tuple(by_id[int(i)] for i in r["removed"] if int(i) in by_id),
                        tuple(by_id[int(i)] for i in r["added"] if int(i) in by_id),
                    ))
                elif kind in ("end", "session"):
                    pass
                else:
                    raise ValidationError(f"unknown record type {kind!r}")
            except (KeyError, TypeError, ValueError) as err:
                raise ValidationError(
                    f"{path}: line {lineno}: bad record: {err}"
                ) from err

    @classmethod
    def resume(
        cls, log: str | Path, library: Mapping[str, HFA] | None = None, **kwargs: Any
    ) -> TrainingSession:
        """Rebuild a session from its log alone."""
        header = read_log(Path(log))[0]
        return cls(
            header["name"],
            header["states"],
            [tuple(f) if f[1] is not None else f[0] for f in header["features"]],
            header.get("parameters", ()),
            library,
            log=log,
            description=header.get("description", ""),
            **{**header.get("settings", {}), **kwargs},  # the log's, unless overridden
        )


def _leaf_and_path(tree: DecisionTree, row: Sequence[float]) -> tuple[int, set[int]]:
    """The leaf a row reaches and the features tested on the way."""
    used: set[int] = set()
    i = 0
    kinds = tree.kinds_
    while tree.node_feature_[i] >= 0:
        j = int(tree.node_feature_[i])
        used.add(j)
        x = float(row[j])
        if kinds[j] == "toroidal":
            x = x - 2 * np.pi * np.floor(x / (2 * np.pi))
            x = 0.0 if x >= 2 * np.pi else x
        inside = tree.node_lo_[i] <= x < tree.node_hi_[i]
        i = int(tree.node_inside_[i] if inside else tree.node_outside_[i])
    return int(tree.node_leaf_[i]), used


def read_log(path: Path) -> list[dict]:
    """The records of a demonstration log. A torn last line (a kill mid-write) is
    dropped from the file so that appending can go on."""
    try:
        data = path.read_bytes()
    except OSError as err:
        raise ValidationError(f"{path}: cannot read the log: {err.strerror}") from err
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n") + 1
        with open(path, "r+b") as fh:
            fh.truncate(cut)
        data = data[:cut]
    records = []
    for lineno, line in enumerate(
        data.decode("utf-8", errors="strict").splitlines(), 1
    ):
        if not line.strip():
            continue
        try:
            rec = json.loads(line)
        except json.JSONDecodeError as err:
            raise ValidationError(
                f"{path}: line {lineno}: invalid JSON: {err.msg}"
            ) from err
        if not isinstance(rec, dict):
            raise ValidationError(f"{path}: line {lineno}: expected an object")
        records.append(rec)
    if not records or records[0].get("type") != "session":
        raise ValidationError(f"{path}: line 1: not a demonstration log (no header)")
    if records[0].get("version") != LOG_VERSION:
        raise ValidationError(
            f"{path}: line 1: version: unknown log version "
            f"{records[0].get('version')!r}"
        )
    return records


def _example_json(ex: Example) -> dict:
    d = asdict(ex)
    d["features"] = list(ex.features)
    return d


def _spec(s: str | tuple | State | Mapping) -> dict:
    if isinstance(s, State):
        spec = {"name": s.name, "behavior": s.behavior_name}
        if s.bindings:
            spec["bindings"] = dict(s.bindings)
        return spec
    if isinstance(s, str):
        return {"behavior": s}
    if isinstance(s, tuple) and len(s) == 2 and isinstance(s[1], Mapping):
        return {"behavior": str(s[0]), "bindings": dict(s[1])}
    if isinstance(s, Mapping) and "behavior" in s:
        return {
            k: (dict(v) if k == "bindings" else v)
            for k, v in s.items()
            if k in ("name", "behavior", "bindings")
        }
    raise ValidationError(
        f"state {s!r}: expected a behavior name, (name, bindings), a State or "
        "{'name':..., 'behavior':..., 'bindings':...}"
    )


def _feature_spec(f: str | Feature | tuple[str, str]) -> tuple[str, str | None]:
    if isinstance(f, Feature):
        return f.name, f.kind.value
    if isinstance(f, str):
        if f == DONE:
            raise ValidationError("'done' is always available; do not select it")
        Feature(f, "continuous")  # syntax check
        return f, None
    if isinstance(f, tuple | list) and len(f) == 2:
        return Feature(f[0], f[1]).name, FeatureKind.parse(f[1]).value
    raise ValidationError(f"feature {f!r}: expected a name or a (name, kind) pair")


@dataclass(frozen=True)
class _FeatureHolder:
    name: str
    features: tuple[Feature, ...]


@dataclass(frozen=True)
class _StatesHolder:
    name: str
    states: tuple[State, ...]
