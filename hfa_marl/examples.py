"""The examples of a training session and how a state's tree is fit from them.

An :class:`Example` is one recorded transition ``<S_i, (f, done), S_j>`` with its
provenance (episode, tick, whether it was a default or a correction), so that it can
be listed, removed by unlearning and put back. The :class:`ExampleStore` keeps every
example ever made (ids are never reused) and which are removed, with an undo stack:
removal is a view over the store, never a loss. :class:`TrainingSettings` holds
everything that changes what is learned from the examples; a session writes it into
its log's header, so a resumed session learns exactly what the original would.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from hfa_marl.errors import ValidationError
from hfa_marl.features import Feature, FeatureKind
from hfa_marl.tree import DecisionTree

__all__ = ["Example", "ExampleStore", "TrainingSettings", "fit_tree"]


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
        """The tree's input: the selected features, then the done flag."""
        return [*self.features, 1.0 if self.done else 0.0]

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["features"] = list(self.features)
        return d

    @classmethod
    def from_json(cls, r: dict[str, Any]) -> Example:
        """The inverse of :meth:`to_json` (``KeyError``/``ValueError`` on a bad
        record: the log reader says where)."""
        return cls(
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


class ExampleStore:
    """Every example of a session, which are removed, and the undo stack."""

    def __init__(self) -> None:
        self._all: list[Example] = []
        self._by_id: dict[int, Example] = {}
        self._removed: set[int] = set()
        self._undo: list[list[int]] = []
        self._next_id = 0

    def new(self, state: str, features: Sequence[float], done: bool, next: str,
            episode: int, tick: int, *, default: bool = False,
            correction: bool = False) -> Example:
        """Make (and keep) an example with the next free id."""
        ex = Example(self._next_id, state, tuple(features), done, next, episode, tick,
                     default, correction)
        self.add(ex)
        return ex

    def add(self, ex: Example) -> None:
        """Keep an example made elsewhere (replayed from a log)."""
        if ex.id in self._by_id:
            raise ValidationError(f"example id {ex.id} is already taken")
        self._all.append(ex)
        self._by_id[ex.id] = ex
        self._next_id = max(self._next_id, ex.id + 1)

    def get(self, i: int) -> Example | None:
        return self._by_id.get(i)

    @property
    def in_force(self) -> list[Example]:
        """The examples not removed, in the order they were made."""
        if not self._removed:
            return list(self._all)
        return [e for e in self._all if e.id not in self._removed]

    @property
    def removed(self) -> list[Example]:
        return [e for e in self._all if e.id in self._removed]

    def __len__(self) -> int:
        return len(self._all)

    def check_ids(self, ids: Iterable[int]) -> list[int]:
        ids = [int(i) for i in ids]
        unknown = [i for i in ids if i not in self._by_id]
        if unknown:
            raise ValidationError(f"no examples with ids {unknown}")
        return ids

    def remove(self, ids: Sequence[int]) -> None:
        """Remove examples (one undoable step)."""
        self._removed.update(ids)
        self._undo.append(list(ids))

    def restore(self, ids: Sequence[int]) -> None:
        """Put examples back; the undo step that removed them is dropped."""
        self._removed.difference_update(ids)
        if self._undo and sorted(self._undo[-1]) == sorted(ids):
            self._undo.pop()

    def undo(self) -> list[int]:
        """Put back the last removal; its ids (empty when there is nothing)."""
        if not self._undo:
            return []
        ids = self._undo.pop()
        self._removed.difference_update(ids)
        return ids


def _is_int(v: object) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


def _is_real(v: object) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


#: what each setting must be: (check, description for the message)
_RULES: dict[str, tuple[Any, str]] = {
    "seed": (lambda v: v is None or (_is_int(v) and v >= 0), "None or an int >= 0"),
    "min_leaf": (lambda v: _is_int(v) and v >= 1, "an int >= 1"),
    "confidence": (lambda v: _is_real(v) and 0 < v <= 0.5, "a float in (0, 0.5]"),
    "prune": (lambda v: isinstance(v, bool), "a bool"),
    "unlearn": (lambda v: isinstance(v, bool), "a bool"),
    "radius": (lambda v: _is_real(v) and math.isfinite(v) and v >= 0,
               "a finite float >= 0"),
}


@dataclass(frozen=True)
class TrainingSettings:
    """Everything that changes what a session learns from the same examples.

    ``seed`` keys the session's random streams (the draws of its children and of a
    learned HFA while autonomous); ``min_leaf``, ``confidence`` and ``prune`` are the
    C4.5 parameters of every state's tree; ``unlearn`` says whether a correction
    removes the examples behind the mistake, ``radius`` how near (a share of each
    feature's spread) an example must be to count as one of them.
    """

    seed: int | None = 0
    min_leaf: int = 1
    confidence: float = 0.25
    prune: bool = True
    unlearn: bool = True
    radius: float = 0.15

    def __post_init__(self) -> None:
        for f in fields(self):
            check, what = _RULES[f.name]
            v = getattr(self, f.name)
            if not check(v):
                raise ValidationError(
                    f"The {f.name!r} setting of TrainingSession must be {what}. "
                    f"Got {v!r} instead."
                )

    def to_json(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_json(cls, d: dict[str, Any], where: str) -> TrainingSettings:
        if not isinstance(d, dict):
            raise ValidationError(f"{where}: expected an object")
        known = {f.name for f in fields(cls)}
        extra = sorted(set(d) - known)
        if extra:
            raise ValidationError(f"{where}: unknown setting {extra[0]!r}; known: "
                                  f"{sorted(known)}")
        try:
            return cls(**d)
        except ValidationError as err:
            raise ValidationError(f"{where}: {err}") from err


def fit_tree(examples: Sequence[Example], features: Sequence[Feature],
             settings: TrainingSettings) -> DecisionTree:
    """The stochastic C4.5 tree of one state from its examples (at least one)."""
    kinds = [f.kind.value for f in features] + [FeatureKind.CATEGORICAL.value]
    return DecisionTree(
        kinds=kinds,
        stochastic=True,
        min_leaf=settings.min_leaf,
        confidence=settings.confidence,
        prune=settings.prune,
    ).fit(np.array([e.row() for e in examples], dtype=np.float64),
          np.array([e.next for e in examples], dtype=str))
