"""Text and DOT views of HFAs: the conditions read off the trees, and the exports."""

from __future__ import annotations

import math
import re
import shutil
import subprocess

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hfa_marl import DecisionTree, Function, State, Tree, hand_written
from hfa_marl.display import (
    condition_text,
    hierarchy,
    to_dot,
    to_text,
    transition_edges,
    tree_outline,
    tree_rules,
    tree_to_text,
)

HALF = math.pi / 16  # half of the default turn rate
NEXT = float(np.nextafter(2.0, math.inf))  # the learner's "x <= 2"


def steering_tree() -> DecisionTree:
    """go-to's transition, written by hand: done when close, else steer on the angle
    (forward inside a wrapping arc around 0, left on the left half, else right)."""
    return DecisionTree.from_dict({
        "classes": ["done", "forward", "left", "right"],
        "kinds": ["continuous", "toroidal", "categorical"],
        "nodes": [
            {"feature": 0, "lo": "-inf", "hi": NEXT, "inside": 1, "outside": 2},
            {"leaf": 0},
            # [pi/16, 2pi - pi/16): everything but the arc around 0
            {"feature": 1, "lo": HALF, "hi": 2 * math.pi - HALF, "inside": 3,
             "outside": 6},
            {"feature": 1, "lo": HALF, "hi": math.pi, "inside": 4, "outside": 5},
            {"leaf": 1},
            {"leaf": 2},
            {"leaf": 3},
        ],
        "leaves": [[5, 0, 0, 0], [0, 0, 9, 1], [0, 0, 0, 7], [0, 8, 0, 0]],
    })


def done_tree(stay: str, go: str) -> DecisionTree:
    """A learned categorical split on ``done``: a chain of equality tests ending in a
    default leaf no input can reach."""
    x = np.array([[0.0]] * 6 + [[1.0]] * 4)
    y = np.array([stay] * 6 + [go] * 4)
    return DecisionTree(kinds=["categorical"]).fit(x, y)


def goto():
    t = Tree(steering_tree())
    return hand_written(
        "go-to",
        [("forward", "forward"), ("left", "rotate-left"), ("right", "rotate-right"),
         ("done", "done")],
        [("distance-to(A)", "continuous"), ("angle-to(A)", "toroidal")],
        {"start": "forward", "forward": t, "left": t, "right": t},
        parameters=["A"],
        description="steer to A",
    )


def harvest():
    return hand_written(
        "harvest",
        [State("go-to", goto(), {"A": "nearest-food"}), ("load", "load-food"),
         ("done", "done")],
        [],
        {"start": "go-to", "go-to": Tree(done_tree("go-to", "load")), "load": "done"},
    )


# ------------------------------------------------------------------ conditions


def test_thresholds_print_as_the_learner_tests_them():
    inf = math.inf
    assert condition_text("x", "continuous", [(-inf, NEXT)]) == "x <= 2"
    assert condition_text("x", "continuous", [(NEXT, inf)]) == "x > 2"
    assert condition_text("x", "continuous", [(-inf, 2.0)]) == "x < 2"
    assert condition_text("x", "continuous", [(2.0, inf)]) == "x >= 2"
    assert condition_text("x", "continuous", [(1.0, NEXT)]) == "1 <= x <= 2"
    assert condition_text("x", "continuous", [(-inf, inf)]) is None


def test_arcs_print_in_degrees_and_wrapping_arcs_as_what_they_leave_out():
    two_pi = 2 * math.pi
    # an arc around 0 is two pieces in [0, 2pi); joined, it reads as one
    around0 = [(0.0, HALF), (two_pi - HALF, two_pi)]
    assert condition_text("a", "toroidal", around0) == "a in [-11.25°, 11.25°)"
    # the left half
    assert condition_text("a", "toroidal", [(HALF, math.pi)]) == "a in [11.25°, 180°)"
    # an arc through ±180° is written as its complement
    back = [(math.pi - HALF, math.pi + HALF)]
    assert condition_text("a", "toroidal", back) == "a outside [-168.8°, 168.8°)"
    assert condition_text("a", "toroidal", [(0.0, two_pi)]) is None


