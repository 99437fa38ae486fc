"""Unlearning: which examples made a corrected decision (the paper's open problem).

When the trainer overrides a learned decision, adding the correction only outvotes
the examples behind the mistake. Unlearning looks for them instead: the examples of
the same state, in the same leaf of the tree that decided, labelled with the wrong
decision, and near the corrected situation on every feature the tree tested on the
way to that leaf (a feature the decision did not look at cannot have caused it).
If there are such examples the mistake was *noise* and they are removed, with the
examples recorded at the same key press (a press records a pair); if there are none
the tree generalized from too few examples (*undersampling*) and the correction
alone is added. The session applies the result through its
:class:`~hfa_marl.examples.ExampleStore`, which can undo it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hfa_marl.angles import wrap_angle
from hfa_marl.examples import Example, TrainingSettings, fit_tree
from hfa_marl.features import Feature, FeatureKind

__all__ = ["Correction", "culprits", "with_partners"]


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

    def to_json(self) -> dict:
        return {
            "state": self.state, "features": list(self.features), "done": self.done,
            "wrong": self.wrong, "right": self.right, "kind": self.kind,
            "removed": [e.id for e in self.removed],
            "added": [e.id for e in self.added],
        }


def culprits(
    examples: Sequence[Example],
    row: Sequence[float],
    wrong: str,
    features: Sequence[Feature],
    settings: TrainingSettings,
) -> list[Example]:
    """The examples behind the decision ``wrong`` on ``row`` (selected features and
    the done flag), among ``examples`` (those of the state that decided, before the
    correction is added)."""
    bad = [e for e in examples if e.next == wrong and not e.correction]
    if not bad:
        return []
    kinds = [f.kind for f in features] + [FeatureKind.CATEGORICAL]
    if len({e.next for e in examples}) >= 2:
        tree = fit_tree(examples, features, settings)  # the tree that decided
        leaf, used = tree.tree_.path_features(row)
        bad = [e for e in bad if tree.apply_one(e.row()) == leaf]
    else:  # one class only: the decision looked at nothing, so at everything
        used = set(range(len(row)))
    spread = np.ptp(np.array([e.row() for e in examples], dtype=np.float64), axis=0)
    r = settings.radius
    order = sorted(used)

    def near(e: Example) -> bool:
        er = e.row()
        for j in order:
            a, b = er[j], row[j]
            if kinds[j] is FeatureKind.CATEGORICAL:
                ok = a == b
            elif kinds[j] is FeatureKind.TOROIDAL:  # the shorter way round
                ok = abs(wrap_angle(a - b + math.pi) - math.pi) <= r * math.pi
            else:
                ok = abs(a - b) <= r * max(float(spread[j]), 1e-9)
            if not ok:
                return False
        return True

    return [e for e in bad if near(e)]


def with_partners(found: Sequence[Example], examples: Sequence[Example]
                  ) -> list[Example]:
    """``found`` with the defaults recorded at the same key presses.

    A key press records a pair (the transition and its default). A bad press takes
    its default with it ("keep doing the wrong thing" is as wrong); a bad default
    does not take the press that entered its state, which belongs to another state's
    decision, one nobody corrected."""
    if not found:
        return []
    presses = {(e.episode, e.tick, e.next) for e in found if not e.default}
    out = {e.id: e for e in found}
    for e in examples:
        if e.default and not e.correction and (e.episode, e.tick, e.state) in presses:
            out[e.id] = e
    return sorted(out.values(), key=lambda e: e.id)
