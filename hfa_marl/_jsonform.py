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
            tree = DecisionTree.from_dict(tree_data, where=f"{tp}.tree")
            depth = tree_depth(tree_data["nodes"])
            if depth > MAX_TREE_DEPTH:
                raise ValidationError(
                    f"{tp}.tree.nodes: the tree is {depth} levels deep (at most "
                    f"{MAX_TREE_DEPTH})"
                )
            transitions.append(Tree(tree))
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


# ------------------------------------------------------------ hostile files

#: The most bytes a library, manifest or records file may hold (16 MiB; the shipped
#: behaviors are a few KB each). Override with the ``HFA_MARL_MAX_FILE_BYTES``
#: environment variable or the ``max_bytes`` parameter of the readers.
MAX_FILE_BYTES = 16 * 1024 * 1024
#: The deepest nesting of objects and lists a JSON file may have (a behavior file
#: nests 6 levels; records 3).
MAX_JSON_DEPTH = 32
#: The most digits an integer in a JSON file may have.
MAX_INT_DIGITS = 100
#: The deepest a decision tree in a behavior file may be (a learned C4.5 tree is a
#: few dozen levels at most; deeper ones would exhaust the recursion of the tools
#: that draw and print trees).
MAX_TREE_DEPTH = 200


def max_file_bytes(max_bytes: int | None = None) -> int:
    """The size limit in force: ``max_bytes``, else ``$HFA_MARL_MAX_FILE_BYTES``,
    else :data:`MAX_FILE_BYTES`."""
    import os

    if max_bytes is not None:
        return int(max_bytes)
    env = os.environ.get("HFA_MARL_MAX_FILE_BYTES")
    if env:
        try:
            return int(env)
        except ValueError:
            raise ValueError(
                f"HFA_MARL_MAX_FILE_BYTES={env!r}: expected a number of bytes"
            ) from None
    return MAX_FILE_BYTES


def read_regular(path: Any, error: type[Exception], max_bytes: int | None = None,
                 what: str = "file") -> bytes:
    """The bytes of ``path``, which must be a regular file of at most the size
    limit: a FIFO, a device (``/dev/zero``), a socket or a folder raises ``error``
    at once instead of hanging or reading forever."""
    import os
    import stat

    limit = max_file_bytes(max_bytes)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0)
                     | getattr(os, "O_CLOEXEC", 0))
    except FileNotFoundError:
        raise error(f"{path}: no such {what}") from None
    except OSError as err:
        raise error(f"{path}: cannot be read: {err.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            kind = ("a FIFO" if stat.S_ISFIFO(st.st_mode)
                    else "a folder" if stat.S_ISDIR(st.st_mode)
                    else "a device" if stat.S_ISCHR(st.st_mode) or stat.S_ISBLK(
                        st.st_mode)
                    else "a socket" if stat.S_ISSOCK(st.st_mode) else "special")
            raise error(f"{path}: not a regular file ({kind}); a {what} must be one")
        if st.st_size > limit:
            raise error(
                f"{path}: {st.st_size} bytes, over the limit of {limit} bytes for a "
                f"{what} (set HFA_MARL_MAX_FILE_BYTES to raise it)"
            )
        chunks, total = [], 0
        while True:
            try:
                chunk = os.read(fd, min(1 << 20, limit + 1 - total))
            except OSError as err:
                raise error(f"{path}: cannot be read: {err.strerror}") from None
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > limit:
                raise error(
                    f"{path}: over the limit of {limit} bytes for a {what} (it grew "
                    "while being read; set HFA_MARL_MAX_FILE_BYTES to raise it)"
                )
        return b"".join(chunks)
    finally:
        os.close(fd)


class _BigInt(str):
    """An integer literal too long to convert (found and reported by :func:`loads`)."""


def _parse_int(text: str) -> int | _BigInt:
    digits = len(text.lstrip("-"))
    return int(text) if digits <= MAX_INT_DIGITS else _BigInt(text)


def json_path(parts: list) -> str:
    out = ""
    for p in parts:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out or "<root>"


def loads(text: str, where: Any, error: type[Exception],
          max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Parse JSON strictly: every problem (bad syntax, nesting deeper than
    ``max_depth``, an integer of more than :data:`MAX_INT_DIGITS` digits) raises
    ``error`` naming ``where`` and the line and column or the JSON path."""
    import json

    try:
        data = json.loads(text, parse_int=_parse_int)
    except json.JSONDecodeError as err:
        raise error(
            f"{where}: invalid JSON at line {err.lineno} column {err.colno}: {err.msg}"
        ) from None
    except RecursionError:
        line, col = _too_deep_at(text, max_depth)
        raise error(
            f"{where}: line {line} column {col}: JSON nested more than {max_depth} "
            "levels deep"
        ) from None
    except ValueError as err:  # pragma: no cover - parse_int guards the known one
        raise error(f"{where}: invalid JSON: {err}") from None
    stack: list[tuple[Any, list, int]] = [(data, [], 1)]
    while stack:
        value, parts, depth = stack.pop()
        if isinstance(value, _BigInt):
            raise error(
                f"{where}: {json_path(parts)}: an integer of {len(value.lstrip('-'))} "
                f"digits (at most {MAX_INT_DIGITS})"
            )
        if isinstance(value, dict | list):
            if depth > max_depth:
                raise error(
                    f"{where}: {json_path(parts)}: JSON nested more than {max_depth} "
                    "levels deep"
                )
            items = value.items() if isinstance(value, dict) else enumerate(value)
            for k, v in items:
                if isinstance(v, dict | list | _BigInt):
                    stack.append((v, [*parts, k], depth + 1))
    return data


def _too_deep_at(text: str, limit: int) -> tuple[int, int]:
    """Line and column where the nesting first goes deeper than ``limit``."""
    depth, in_str, esc, line, col = 0, False, False, 1, 0
    for ch in text:
        col += 1
        if ch == "\n":
            line, col = line + 1, 0
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            if depth > limit:
                return line, col
        elif ch in "]}":
            depth -= 1
    return line, col


def tree_depth(nodes: list) -> int:
    """Levels of a checked tree's flat node list (iterative: any depth is safe)."""
    best, stack = 0, [(0, 1)]
    while stack:
        i, d = stack.pop()
        best = max(best, d)
        nd = nodes[i]
        if isinstance(nd, dict) and "inside" in nd:
            stack.append((nd["inside"], d + 1))
            stack.append((nd["outside"], d + 1))
    return best
