"""The HFA definition: states, selected features, one transition function per state.

An :class:`HFA` is an immutable value, validated when it is built and comparable by
value. Child behaviors are embedded as HFA objects (resolved from the library), so a
definition is self-contained; in JSON a child is referred to by name and the library
resolves it. Execution state (current state, done flags, random streams) lives in the
runtimes, never here.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any

from hfa_marl.errors import ValidationError
from hfa_marl.features import DONE, Feature, FeatureKind, is_valid_name
from hfa_marl.tree import DecisionTree

#: Behavior of the start state.
IDLE = "idle"
#: Behavior of the optional done state: raise the done flag.
DONE_BEHAVIOR = "done"
START = "start"

SCHEMA_VERSION = 1


# --------------------------------------------------------------------------- states


@dataclass(frozen=True)
class State:
    """One state of an HFA: a name and the behavior it performs.

    ``behavior`` is an atomic behavior's name (``"forward"``), ``"idle"`` (start),
    ``"done"``, or a child :class:`HFA`; ``bindings`` map each child parameter to a
    target of the parent (a ground target or one of the parent's parameters).
    """

    name: str
    behavior: str | HFA
    bindings: Mapping[str, str] = field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "bindings", MappingProxyType(dict(self.bindings)))

    def __reduce__(self) -> tuple:
        # a read-only mapping does not pickle; rebuild from a plain dict
        return (type(self), (self.name, self.behavior, dict(self.bindings)))

    @property
    def is_hfa(self) -> bool:
        return isinstance(self.behavior, HFA)

    @property
    def behavior_name(self) -> str:
        return self.behavior.name if isinstance(self.behavior, HFA) else self.behavior

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, State):
            return NotImplemented
        return (
            self.name == other.name
            and self.behavior == other.behavior
            and dict(self.bindings) == dict(other.bindings)
        )

    def __hash__(self) -> int:
        return hash(
            (self.name, self.behavior_name, tuple(sorted(self.bindings.items())))
        )

    def label(self) -> str:
        """``go-to(A=nearest-food)``: for display."""
        if not self.bindings:
            return self.behavior_name
        args = ", ".join(f"{k}={v}" for k, v in self.bindings.items())
        return f"{self.behavior_name}({args})"


# ---------------------------------------------------------------------- transitions


class Transition:
    """A transition function of one state: features (and the done flag) -> next state.

    Subclasses name the states they can return (``targets``) so that the HFA can check
    the start/done rules at construction.
    """

    def targets(self) -> tuple[str, ...] | None:
        """Every state this function can return, or None when unknowable (callables)."""
        raise NotImplementedError

    def to_json(self) -> dict:
        raise NotImplementedError


@dataclass(frozen=True, eq=False)
class Constant(Transition):
    """Always go to ``to`` (``to`` equal to the state itself means "stay put")."""

    to: str

    def targets(self) -> tuple[str, ...]:
        return (self.to,)

    def to_json(self) -> dict:
        return {"kind": "constant", "to": self.to}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Constant) and other.to == self.to

    def __hash__(self) -> int:
        return hash(("constant", self.to))


@dataclass(frozen=True, eq=False)
class Tree(Transition):
    """A decision tree over the HFA's selected features plus ``done`` (last column).

    The tree's classes are state names.
    """

    tree: DecisionTree

    def targets(self) -> tuple[str, ...]:
        return tuple(str(c) for c in self.tree.classes_)

    def to_json(self) -> dict:
        return {"kind": "tree", "tree": self.tree.to_dict()}

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Tree) and other.tree.to_dict() == self.tree.to_dict()

    def __hash__(self) -> int:
        return hash(("tree", tuple(self.targets())))


@dataclass(frozen=True, eq=False)
class Function(Transition):
    """A hand-written transition function.

    ``fn(features, done) -> state name``, where ``features`` maps each selected feature
    name (as written in the HFA, e.g. ``distance-to(A)``) to its value. With
    ``vectorized=True`` the values are arrays over agents, ``done`` is a bool array, and
    ``fn`` returns a sequence of state names; the vectorized runtime then calls it once
    per state per tick instead of once per agent. Not serializable: the library stores
    learned and fixed trees only.
    """

    fn: Callable[..., Any]
    returns: tuple[str, ...] | None = None
    vectorized: bool = False

    def targets(self) -> tuple[str, ...] | None:
        return self.returns

    def to_json(self) -> dict:
        raise ValidationError(
            "a hand-written Function transition cannot be saved to JSON; "
            "use a fixed tree (DecisionTree.from_dict) to store a hand-written HFA"
        )

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Function) and other.fn is self.fn

    def __hash__(self) -> int:
        return hash(("function", id(self.fn)))


# ------------------------------------------------------------------------------ HFA


@dataclass(frozen=True, eq=False)
class HFA:
    """A hierarchical finite-state automaton (one behavior of the library).

    ``states[0]`` is ``start`` (behavior ``idle``); an optional state with behavior
    ``done`` raises the done flag. ``transitions[i]`` is the transition function of
    ``states[i]``. ``parameters`` are the unbound targets (``A``) this HFA exposes.
    """

    name: str
    states: tuple[State, ...]
    features: tuple[Feature, ...]
    transitions: tuple[Transition, ...]
    parameters: tuple[str, ...] = ()
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "states", tuple(self.states))
        object.__setattr__(
            self,
            "features",
            tuple(
                f if isinstance(f, Feature) else Feature(*_feature_pair(f))
                for f in self.features
            ),
        )
        object.__setattr__(self, "transitions", tuple(self.transitions))
        object.__setattr__(self, "parameters", tuple(self.parameters))
        self._validate()

    # -- validation ---------------------------------------------------------------

    def _validate(self) -> None:
        where = f"HFA {self.name!r}"
        if not is_valid_name(self.name):
            raise ValidationError(f"HFA name {self.name!r} is not a valid name")
        if not self.states:
            raise ValidationError(f"{where}: has no states")
        for i, s in enumerate(self.states):
            if not isinstance(s, State):
                raise ValidationError(f"{where}: states[{i}] is not a State: {s!r}")
        names = [s.name for s in self.states]
        for i, s in enumerate(self.states):
            if not is_valid_name(s.name):
                raise ValidationError(
                    f"{where}: states[{i}] name {s.name!r} is invalid"
                )
        dup = sorted({n for n in names if names.count(n) > 1})
        if dup:
            raise ValidationError(f"{where}: duplicate state names {dup}")
        start = self.states[0]
        if start.name != START or start.behavior != IDLE:
            raise ValidationError(
                f"{where}: states[0] must be the start state "
                f"(name 'start', behavior 'idle'), "
                f"got {start.name!r}/{start.behavior_name!r}"
            )
        dones = [i for i, s in enumerate(self.states) if s.behavior == DONE_BEHAVIOR]
        if len(dones) > 1:
            raise ValidationError(f"{where}: more than one done state: {dones}")

        # parameters
        for p in self.parameters:
            if not is_valid_name(p):
                raise ValidationError(f"{where}: parameter {p!r} is not a valid name")
        if len(set(self.parameters)) != len(self.parameters):
            raise ValidationError(f"{where}: duplicate parameters {self.parameters}")

        # features
        fnames = [f.name for f in self.features]
        if len(set(fnames)) != len(fnames):
            raise ValidationError(f"{where}: duplicate features {fnames}")
        if DONE in fnames:
            raise ValidationError(
                f"{where}: 'done' is implicit in every transition function; "
                "do not select it as a feature"
            )

        # child behaviors: bindings and recursion
        for i, s in enumerate(self.states):
            sw = f"{where}: states[{i}] ({s.name!r})"
            if isinstance(s.behavior, HFA):
                child = s.behavior
                missing = [p for p in child.parameters if p not in s.bindings]
                if missing:
                    raise ValidationError(
                        f"{sw}: parameter(s) {missing} of {child.name!r} are not bound"
                    )
                extra = [p for p in s.bindings if p not in child.parameters]
                if extra:
                    raise ValidationError(
                        f"{sw}: binds {extra}, which {child.name!r} does not have "
                        f"(its parameters: {list(child.parameters)})"
                    )
                for p, t in s.bindings.items():
                    if not is_valid_name(t):
                        raise ValidationError(f"{sw}: binding {p}={t!r} is not a name")
                if child.name == self.name or self.name in child.descendant_names():
                    raise ValidationError(
                        f"{sw}: recursion: {self.name!r} would contain itself "
                        f"through {child.name!r}"
                    )
            elif isinstance(s.behavior, str):
                if not is_valid_name(s.behavior):
                    raise ValidationError(
                        f"{sw}: behavior {s.behavior!r} is not a name"
                    )
                if s.bindings:
                    raise ValidationError(
                        f"{sw}: atomic behavior {s.behavior!r} takes no bindings"
                    )
            else:
                raise ValidationError(f"{sw}: behavior must be a name or an HFA")

        # transitions
        if len(self.transitions) != len(self.states):
            raise ValidationError(
                f"{where}: {len(self.states)} states but {len(self.transitions)} "
                "transition functions"
            )
        kinds = [f.kind.value for f in self.features] + [FeatureKind.CATEGORICAL.value]
        for i, (s, t) in enumerate(zip(self.states, self.transitions, strict=True)):
            tw = f"{where}: transitions[{i}] (state {s.name!r})"
            if not isinstance(t, Transition):
                raise ValidationError(f"{tw}: not a Transition: {t!r}")
            if isinstance(t, Tree):
                tr = t.tree
                if getattr(tr, "n_features_in_", None) != len(kinds):
                    raise ValidationError(
                        f"{tw}: tree reads {getattr(tr, 'n_features_in_', None)} "
                        f"columns, expected {len(kinds)} (the selected features + done)"
                    )
                if list(tr.kinds_) != kinds:
                    raise ValidationError(
                        f"{tw}: tree column kinds {list(tr.kinds_)} do not match the "
                        f"features' kinds {kinds}"
                    )
            targets = t.targets()
            if targets is None:
                continue
            for to in targets:
                if to not in names:
                    raise ValidationError(
                        f"{tw}: goes to unknown state {to!r}; states: {names}"
                    )
            if s.behavior == DONE_BEHAVIOR:
                if tuple(targets) != (START,):
                    raise ValidationError(f"{tw}: the done state must go to 'start'")
            elif START in targets:
                raise ValidationError(
                    f"{tw}: only the done state may transition to 'start'"
                )

    # -- structure ------------------------------------------------------------------

    def children(self) -> Iterator[HFA]:
        for s in self.states:
            if isinstance(s.behavior, HFA):
                yield s.behavior

    def descendant_names(self) -> set[str]:
        out: set[str] = set()
        for c in self.children():
            out.add(c.name)
            out |= c.descendant_names()
        return out

    def depth(self) -> int:
        """Levels of HFA in the hierarchy (an HFA over atomic behaviors has depth 1)."""
        return 1 + max((c.depth() for c in self.children()), default=0)

    def state_index(self, name: str) -> int:
        for i, s in enumerate(self.states):
            if s.name == name:
                return i
        raise KeyError(name)

    @property
    def state_names(self) -> tuple[str, ...]:
        return tuple(s.name for s in self.states)

    @property
    def done_index(self) -> int | None:
        for i, s in enumerate(self.states):
            if s.behavior == DONE_BEHAVIOR:
                return i
        return None

    def atomic_behaviors(self) -> set[str]:
        """Every atomic behavior this hierarchy can perform (idle included)."""
        out = {IDLE}
        for s in self.states:
            if isinstance(s.behavior, HFA):
                out |= s.behavior.atomic_behaviors()
            elif s.behavior != DONE_BEHAVIOR:
                out.add(s.behavior)
        return out

    # -- value semantics ---------------------------------------------------------------

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, HFA):
            return NotImplemented
        return (
            self.name == other.name
            and self.states == other.states
            and self.features == other.features
            and self.transitions == other.transitions
            and self.parameters == other.parameters
            and self.description == other.description
        )

    def __hash__(self) -> int:
        return hash((self.name, self.state_names, self.parameters))

    def __repr__(self) -> str:
        params = f"({', '.join(self.parameters)})" if self.parameters else ""
        return (
            f"<HFA {self.name}{params}: {len(self.states)} states, "
            f"features {[f.name for f in self.features]}>"
        )

    # -- JSON ------------------------------------------------------------------------

    def to_json(self) -> dict:
        """The file form: children by name (the library resolves them)."""
        states = []
        for s in self.states:
            entry: dict[str, Any] = {"name": s.name}
            if isinstance(s.behavior, HFA):
                entry["hfa"] = s.behavior.name
                if s.bindings:
                    entry["bindings"] = dict(s.bindings)
            else:
                entry["atomic"] = s.behavior
            states.append(entry)
        return {
            "schema": SCHEMA_VERSION,
            "name": self.name,
            "description": self.description,
            "parameters": list(self.parameters),
            "features": [f.to_json() for f in self.features],
            "states": states,
            "transitions": [t.to_json() for t in self.transitions],
        }

    @classmethod
    def from_json(
        cls, data: Mapping[str, Any], resolve: Callable[[str], HFA] | Mapping[str, HFA]
    ) -> HFA:
        """Build from the file form; ``resolve`` maps a child's name to its HFA.

        Raises :class:`ValidationError` whose message starts with the JSON path.
        """
        from hfa_marl._jsonform import hfa_from_json

        return hfa_from_json(data, resolve)


def _feature_pair(f: object) -> tuple[str, str]:
    if isinstance(f, tuple | list) and len(f) == 2:
        return str(f[0]), str(f[1])
    if isinstance(f, Mapping) and "name" in f and "kind" in f:
        return str(f["name"]), str(f["kind"])
    raise ValidationError(
        f"feature {f!r}: expected a Feature, a (name, kind) pair or "
        "{'name': ..., 'kind': ...}"
    )


# ------------------------------------------------------------------------- helpers


def start_state() -> State:
    return State(START, IDLE)


def done_state() -> State:
    return State(DONE_BEHAVIOR, DONE_BEHAVIOR)


def hand_written(
    name: str,
    states: Sequence[State | tuple],
    features: Sequence[Feature | tuple[str, str]],
    transitions: Mapping[str, Transition | Callable[..., str] | str],
    parameters: Sequence[str] = (),
    description: str = "",
) -> HFA:
    """Build an HFA by hand, the paper's "coding it by hand".

    ``states`` lists the non-start states (``start`` is added first); a state given as
    ``(name, behavior)`` or ``(name, behavior, bindings)``. ``transitions`` maps a state
    name to a :class:`Transition`, a plain callable ``fn(features, done) -> name`` or a
    state name (a constant). States missing from it stay put; ``done`` goes to start.
    """
    full = [start_state()]
    for s in states:
        full.append(s if isinstance(s, State) else State(*s))
    known = [s.name for s in full]
    unknown = [k for k in transitions if k not in known]
    if unknown:
        raise ValidationError(
            f"HFA {name!r}: transitions given for {unknown}, which are not states; "
            f"states: {known}"
        )
    if START not in transitions:
        first = known[1] if len(known) > 1 else "a state"
        raise ValidationError(
            f"HFA {name!r}: say where start goes, e.g. transitions={{'start': "
            f"{first!r}}}"
        )
    trans: list[Transition] = []
    for s in full:
        t = transitions.get(s.name)
        if s.behavior == DONE_BEHAVIOR and t is None:
            t = Constant(START)
        if t is None:
            t = Constant(s.name)
        elif isinstance(t, str):
            t = Constant(t)
        elif not isinstance(t, Transition):
            if not callable(t):
                raise ValidationError(
                    f"transition of {s.name!r} is not callable: {t!r}"
                )
            t = Function(t)
        trans.append(t)
    return HFA(
        name=name,
        states=tuple(full),
        features=tuple(features),  # type: ignore[arg-type]
        transitions=tuple(trans),
        parameters=tuple(parameters),
        description=description,
    )
