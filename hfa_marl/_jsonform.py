"""Strict reading of the HFA file form, with JSON paths in every message.

Kept apart from :mod:`hfa_marl.model` so the model stays about the model. Every
problem becomes a :class:`ValidationError` whose message begins with the path of the
bad field (``states[2].hfa``); nothing from inside (KeyError, TypeError, IndexError)
escapes.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from hfa_marl.errors import ValidationError
from hfa_marl.features import KINDS, Feature, is_valid_name


def field(
    data: Any, key: str, types: type | tuple[type, ...], path: str, default: Any = ...
) -> Any:
    if not isinstance(data, dict):
        raise ValidationError(f"{path or '<root>'}: expected an object")
    here = f"{path}.{key}" if path else key
    if key not in data:
        if default is not ...:
            return default
        raise ValidationError(f"{here}: missing field")
    value = data[key]
    if isinstance(value, bool) and bool not in (
        types if isinstance(types, tuple) else (types,)
    ):
        raise ValidationError(f"{here}: expected {_tname(types)}, got a boolean")
    if not isinstance(value, types):
        raise ValidationError(
            f"{here}: expected {_tname(types)}, "
            f"got {type(value).__name__} {value!r:.60}"
        )
    return value


def no_extra(data: dict, allowed: set[str], path: str) -> None:
    """Unknown fields are errors: a typo must not be silently ignored."""
    extra = sorted(set(data) - allowed)
    if extra:
        raise ValidationError(
            f"{path or '<root>'}: unknown field {extra[0]!r}; "
            f"allowed: {sorted(allowed)}"
        )


def _tname(types: type | tuple[type, ...]) -> str:
    ts = types if isinstance(types, tuple) else (types,)
    names = {
        str: "a string",
        int: "an integer",
        float: "a number",
        list: "a list",
        dict: "an object",
        bool: "a boolean",
    }
    return " or ".join(names.get(t, t.__name__) for t in ts)


def hfa_from_json(
    data: Mapping[str, Any], resolve: Callable[[str], Any] | Mapping[str, Any]
):
    from hfa_marl.model import (
        HFA,
        SCHEMA_VERSION,
        Constant,
        State,
        Transition,
        Tree,
    )
    from hfa_marl.tree import DecisionTree

    lookup = resolve.__getitem__ if isinstance(resolve, Mapping) else resolve
    if not isinstance(data, dict):
        raise ValidationError("<root>: expected an object")
    no_extra(
        data,
        {
            "schema",
            "name",
            "description",
            "parameters",
            "features",
            "states",
            "transitions",
        },
        "",
    )
    schema = field(data, "schema", int, "")
    if schema != SCHEMA_VERSION:
        raise ValidationError(
            f"schema: unknown schema version {schema}; "
            f"this hfa-marl reads {SCHEMA_VERSION}"
        )
    name = field(data, "name", str, "")
    if not is_valid_name(name):
        raise ValidationError(f"name: {name!r} is not a valid behavior name")
    description = field(data, "description", str, "", default="")
    params = field(data, "parameters", list, "", default=[])
    for i, p in enumerate(params):
        if not isinstance(p, str) or not is_valid_name(p):
            raise ValidationError(
                f"parameters[{i}]: {p!r} is not a valid parameter name"
            )

    features = []
    for i, f in enumerate(field(data, "features", list, "")):
        fp = f"features[{i}]"
        fname = field(f, "name", str, fp)
        no_extra(f, {"name", "kind"}, fp)
        kind = field(f, "kind", str, fp)
        if kind not in KINDS:
            raise ValidationError(
                f"{fp}.kind: unknown feature kind {kind!r}; known: {list(KINDS)}"
            )
        try:
            features.append(Feature(fname, kind))
        except ValidationError as err:
            raise ValidationError(f"{fp}.name: {err}") from err

    states = []
    raw_states = field(data, "states", list, "")
    for i, s in enumerate(raw_states):
        sp = f"states[{i}]"
        sname = field(s, "name", str, sp)
        no_extra(s, {"name", "atomic", "hfa", "bindings"}, sp)
        has_atomic, has_hfa = "atomic" in s, "hfa" in s
        if has_atomic == has_hfa:
            raise ValidationError(f"{sp}: needs exactly one of 'atomic' or 'hfa'")
        if has_atomic:
            behavior = field(s, "atomic", str, sp)
            if "bindings" in s:
                raise ValidationError(
                    f"{sp}.bindings: atomic behaviors take no bindings"
                )
            states.append(State(sname, behavior))
        else:
            child_name = field(s, "hfa", str, sp)
            try:
                child = lookup(child_name)
            except (KeyError, LookupError) as err:
                raise ValidationError(
                    f"{sp}.hfa: behavior {child_name!r} is not in the library"
                    + (
                        f"; {err.args[0]}"
                        if err.args
                        and isinstance(err.args[0], str)
                        and err.args[0] != child_name
                        else ""
                    )
                ) from err
            bindings = field(s, "bindings", dict, sp, default={})
            for k, v in bindings.items():
                if not isinstance(v, str):
                    raise ValidationError(f"{sp}.bindings.{k}: expected a string")
            states.append(State(sname, child, bindings))

    transitions: list[Transition] = []
    raw_trans = field(data, "transitions", list, "")
    for i, t in enumerate(raw_trans):
        tp = f"transitions[{i}]"
        kind = field(t, "kind", str, tp)
        if kind in ("constant", "tree"):
            no_extra(t, {"kind", "to"} if kind == "constant" else {"kind", "tree"}, tp)
        if kind == "constant":
            transitions.append(Constant(field(t, "to", str, tp)))
        elif kind == "tree":
            tree_data = field(t, "tree", dict, tp)
            transitions.append(
                Tree(DecisionTree.from_dict(tree_data, where=f"{tp}.tree"))
            )
        else:
            raise ValidationError(
                f"{tp}.kind: unknown transition kind {kind!r}; "
                "known: ['constant', 'tree']"
            )

    try:
        return HFA(
            name=name,
            states=tuple(states),
            features=tuple(features),
            transitions=tuple(transitions),
            parameters=tuple(params),
            description=description,
        )
    except ValidationError as err:
        raise ValidationError(_locate(str(err), raw_states)) from err


def _locate(message: str, raw_states: list) -> str:
    """Prefix a model-level message with the JSON area it concerns."""
    for key in ("transitions[", "states["):
        pos = message.find(key)
        if pos >= 0:
            end = message.find("]", pos)
            return f"{message[pos : end + 1]}: {message}"
    return f"<root>: {message}"
