"""Grounding a behavior against a world: bindings to ground targets, features to
column indices, atomic behaviors to action indices.

The core knows nothing about any world except what it offers (:class:`Schema`):
``columns`` (the names of its feature columns), ``column_kinds`` and ``actions`` (its
atomic behaviors, in action order); a :class:`World` also runs its agents on arrays.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Protocol, runtime_checkable

import numpy as np

from hfa_marl.errors import GroundingError
from hfa_marl.model import DONE_BEHAVIOR, HFA, IDLE


@runtime_checkable
class Schema(Protocol):
    """What grounding an HFA needs from a world: named feature columns, the feature
    kind of each (:class:`~hfa_marl.features.FeatureKind` values) and the atomic
    behaviors, in action order."""

    @property
    def columns(self) -> Sequence[str]: ...

    @property
    def column_kinds(self) -> Sequence[str]: ...

    @property
    def actions(self) -> Sequence[str]: ...


@runtime_checkable
class World(Schema, Protocol):
    """A world whose agents act all at once, on arrays: one observation row per
    agent (its columns), one action index per agent. The foraging world's batched
    core, a :class:`~hfa_marl.controllers.Team` (whose agents are teams) and the
    tests' table world satisfy it; a runtime, a group and a training session need
    nothing else."""

    @property
    def n_agents(self) -> int: ...

    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start an episode; the first observations, (n_agents, len(columns))."""
        ...

    def observe(self) -> np.ndarray:
        """The observations of the current state."""
        ...

    def step(
        self, actions: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """One tick with one action per agent: (observations, rewards,
        terminations, truncations)."""
        ...


@runtime_checkable
class Spatial(Protocol):
    """What a world may offer so that teams can build targets from what their
    members sense (:class:`~hfa_marl.controllers.Team`'s ``team-food``): where the
    agents are, where a ground target is as each agent senses it, and the distance
    and bearing of points from each agent in the world's own column conventions. The
    core computes nothing spatial itself; a world without this offers no team
    targets.

    Two optional, faster forms a world may also accept (a team checks the
    signature and uses them if present; nothing else needs them):
    ``target_positions(target, indexed=True) -> (table, which, ok)`` (agent ``i``
    senses ``table[which[i]]`` where ``ok[i]``: no (n, 2) table a tick) and
    ``relative(points, valid, out=(dist, ang))`` (written in place)."""

    @property
    def positions(self) -> np.ndarray:
        """(n_agents, 2) agent positions."""
        ...

    @property
    def headings(self) -> np.ndarray:
        """(n_agents,) agent headings."""
        ...

    def target_positions(self, target: str) -> tuple[np.ndarray, np.ndarray]:
        """Where the ground target ``target`` is as each agent senses it: (n, 2)
        positions and (n,) bools, False where the agent senses none."""
        ...

    def relative(
        self, points: np.ndarray, valid: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """``distance-to`` and ``angle-to`` values of ``points[i]`` from agent ``i``;
        where ``valid`` is False, the values of a target nothing senses."""
        ...


def _schema_holder(world: object) -> object | None:
    """The world itself, or the raw env under a PettingZoo wrapper."""
    for obj in (world, getattr(world, "unwrapped", None)):
        if obj is not None and hasattr(obj, "columns") and hasattr(obj, "actions"):
            return obj
    return None


def schema_of(world: object) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(columns, actions) of a world, a PettingZoo env (via ``unwrapped``) or a pair."""
    if isinstance(world, tuple) and len(world) == 2:
        return tuple(world[0]), tuple(world[1])
    obj = _schema_holder(world)
    if obj is None:
        raise GroundingError(
            f"{type(world).__name__} offers no 'columns' and 'actions'; "
            "pass a world, an env, or a (columns, actions) pair"
        )
    return tuple(obj.columns), tuple(obj.actions)  # type: ignore[attr-defined]


def column_kinds(world: object) -> tuple[str, ...]:
    """The feature kind of each column of ``world``; empty when the world does not
    say (a (columns, actions) pair)."""
    obj = _schema_holder(world)
    kinds = tuple(getattr(obj, "column_kinds", ()) or ()) if obj is not None else ()
    if kinds and len(kinds) != len(schema_of(world)[0]):
        raise GroundingError(
            f"{type(world).__name__}: {len(kinds)} column kinds for "
            f"{len(schema_of(world)[0])} columns"
        )
    return kinds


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