def test_categorical_codes_and_the_done_column():
    nxt = float(np.nextafter(1.0, math.inf))
    inf = math.inf
    assert condition_text("f", "categorical", [(1.0, nxt)]) == "f = 1"
    assert condition_text("f", "categorical", [(-inf, 1.0), (nxt, inf)]) == "f != 1"
    assert condition_text("done", "categorical", [(1.0, nxt)], is_done=True) == "done"
    assert condition_text("done", "categorical", [(-inf, 1.0), (nxt, inf)],
                          is_done=True) == "not done"
    assert condition_text("done", "categorical", [(-inf, inf)], is_done=True) is None


def test_rules_merge_the_tests_of_a_path_per_feature():
    names = ["distance-to(A)", "angle-to(A)"]
    rules = tree_rules(steering_tree(), names)
    assert [r.text for r in rules] == [
        "distance-to(A) <= 2",
        "distance-to(A) > 2 and angle-to(A) in [11.25°, 180°)",
        "distance-to(A) > 2 and angle-to(A) in [-180°, -11.25°)",
        "distance-to(A) > 2 and angle-to(A) in [-11.25°, 11.25°)",
    ]
    assert rules[1].proba == pytest.approx((0, 0, 0.9, 0.1))
    assert all(r.possible for r in rules)


def test_the_unreachable_default_branch_of_a_done_split_is_dropped():
    tree = done_tree("go-to", "load")
    rules = tree_rules(tree, [])
    assert [r.text for r in rules if r.possible] == ["not done", "done"]
    assert sum(not r.possible for r in rules) == 1
    outline = tree_outline(tree, [])
    assert outline.test == "not done"
    assert outline.yes.label == "go-to" and outline.no.label == "load"
    text = tree_to_text(tree, [])
    assert text.splitlines() == ["not done", "  -> go-to  [go-to 6]", "done",
                                 "  -> load  [load 4]"]


def test_views_read_only_the_compiled_tree_and_the_labels():
    """Nothing here walks raw arrays of the estimator: ``tree_`` and ``classes_``
    are all a view needs."""
    tree = steering_tree()

    class Bare:  # no DecisionTree methods or shape attributes
        classes_ = tree.classes_
        n_features_in_ = tree.n_features_in_
        tree_ = tree.tree_

    names = ["distance-to(A)", "angle-to(A)"]
    assert tree_rules(Bare(), names) == tree_rules(tree, names)
    assert tree_to_text(Bare(), names) == tree_to_text(tree, names)
    assert tree_outline(Bare(), names) == tree_outline(tree, names)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), shift=st.floats(-10, 10))
def test_every_row_lies_inside_the_intervals_of_its_leaf(seed, shift):
    """The walk that makes the labels agrees with the tree's own walk."""
    rng = np.random.default_rng(seed)
    n = 120
    x = np.column_stack([rng.uniform(0, 10, n), rng.uniform(-np.pi, np.pi, n) + shift,
                         rng.integers(0, 3, n).astype(float)])
    y = np.where(x[:, 0] < 3, "a", np.where(np.cos(x[:, 1] - shift) > 0.3, "b",
                                            np.where(x[:, 2] == 1, "c", "d")))
    tree = DecisionTree(kinds=["continuous", "toroidal", "categorical"]).fit(x, y)
    by_leaf = {r.leaf: r for r in tree_rules(tree, ["d", "a", "f"])}
    assert set(by_leaf) == set(range(tree.n_leaves_))
    wrapped = x.copy()
    wrapped[:, 1] = np.mod(wrapped[:, 1], 2 * np.pi)
    for row, leaf in zip(wrapped, tree.apply(x), strict=True):
        for j, ivs in enumerate(by_leaf[int(leaf)].intervals):
            assert any(lo <= row[j] < hi for lo, hi in ivs), (j, row[j], ivs)


