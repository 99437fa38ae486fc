"""The HFA definition: JSON round trips of random HFAs (hypothesis), value semantics."""

from __future__ import annotations

import json
import pickle

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hfa_marl import (
    HFA,
    Constant,
    DecisionTree,
    Feature,
    State,
    Tree,
    done_state,
    start_state,
)
from hfa_marl.library import dumps

KINDS = ("continuous", "toroidal", "categorical")
ATOMIC = ("forward", "rotate-left", "rotate-right", "load-food", "idle")


@st.composite
def random_hfa(draw, child: HFA | None = None) -> HFA:
    n_feat = draw(st.integers(0, 3))
    kinds = [draw(st.sampled_from(KINDS)) for _ in range(n_feat)]
    params = ("A",) if draw(st.booleans()) else ()
    names = [f"f{j}" if not params or j else "distance-to(A)" for j in range(n_feat)]
    features = tuple(Feature(n, k) for n, k in zip(names, kinds, strict=True))
    n_atomic = draw(st.integers(1, 3))
    states = [start_state()]
    for k in range(n_atomic):
        states.append(State(f"s{k}", draw(st.sampled_from(ATOMIC))))
    if child is not None:
        bindings = {
            p: draw(st.sampled_from(["A", "station"]) if params else st.just("station"))
            for p in child.parameters
        }
        states.append(State("sub", child, bindings))
    if draw(st.booleans()):
        states.append(done_state())
    targets = [s.name for s in states[1:]]
    seed = draw(st.integers(0, 2**16))
    rng = np.random.default_rng(seed)
    transitions = []
    for s in states:
        if s.behavior == "done":
            transitions.append(Constant("start"))
            continue
        if draw(st.booleans()) or len(targets) < 2:
            transitions.append(Constant(draw(st.sampled_from(targets))))
            continue
        n = draw(st.integers(4, 40))
        cols = []
        for k in [*kinds, "categorical"]:
            if k == "categorical":
                cols.append(rng.integers(0, 3, n).astype(float))
            elif k == "toroidal":
                cols.append(rng.uniform(-np.pi, np.pi, n))
            else:
                cols.append(rng.normal(0, 10, n))
        x = np.column_stack(cols)
        y = rng.choice(targets, n)
        tree = DecisionTree(kinds=[*kinds, "categorical"], min_leaf=1).fit(x, y)
        transitions.append(Tree(tree))
    return HFA(
        draw(st.sampled_from(["top", "mid", "leaf-x"])) if child is None else "top",
        tuple(states),
        features,
        tuple(transitions),
        params,
    )


@settings(max_examples=40, deadline=None)
@given(random_hfa())
def test_json_round_trip_of_random_hfas(h):
    data = json.loads(json.dumps(h.to_json()))
    again = HFA.from_json(data, {})
    assert again == h
    assert dumps(again) == dumps(h)
    assert pickle.loads(pickle.dumps(h)) == h


@settings(max_examples=25, deadline=None)
@given(st.data())
def test_json_round_trip_of_random_hierarchies(data):
    child = data.draw(random_hfa())
    child = HFA(
        "kid", child.states, child.features, child.transitions, child.parameters
    )
    top = data.draw(random_hfa(child=child))
    text = json.loads(json.dumps(top.to_json()))
    again = HFA.from_json(text, {"kid": child})
    assert again == top
    assert again.states[-1 if top.done_index is None else -2].behavior == child
    assert dumps(again) == dumps(top)
