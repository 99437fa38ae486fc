"""Text and Graphviz DOT views of HFAs and their decision trees.

Pure functions over the model (py_trees' ``display`` module is the pattern): nothing
here draws, opens a file or needs the ``dot`` binary. The matplotlib state diagram in
:mod:`hfa_marl.analysis.plots` is drawn from :func:`transition_edges`, so the text,
the DOT export and the picture all show the same conditions.

Conditions are read off each tree's root-to-leaf paths: the tests met on one path are
merged per feature (one set of intervals per column), so a leaf reads
``distance-to(A) >= 2.5 and angle-to(A) in [-11.25°, 11.25°)``. Conventions:

- toroidal features are printed in degrees in [-180°, 180°) (0° straight ahead, left
  positive); an arc that crosses ±180° is printed as the complement it leaves out,
  ``angle-to(A) outside [-170°, 170°)``, so no printed interval ever runs backwards;
- categorical features print as ``= v``, ``!= v`` or ``>= v`` over their integer codes;
  the implicit ``done`` column prints as ``done`` / ``not done``;
- a threshold stored as ``x < nextafter(t)`` (the learner's ``x <= t``) prints as
  ``<= t``;
- a stochastic leaf that answers several states gives one edge per state, with the
  probability it is drawn (``p=0.83``); a transition that stays put is not an edge
  unless asked for (the paper's figures: "all conditions not shown ... remain").
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hfa_marl.angles import TWO_PI, wrap_angle
from hfa_marl.features import DONE
from hfa_marl.model import HFA, Constant, Function, Tree

__all__ = [
    "Edge",
    "Rule",
    "TreeNode",
    "condition_text",
    "hierarchy",
    "to_dot",
    "to_text",
    "transition_edges",
    "tree_outline",
    "tree_rules",
    "tree_to_text",
]

_CATEGORICAL, _TOROIDAL = "categorical", "toroidal"

Intervals = list[tuple[float, float]]  # disjoint, sorted, half-open [lo, hi)


# ---------------------------------------------------------------- number format


def _num(x: float) -> str:
    """A short, exact-enough number: 2.5, 0.001, 1e+06."""
    if x == int(x) and abs(x) < 1e6:
        return str(int(x))
    return f"{x:.4g}"


def _deg(a: float) -> str:
    return f"{_num(round(math.degrees(a), 2))}°"


def _exact_below(x: float) -> str | None:
    """The short form of the float just below ``x``, if that form is exact: the
    learner stores ``x <= t`` as ``x < nextafter(t)``."""
    below = float(np.nextafter(x, -math.inf))
    text = _num(below)
    return text if float(text) == below else None


def _upper(hi: float) -> str:
    t = _exact_below(hi)
    return f"<= {t}" if t is not None else f"< {_num(hi)}"


def _lower(lo: float) -> str:
    t = _exact_below(lo)
    return f"> {t}" if t is not None else f">= {_num(lo)}"


# ------------------------------------------------------------- interval algebra


def _domain(kind: str) -> Intervals:
    return [(0.0, TWO_PI)] if kind == _TOROIDAL else [(-math.inf, math.inf)]


def _intersect(a: Intervals, lo: float, hi: float) -> Intervals:
    out = []
    for x, y in a:
        lo2, hi2 = max(x, lo), min(y, hi)
        if lo2 < hi2:
            out.append((lo2, hi2))
    return out


def _minus(a: Intervals, lo: float, hi: float) -> Intervals:
    """``a`` without ``[lo, hi)``."""
    out = []
    for x, y in a:
        if hi <= x or lo >= y:
            out.append((x, y))
            continue
        if x < lo:
            out.append((x, lo))
        if hi < y:
            out.append((hi, y))
    return out


def _signed(a: float, *, end: bool) -> float:
    """An angle of [0, 2pi] in [-pi, pi) (an arc's end may be +pi)."""
    s = wrap_angle(a)
    s = s - TWO_PI if s >= math.pi else s
    if end and s == -math.pi:
        return math.pi
    return s


def _arc_text(name: str, start: float, end: float) -> str:
    """The arc from ``start`` counter-clockwise to ``end`` (radians, any range)."""
    s, e = _signed(start, end=False), _signed(end, end=True)
    if s < e:
        return f"{name} in [{_deg(s)}, {_deg(e)})"
    return f"{name} outside [{_deg(e)}, {_deg(s)})"


def _toroidal_text(name: str, ivs: Intervals) -> str:
    arcs = [list(iv) for iv in ivs]
    if len(arcs) >= 2 and arcs[0][0] <= 0.0 and arcs[-1][1] >= TWO_PI:
        arcs[0][0] = arcs[-1][0] - TWO_PI  # join the pieces either side of 0
        arcs.pop()
    return " or ".join(_arc_text(name, a, b) for a, b in arcs)


def _continuous_text(name: str, ivs: Intervals) -> str:
    parts = []
    for lo, hi in ivs:
        if lo == -math.inf:
            parts.append(f"{name} {_upper(hi)}")
        elif hi == math.inf:
            parts.append(f"{name} {_lower(lo)}")
        else:
            low = _lower(lo).replace(">=", "<=").replace(">", "<")
            parts.append(f"{low.split()[1]} {low.split()[0]} {name} {_upper(hi)}")
    return " or ".join(parts)


def _is_point(lo: float, hi: float) -> bool:
    """``[v, nextafter(v))``: the learner's equality test on a categorical code."""
    return math.isfinite(lo) and hi == float(np.nextafter(lo, math.inf))


def _set_text(name: str, values: list[float], negate: bool) -> str:
    vals = [_num(v) for v in values]
    if len(vals) == 1:
        return f"{name} {'!=' if negate else '='} {vals[0]}"
    return f"{name} {'not in' if negate else 'in'} {{{', '.join(vals)}}}"


def _categorical_text(name: str, ivs: Intervals, is_done: bool) -> str | None:
    def holds(v: float) -> bool:
        return any(lo <= v < hi for lo, hi in ivs)

    if is_done:
        yes, no = holds(1.0), holds(0.0)
        if yes and no:
            return None
        return DONE if yes else f"not {DONE}" if no else f"{DONE} (never)"
    if not ivs:
        return f"{name} (no value)"
    if ivs == [(-math.inf, math.inf)]:
        return None
    if all(_is_point(lo, hi) for lo, hi in ivs):
        return _set_text(name, [lo for lo, _ in ivs], negate=False)
    gaps = [(ivs[k][1], ivs[k + 1][0]) for k in range(len(ivs) - 1)]
    if ivs[0][0] == -math.inf and ivs[-1][1] == math.inf and all(
            _is_point(a, b) for a, b in gaps):
        return _set_text(name, [a for a, _ in gaps], negate=True)
    return _continuous_text(name, ivs)


def condition_text(
    name: str, kind: str, intervals: Sequence[tuple[float, float]], *,
    is_done: bool = False,
) -> str | None:
    """What ``intervals`` (the allowed values of one column) say, or None when they
    allow everything. Toroidal intervals are in the learner's [0, 2pi) frame."""
    ivs = [(float(a), float(b)) for a, b in intervals]
    if kind == _CATEGORICAL:
        return _categorical_text(name, ivs, is_done)
    if ivs == _domain(kind):
        return None
    if not ivs:
        return f"{name} (no value)"
    if kind == _TOROIDAL:
        return _toroidal_text(name, ivs)
    return _continuous_text(name, ivs)


# ------------------------------------------------------------------- trees


@dataclass(frozen=True)
class Rule:
    """One root-to-leaf path: the merged conditions and what the leaf answers.

    ``possible`` is False for a path no input can take (the learner's default branch
    for a ``done`` value other than 0 or 1).
    """

    leaf: int
    conditions: tuple[str, ...]  # one per constrained column, in column order
    counts: tuple[float, ...]  # training examples per class at the leaf
    proba: tuple[float, ...]  # the draw probability of each class
    plurality: int  # index into classes_
    possible: bool = True
    #: the allowed values of every column on this path, as half-open intervals
    #: (toroidal columns in the learner's [0, 2pi) frame)
    intervals: tuple[tuple[tuple[float, float], ...], ...] = ()

    @property
    def text(self) -> str:
        return " and ".join(self.conditions) if self.conditions else "always"


def _names(tree: Any, feature_names: Sequence[str] | None) -> list[str]:
    n = int(tree.n_features_in_)
    if feature_names is None:
        return [f"x{j}" for j in range(n - 1)] + [DONE]
    names = list(feature_names)
    if len(names) == n - 1:
        names.append(DONE)
    if len(names) != n:
        raise ValueError(
            f"the tree reads {n} columns but {len(names)} feature names were given"
        )
    return names


class _Walk:
    """Root-to-leaf walk of a compiled tree, keeping the allowed values per column."""

    def __init__(self, tree: Any, feature_names: Sequence[str] | None):
        self.tree = tree.tree_  # the CompiledTree
        self.names = _names(tree, feature_names)
        self.kinds = list(self.tree.kinds)
        self.done_col = len(self.names) - 1 if self.names[-1] == DONE else -1

    def text(self, j: int, ivs: Intervals) -> str | None:
        return condition_text(self.names[j], self.kinds[j], ivs,
                              is_done=j == self.done_col)

    def possible(self, allowed: list[Intervals]) -> bool:
        d = self.done_col
        return d < 0 or any(lo <= v < hi for lo, hi in allowed[d] for v in (0.0, 1.0))

    def branches(self, i: int, allowed: list[Intervals]
                 ) -> list[tuple[int, int, list[Intervals]]]:
        """(column, child, allowed) for the inside and outside branch of node ``i``."""
        t = self.tree
        f = int(t.feature[i])
        lo, hi = float(t.lo[i]), float(t.hi[i])
        inside, outside = t.children(i)
        a_in, a_out = list(allowed), list(allowed)
        a_in[f] = _intersect(allowed[f], lo, hi)
        a_out[f] = _minus(allowed[f], lo, hi)
        return [(f, inside, a_in), (f, outside, a_out)]

    def leaf(self, i: int) -> int:
        """The leaf id of leaf node ``i``."""
        return int(self.tree.leaf[i])

    def start(self) -> list[Intervals]:
        return [_domain(k) for k in self.kinds]


def tree_rules(tree: Any, feature_names: Sequence[str] | None = None) -> list[Rule]:
    """Every root-to-leaf path of a fitted tree, conditions merged per feature.

    ``feature_names`` names the columns (the HFA's features; ``done`` is added for the
    last column when one name short).
    """
    w = _Walk(tree, feature_names)
    ct = w.tree
    rules: list[Rule] = []
    # iterative DFS, inside branch first, so rules come out in tree order
    stack: list[tuple[int, list[Intervals]]] = [(0, w.start())]
    while stack:
        i, allowed = stack.pop()
        if not ct.is_leaf(i):
            stack.extend((c, a) for _, c, a in reversed(w.branches(i, allowed)))
            continue
        leaf = w.leaf(i)
        texts = (w.text(j, ivs) for j, ivs in enumerate(allowed))
        rules.append(Rule(
            leaf=leaf,
            conditions=tuple(t for t in texts if t is not None),
            counts=tuple(float(c) for c in ct.counts[leaf]),
            proba=tuple(float(p) for p in ct.proba[leaf]),
            plurality=int(ct.plurality[leaf]),
            possible=w.possible(allowed),
            intervals=tuple(tuple(ivs) for ivs in allowed),
        ))
    return rules


def tree_to_text(
    tree: Any,
    feature_names: Sequence[str] | None = None,
    class_names: Sequence[str] | None = None,
    *,
    indent: str = "  ",
) -> str:
    """The tree as nested rules, one test per line, leaves as ``-> state [counts]``.

    Each test line shows what is known about its column on that path (so a chain
    of categorical tests reads ``flag = 0``, ``flag = 1``, ``flag not in {0, 1}``).
    """
    w = _Walk(tree, feature_names)
    ct = w.tree
    classes = [str(c) for c in (tree.classes_ if class_names is None else class_names)]
    lines: list[str] = []

    def walk(i: int, allowed: list[Intervals], depth: int) -> None:
        pad = indent * depth
        if ct.is_leaf(i):
            leaf = w.leaf(i)
            counts = [float(c) for c in ct.counts[leaf]]
            best = classes[int(ct.plurality[leaf])]
            shown = ", ".join(f"{classes[k]} {_num(c)}"
                              for k, c in enumerate(counts) if c)
            lines.append(f"{pad}-> {best}  [{shown}]")
            return
        branches = w.branches(i, allowed)
        live = [b for b in branches if w.possible(b[2])]
        if len(live) == 1 and w.text(live[0][0], live[0][2][live[0][0]]) == w.text(
                live[0][0], allowed[live[0][0]]):  # a test that cannot fail
            walk(live[0][1], live[0][2], depth)
            return
        for f, child, a in branches:
            if not w.possible(a):
                text = f"otherwise ({DONE} is neither 0 nor 1: never)"
            else:
                text = w.text(f, a[f]) or "otherwise"
            lines.append(pad + text)
            walk(child, a, depth + 1)

    walk(0, w.start(), 0)
    return "\n".join(lines)


@dataclass(frozen=True)
class TreeNode:
    """A tree simplified for drawing: a test with ``yes`` / ``no`` subtrees, or a
    leaf (``test`` None). Tests that cannot fail (a ``done`` code other than 0/1)
    are left out, so a ``done`` split is one node."""

    test: str | None
    yes: TreeNode | None = None
    no: TreeNode | None = None
    leaf: int = -1
    label: str = ""  # the plurality state, for leaves
    counts: tuple[float, ...] = ()

    @property
    def is_leaf(self) -> bool:
        return self.test is None


def tree_outline(
    tree: Any, feature_names: Sequence[str] | None = None,
    class_names: Sequence[str] | None = None,
) -> TreeNode:
    """The tree as nested :class:`TreeNode` (each test on its own: ``x <= 2.5``)."""
    w = _Walk(tree, feature_names)
    ct = w.tree
    classes = [str(c) for c in (tree.classes_ if class_names is None else class_names)]

    def build(i: int, allowed: list[Intervals]) -> TreeNode:
        if ct.is_leaf(i):
            leaf = w.leaf(i)
            return TreeNode(None, leaf=leaf,
                            label=classes[int(ct.plurality[leaf])],
                            counts=tuple(float(c) for c in ct.counts[leaf]))
        (f, yes, a_yes), (_, no, a_no) = w.branches(i, allowed)
        live_yes, live_no = w.possible(a_yes), w.possible(a_no)
        if live_yes != live_no:
            return build(yes, a_yes) if live_yes else build(no, a_no)
        local = w.branches(i, w.start())[0][2][f]
        test = w.text(f, local) or "always"
        return TreeNode(test, build(yes, a_yes), build(no, a_no))

    return build(0, w.start())


# -------------------------------------------------------------------- HFAs


@dataclass(frozen=True)
class Edge:
    """A transition of one HFA drawn as an edge: ``source -> target`` when
    ``condition`` holds (``"always"`` for a constant), drawn with ``probability``
    (None: certain)."""

    hfa: str
    source: str
    target: str
    condition: str
    probability: float | None = None

    @property
    def label(self) -> str:
        if self.probability is None or self.probability >= 1.0:
            return self.condition
        p = f"p={self.probability:.2f}"
        return p if self.condition == "always" else f"{self.condition} ({p})"


def hierarchy(hfa: HFA) -> list[HFA]:
    """The HFA and every distinct descendant (by name), root first, breadth first."""
    seen: dict[str, HFA] = {}
    queue = [hfa]
    while queue:
        h = queue.pop(0)
        if h.name in seen:
            continue
        seen[h.name] = h
        queue.extend(h.children())
    return list(seen.values())


def _feature_names(hfa: HFA) -> list[str]:
    return [f.name for f in hfa.features] + [DONE]


def transition_edges(
    hfa: HFA, *, self_loops: bool = False, min_probability: float = 0.0
) -> list[Edge]:
    """The edges of one HFA (not its children): one per (source, target, leaf path),
    with the conditions that trigger it. Several paths to the same target stay
    separate edges, in tree order, so a caller can join or stack them."""
    edges: list[Edge] = []
    for s, t in zip(hfa.states, hfa.transitions, strict=True):
        if isinstance(t, Constant):
            if t.to != s.name or self_loops:
                edges.append(Edge(hfa.name, s.name, t.to, "always"))
        elif isinstance(t, Tree):
            classes = [str(c) for c in t.tree.classes_]
            for rule in tree_rules(t.tree, _feature_names(hfa)):
                if not rule.possible:
                    continue
                for k, p in enumerate(rule.proba):
                    if p <= 0.0 or p < min_probability:
                        continue
                    if classes[k] == s.name and not self_loops:
                        continue
                    edges.append(Edge(hfa.name, s.name, classes[k], rule.text,
                                      None if p >= 1.0 else p))
        elif isinstance(t, Function):
            for to in t.returns or ():
                if to != s.name or self_loops:
                    edges.append(Edge(hfa.name, s.name, to, "hand-written"))
    return edges


def _merged(edges: list[Edge]) -> Iterator[tuple[str, str, list[str]]]:
    """Edges with the same source and target, labels stacked (``or``)."""
    order: dict[tuple[str, str], list[str]] = {}
    for e in edges:
        order.setdefault((e.source, e.target), []).append(e.label)
    for (s, t), labels in order.items():
        yield s, t, labels


def _state_line(s: Any) -> str:
    if s.is_hfa:
        return f"{s.label()}  (HFA)"
    return s.behavior_name


def to_text(hfa: HFA) -> str:
    """The whole hierarchy as text: each HFA's parameters, features with kinds, states
    with behaviors and bindings, and each state's transition as indented rules."""
    out: list[str] = []
    for h in hierarchy(hfa):
        params = f"({', '.join(h.parameters)})" if h.parameters else ""
        out.append(f"HFA {h.name}{params}")
        if h.description:
            out.append(f"  {h.description}")
        out.append(f"  parameters: {', '.join(h.parameters) or 'none'}")
        out.append("  features:")
        for f in h.features:
            out.append(f"    {f.name} ({f.kind.value})")
        out.append(f"    {DONE} (categorical, implicit: the current child is done)")
        out.append("  states:")
        width = max(len(s.name) for s in h.states)
        for s in h.states:
            out.append(f"    {s.name:<{width}}  {_state_line(s)}")
        out.append("  transitions:")
        for s, t in zip(h.states, h.transitions, strict=True):
            if isinstance(t, Constant):
                rhs = "stay" if t.to == s.name else f"-> {t.to}"
                out.append(f"    {s.name}: {rhs}")
            elif isinstance(t, Tree):
                out.append(f"    {s.name}:")
                body = tree_to_text(t.tree, _feature_names(h))
                out.extend("      " + line for line in body.splitlines())
            elif isinstance(t, Function):
                ret = f" (returns {', '.join(t.returns)})" if t.returns else ""
                out.append(f"    {s.name}: hand-written function{ret}")
            else:  # pragma: no cover - the model admits only these
                out.append(f"    {s.name}: {t!r}")
        out.append("")
    return "\n".join(out).rstrip() + "\n"


def _q(text: str) -> str:
    """A DOT double-quoted string."""
    text = text.replace("\\", "\\\\").replace('"', '\\"').replace("\n", "\\n")
    return f'"{text}"'


def to_dot(hfa: HFA, *, self_loops: bool = False) -> str:
    """Graphviz DOT of the hierarchy: one cluster per distinct HFA, its states as
    nodes, edges labelled with their conditions, and a dashed edge from each state
    that runs a child HFA to that child's cluster."""
    lines = [
        f"digraph {_q(hfa.name)} {{",
        "  compound=true;",
        "  rankdir=LR;",
        '  node [shape=box, style="rounded,filled", fillcolor="#f4f4f4", '
        'fontname="Helvetica"];',
        '  edge [fontname="Helvetica", fontsize=10];',
    ]
    links = []
    for h in hierarchy(hfa):
        params = f"({', '.join(h.parameters)})" if h.parameters else ""
        lines.append(f"  subgraph {_q('cluster_' + h.name)} {{")
        lines.append(f"    label={_q(h.name + params)};")
        for s in h.states:
            node = _q(f"{h.name}/{s.name}")
            if s.name == "start":
                attrs = 'shape=circle, fillcolor="#ffffff"'
                label = "start"
            elif s.behavior == "done":
                attrs = 'shape=doublecircle, fillcolor="#ffffff"'
                label = "done"
            elif s.is_hfa:
                attrs = 'peripheries=2, fillcolor="#dde8f6"'
                label = s.name if s.name == s.label() else f"{s.name}\n{s.label()}"
                child = s.behavior
                links.append(
                    f"  {node} -> {_q(child.name + '/start')} "
                    f"[style=dashed, color=\"#7a8fb0\", arrowhead=empty, "
                    f"lhead={_q('cluster_' + child.name)}, constraint=false];"
                )
            else:
                attrs = ""
                label = s.name if s.name == s.behavior_name else \
                    f"{s.name}\n{s.behavior_name}"
            sep = ", " if attrs else ""
            lines.append(f"    {node} [label={_q(label)}{sep}{attrs}];")
        for src, dst, labels in _merged(transition_edges(h, self_loops=self_loops)):
            label = "\nor ".join(labels)
            lines.append(
                f"    {_q(h.name + '/' + src)} -> {_q(h.name + '/' + dst)} "
                f"[label={_q(label)}];"
            )
        lines.append("  }")
    lines.extend(links)
    lines.append("}")
    return "\n".join(lines) + "\n"
