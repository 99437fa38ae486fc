"""Training feedback: what a trainer needs to know about a session while training.

Peers show the demonstration, not what was learned from it. A report answers the
trainer's questions: did I show every state? Does each tree fit my examples, or do
they conflict? Which features did I select but never vary (so nothing can be learned
about them)? Which decisions rest on one or two examples (where one more
demonstration, or one correction, changes the behavior)?
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from hfa_marl.training import TrainingSession


@dataclass(frozen=True)
class StateReport:
    state: str
    examples: int
    leaves: int
    accuracy: float  # plurality answers on its own examples
    purity: float  # mean share of the plurality class at each example's leaf
    thin_leaves: tuple[str, ...]  # leaves decided by one or two examples


@dataclass(frozen=True)
class TrainingReport:
    name: str
    states: tuple[StateReport, ...]
    never_demonstrated: tuple[str, ...]
    constant_features: tuple[str, ...]
    corrections: int
    removed: int
    total_examples: int = 0
    notes: tuple[str, ...] = field(default=())

    def __str__(self) -> str:
        lines = [
            f"session {self.name}: {self.total_examples} examples, "
            f"{self.corrections} corrections, {self.removed} removed"
        ]
        lines.append(
            f"  {'state':<16} {'examples':>8} {'leaves':>6} {'accuracy':>8} "
            f"{'purity':>6}"
        )
        for s in self.states:
            lines.append(
                f"  {s.state:<16} {s.examples:>8} {s.leaves:>6} "
                f"{s.accuracy:>8.0%} {s.purity:>6.0%}"
            )
            for t in s.thin_leaves:
                lines.append(f"      thin leaf: {t}")
        if self.never_demonstrated:
            lines.append(f"  never demonstrated: {', '.join(self.never_demonstrated)}")
        if self.constant_features:
            lines.append(
                f"  features that never varied: {', '.join(self.constant_features)}"
            )
        lines.extend(f"  note: {n}" for n in self.notes)
        return "\n".join(lines)


def build_report(session: TrainingSession) -> TrainingReport:
    examples = session.examples
    by_state: dict[str, list] = {}
    for e in examples:
        by_state.setdefault(e.state, []).append(e)
    entered = {e.next for e in examples}
    choosable = [s.name for s in session.states if s.name != "start"]
    never = tuple(n for n in choosable if n not in entered)
    names = [f.name for f in session.features or ()] + ["done"]
    constant: tuple[str, ...] = ()
    if examples and session.features is not None:
        x = np.array([e.row() for e in examples], dtype=np.float64)
        constant = tuple(n for j, n in enumerate(names[:-1]) if np.ptp(x[:, j]) == 0)
    rows = []
    for s in session.states:
        exs = by_state.get(s.name, [])
        if not exs:
            continue
        labels = [e.next for e in exs]
        if len(set(labels)) == 1:
            thin = (f"all {len(exs)} -> {labels[0]}",) if len(exs) <= 2 else ()
            rows.append(StateReport(s.name, len(exs), 1, 1.0, 1.0, thin))
            continue
        tree = session.fit_tree(exs)
        t = tree.tree_
        leaves = tree.apply(np.array([e.row() for e in exs], dtype=np.float64))
        pred = tree.classes_[t.plurality[leaves]]
        acc = float(np.mean(pred == np.array(labels)))
        purity = float(np.mean(t.proba[leaves].max(axis=1)))
        thin = []
        for leaf in range(t.n_leaves):
            n = float(t.counts[leaf].sum())
            if n <= 2:
                cls = tree.classes_[int(t.plurality[leaf])]
                thin.append(f"leaf {leaf}: {n:g} example(s) -> {cls}")
        rows.append(
            StateReport(
                s.name, len(exs), t.n_leaves, acc, purity, tuple(thin)
            )
        )
    notes = []
    if never:
        notes.append("states never demonstrated are dropped by train()")
    return TrainingReport(
        name=session.name,
        states=tuple(rows),
        never_demonstrated=never,
        constant_features=constant,
        corrections=len(session.corrections),
        removed=len(session.removed),
        total_examples=len(examples),
        notes=tuple(notes),
    )
