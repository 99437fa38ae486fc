"""Grounding a behavior against a world: bindings to ground targets, features to
column indices, atomic behaviors to action indices.

The core knows nothing about any world except what it offers: ``columns`` (the names
of its feature columns) and ``actions`` (its atomic behaviors, in action order).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

from hfa_marl.errors import GroundingError
from hfa_marl.model import DONE_BEHAVIOR, HFA, IDLE


@runtime_checkable
class World(Protocol):
    """What an HFA needs from a world: named feature columns and atomic actions."""

    @property
    def columns(self) -> Sequence[str]: ...

    @property
    def actions(self) -> Sequence[str]: ...


def schema_of(world: object) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(columns, actions) of a world, a PettingZoo env (via ``unwrapped``) or a pair."""
    if isinstance(world, tuple) and len(world) == 2:
        return tuple(world[0]), tuple(world[1])
    for obj in (world, getattr(world, "unwrapped", None)):
        if obj is not None and hasattr(obj, "columns") and hasattr(obj, "actions"):
            return tuple(obj.columns), tuple(obj.actions)
    raise GroundingError(
        f"{type(world).__name__} offers no 'columns' and 'actions'; "
        "pass a world, an env, or a (columns, actions) pair"
    )


def top_binding(hfa: HFA, bind: Mapping[str, str] | None) -> dict[str, str]:
    """Check that ``bind`` grounds exactly the behavior's parameters."""
    bind = check_bind(bind, hfa.name)
    missing = [p for p in hfa.parameters if p not in bind]
    if missing:
        raise GroundingError(
            f"{hfa.name}: parameter(s) {missing} are not bound; "
            f"pass bind={{{', '.join(repr(p) + ': ...' for p in missing)}}}"
        )
    extra = [p for p in bind if p not in hfa.parameters]
    if extra:
        raise GroundingError(
            f"{hfa.name}: bind names {extra}, which are not parameters of this "
            f"behavior (its parameters: {list(hfa.parameters)})"
        )
    return bind


def check_bind(bind: object, who: str) -> dict[str, str]:
    """``bind`` as a plain dict of names, or a clear error."""
    if bind is None:
        return {}
    if not isinstance(bind, Mapping):
        raise GroundingError(
            f"{who}: bind must be a mapping of parameter to target, e.g. "
            f"{{'A': 'station'}}; got {type(bind).__name__} {bind!r:.60}"
        )
    for k, v in bind.items():
        if not isinstance(k, str) or not isinstance(v, str):
            raise GroundingError(
                f"{who}: bind {k!r}: {v!r}: parameters and targets are names (str)"
            )
    return dict(bind)


def child_binding(
    parent: Mapping[str, str], bindings: Mapping[str, str]
) -> dict[str, str]:
    """A child's parameters in ground terms: parent parameters resolve through the
    parent's binding, anything else is already a ground target."""
    return {p: parent.get(t, t) for p, t in bindings.items()}


def feature_columns(
    hfa: HFA, binding: Mapping[str, str], columns: Sequence[str]
) -> list[int]:
    index = {c: i for i, c in enumerate(columns)}
    out = []
    for f in hfa.features:
        col = f.ground(binding)
        if col not in index:
            how = ", ".join(f"{p}={v}" for p, v in binding.items())
            raise GroundingError(
                f"{hfa.name}: feature {f.name!r} grounds to column {col!r}"
                + (f" (with {how})" if how else "")
                + f", which the world does not have; its columns: {list(columns)}"
            )
        out.append(index[col])
    return out


def state_actions(hfa: HFA, actions: Sequence[str]) -> dict[int, int]:
    """Action index of every atomic state (start and done perform idle)."""
    index = {a: i for i, a in enumerate(actions)}
    if IDLE not in index:
        raise GroundingError(
            f"the world has no {IDLE!r} action, which start and done perform; "
            f"its actions: {list(actions)}"
        )
    out = {}
    for i, s in enumerate(hfa.states):
        if s.is_hfa:
            continue
        name = IDLE if s.behavior == DONE_BEHAVIOR else s.behavior_name
        if name not in index:
            raise GroundingError(
                f"{hfa.name}: state {s.name!r} performs {name!r}, which is not an "
                f"action of the world; its actions: {list(actions)}"
            )
        out[i] = index[name]
    return out