# ------------------------------------------------------------------- edges


def test_edges_carry_the_conditions_and_leave_out_staying_put():
    edges = transition_edges(goto())
    pairs = [(e.source, e.target) for e in edges]
    assert ("start", "forward") in pairs and ("done", "start") in pairs
    assert ("forward", "forward") not in pairs  # staying put is not drawn
    left_right = [e for e in edges if (e.source, e.target) == ("forward", "right")]
    # the leaf left of 11.25° answers right with probability 0.1 and
    # the right-hand leaf answers right for certain
    found = {e.condition: e.probability for e in left_right}
    assert found == {
        "distance-to(A) > 2 and angle-to(A) in [11.25°, 180°)": pytest.approx(0.1),
        "distance-to(A) > 2 and angle-to(A) in [-180°, -11.25°)": None,
    }
    assert any(e.label.endswith("(p=0.10)") for e in left_right)
    with_loops = transition_edges(goto(), self_loops=True)
    assert ("forward", "forward") in [(e.source, e.target) for e in with_loops]


def test_function_transitions_give_edges_only_when_they_name_their_returns():
    fn = Function(lambda f, d: "b", returns=("a", "b"))
    h = hand_written("fn", [("a", "forward"), ("b", "idle")], [],
                     {"start": "a", "a": fn})
    pairs = {(e.source, e.target, e.condition) for e in transition_edges(h)}
    assert ("a", "b", "hand-written") in pairs


# ----------------------------------------------------------- text and DOT


def test_to_text_lists_features_bindings_and_rules():
    text = to_text(harvest())
    assert text.startswith("HFA harvest\n")
    assert "HFA go-to(A)" in text and "steer to A" in text
    assert "go-to(A=nearest-food)  (HFA)" in text
    assert "distance-to(A) (continuous)" in text and "angle-to(A) (toroidal)" in text
    assert "    start: -> go-to" in text and "    load: -> done" in text
    assert "      not done\n        -> go-to  [go-to 6]" in text
    assert "angle-to(A) in [-11.25°, 11.25°)" in text
    # each distinct HFA once
    assert text.count("HFA go-to") == 1


def test_to_dot_is_well_formed_with_a_cluster_per_hfa():
    h = hand_written("top", [State("h1", harvest()), State("h2", harvest())], [],
                     {"start": "h1", "h1": "h2"})
    dot = to_dot(h)
    assert dot.startswith('digraph "top" {') and dot.rstrip().endswith("}")
    assert dot.count("{") == dot.count("}")
    assert [h.name for h in hierarchy(h)] == ["top", "harvest", "go-to"]
    for name in ("top", "harvest", "go-to"):
        assert dot.count(f'subgraph "cluster_{name}"') == 1
    declared = set(re.findall(r'^\s+("[^"]+") \[label=', dot, re.M))
    for a, b in re.findall(r'^\s+("[^"]+") -> ("[^"]+")', dot, re.M):
        assert a in declared and b in declared
    assert '"harvest/go-to" -> "harvest/load" [label="done"];' in dot
    assert 'lhead="cluster_go-to"' in dot and "style=dashed" in dot
    assert '"top/h1" -> "harvest/start"' in dot and '"top/h2" -> "harvest/start"' in dot
    assert "angle-to(A) in [-11.25°, 11.25°)" in dot


def test_dot_strings_are_escaped():
    from hfa_marl.display import _q

    assert _q('a "b"\nc\\') == '"a \\"b\\"\\nc\\\\"'


@pytest.mark.skipif(shutil.which("dot") is None, reason="the graphviz binary is absent")
def test_graphviz_accepts_the_dot():  # pragma: no cover - depends on the machine
    out = subprocess.run(["dot", "-Tsvg"], input=to_dot(harvest()), text=True,
                         capture_output=True, check=True)
    assert "<svg" in out.stdout
