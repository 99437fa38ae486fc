"""What a training session trains: the states the trainer may choose, the features
the learned transitions read, the parameters (the paper's Figure 3: "feature
selection and target assignment").

A :class:`SessionSpec` is a value: the states and features as the trainer gave them,
normalized to plain data, so that it is written into the demonstration log's header
and compared with a log that a session carries on from. It resolves the library
states against a library (:meth:`SessionSpec.states_in`), reads the kinds of features
given by name off a world's columns, and builds the HFA a session runs while it
records (:func:`staying`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from hfa_marl.errors import GroundingError, ValidationError
from hfa_marl.features import DONE, Feature, FeatureKind, is_valid_name
from hfa_marl.model import DONE_BEHAVIOR, HFA, IDLE, START, Constant, State

__all__ = ["SessionSpec", "staying"]


@dataclass(frozen=True)
class SessionSpec:
    """The definition of the HFA a session trains, as the trainer gave it.

    ``states``: one dict per state (``behavior``, optional ``name`` and ``bindings``);
    ``features``: ``(name, kind or None)`` pairs (None: read from the world).
    """

    name: str
    states: tuple[dict[str, Any], ...]
    features: tuple[tuple[str, str | None], ...]
    parameters: tuple[str, ...] = ()
    description: str = ""

    @classmethod
    def of(
        cls,
        name: str,
        states: Sequence[str | tuple | State | Mapping],
        features: Sequence[str | Feature | tuple[str, str]],
        parameters: Sequence[str] = (),
        description: str = "",
    ) -> SessionSpec:
        """Normalize what a trainer passes (see :class:`~hfa_marl.TrainingSession`)."""
        if not is_valid_name(name):
            raise ValidationError(f"session {name!r}: not a valid behavior name")
        return cls(name, tuple(_state_spec(s) for s in states),
                   tuple(_feature_spec(f) for f in features), tuple(parameters),
                   description)

    def header(self) -> dict[str, Any]:
        """The log header's form (JSON lists)."""
        return {
            "name": self.name,
            "states": [dict(s) for s in self.states],
            "features": [list(f) for f in self.features],
            "parameters": list(self.parameters),
            "description": self.description,
        }

    def mismatch(self, header: Mapping[str, Any]) -> str | None:
        """The first field in which a log's header disagrees with this spec."""
        mine = self.header()
        for key in ("name", "states", "features", "parameters"):
            if header.get(key) != mine[key]:
                return (f"{key}: the log was made by a different session "
                        f"({header.get(key)!r} != {mine[key]!r})")
        return None

    def states_in(self, library: Mapping[str, HFA] | None) -> tuple[State, ...]:
        """The session's states: start, the chosen ones (library behaviors resolved
        in ``library``), done. Checks names, bindings and recursion."""
        out = [State(START, IDLE)]
        names: set[str] = {START}
        raw = []
        for spec in self.states:
            behavior = spec["behavior"]
            if library is not None and behavior in library:
                b: str | HFA = library[behavior]
            elif behavior == DONE_BEHAVIOR:
                continue
            elif spec.get("bindings"):
                raise ValidationError(
                    f"session {self.name!r}: state {behavior!r} has bindings but is "
                    "not a library behavior"
                    + ("" if library is None else f"; library: {sorted(library)}")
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
        if len(out) == 2:  # only start and done: nothing to demonstrate
            raise ValidationError(f"session {self.name!r}: no states to demonstrate")
        states = tuple(out)
        staying(self.name, states, (), self.parameters)  # bindings and recursion
        return states

    def known_features(self) -> tuple[Feature, ...] | None:
        """The features, if every kind was given; else None (read at start)."""
        if all(k is not None for _, k in self.features):
            return tuple(Feature(n, k) for n, k in self.features)
        return None

    def ground_kinds(self, columns: Sequence[str], kinds: Sequence[str],
                     bind: Mapping[str, str]) -> tuple[Feature, ...]:
        """The features, the kinds of those given by name read off the world's
        columns under ``bind``."""
        kind_of = dict(zip(columns, kinds, strict=False))
        out = []
        for n, k in self.features:
            if k is None:
                col = Feature(n, "continuous").ground(bind)
                if col not in kind_of:
                    raise GroundingError(
                        f"session {self.name!r}: feature {n!r} grounds to {col!r}, "
                        f"which the world does not have; columns: {list(columns)}"
                    )
                k = kind_of[col]
            out.append(Feature(n, k))
        return tuple(out)


def staying(name: str, states: tuple[State, ...], features: Sequence[Feature],
            parameters: Sequence[str]) -> HFA:
    """The session's states as an HFA whose every state stays put (start goes to
    the first other state, done to start): what a session runs, its own
    transitions being taken by the demonstrator or a learned HFA. Building it
    checks the states' bindings and recursion."""
    stay = [
        Constant(START) if s.behavior == DONE_BEHAVIOR
        else Constant(states[1].name if s.name == START else s.name)
        for s in states
    ]
    return HFA(name, states, tuple(features), tuple(stay), tuple(parameters))


def _state_spec(s: str | tuple | State | Mapping) -> dict:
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
