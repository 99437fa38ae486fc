"""The HFA definition: JSON round trips of random HFAs (hypothesis), value semantics,
and the construction rules (every check of ``HFA`` validation, each error naming the
state or field at fault)."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hfa_marl import (
    HFA,
    Constant,
    DecisionTree,
    Feature,
    State,
    Tree,
    ValidationError,
    done_state,
    hand_written,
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


def test_no_recursion_at_any_depth():
    a = hand_written("a", [("fwd", "forward")], [], {"start": "fwd"})
    b = hand_written("b", [("a", a)], [], {"start": "a"})
    with pytest.raises(ValidationError, match="recursion"):
        hand_written("a", [("b", b)], [], {"start": "b"})
    with pytest.raises(ValidationError, match="recursion"):
        hand_written("b", [("b", b)], [], {"start": "b"})


def test_start_and_done_rules():
    with pytest.raises(ValidationError, match="only the done state"):
        hand_written("r", [("fwd", "forward")], [], {"start": "fwd", "fwd": "start"})
    with pytest.raises(ValidationError, match="must go to 'start'"):
        hand_written("r", [("done", "done")], [], {"start": "done", "done": "done"})
    with pytest.raises(ValidationError, match="states\\[0\\]"):
        HFA("r", (State("fwd", "forward"),), (), (Constant("fwd"),))
    with pytest.raises(ValidationError, match="unknown state"):
        hand_written("r", [("fwd", "forward")], [], {"start": "nope"})


def test_child_parameters_must_be_bound():
    goto = hand_written(
        "go-to",
        [("fwd", "forward")],
        [("distance-to(A)", "continuous")],
        {"start": "fwd"},
        parameters=["A"],
    )
    with pytest.raises(ValidationError, match="not bound"):
        hand_written("top", [("go", goto)], [], {"start": "go"})
    with pytest.raises(ValidationError, match="does not have"):
        hand_written(
            "top", [State("go", goto, {"A": "x", "B": "y"})], [], {"start": "go"}
        )


def test_hand_written_refuses_unknown_states_and_needs_start():
    with pytest.raises(ValidationError, match="not states"):
        hand_written("t", [("a", "forward")], [], {"start": "a", "aa": "a"})
    with pytest.raises(ValidationError, match="where start goes"):
        hand_written("t", [("a", "forward")], [], {})


# ------------------------------------------------------------- construction rules

FWD = State("fwd", "forward")


def go_to() -> HFA:
    return hand_written(
        "go-to",
        [("fwd", "forward")],
        [("distance-to(A)", "continuous")],
        {"start": "fwd"},
        parameters=["A"],
    )


def fitted(kinds: list[str]) -> Tree:
    """A fixed tree over ``kinds`` columns whose only class is 'fwd'."""
    x = np.zeros((4, len(kinds)))
    return Tree(DecisionTree(kinds=kinds).fit(x, np.array(["fwd"] * 4)))


def build(
    states=(FWD,), transitions=None, features=(), parameters=(), name="h"
) -> HFA:
    """``start`` then ``states``; every transition goes to 'fwd' unless given."""
    full = (start_state(), *states)
    if transitions is None:
        transitions = tuple(
            Constant("start") if s.behavior == "done" else Constant("fwd")
            for s in full
        )
    return HFA(name, full, tuple(features), tuple(transitions), tuple(parameters))


#: every rule of HFA._validate (and of feature specs) without a test elsewhere in
#: this file: how to break it, and what the message must say (the state or field)
RULES = {
    "HFA name": (lambda: build(name="two words"), r"HFA name 'two words'"),
    "no states": (
        lambda: HFA("h", (), (), ()),
        r"HFA 'h': has no states",
    ),
    "state name": (
        lambda: build(states=(State("two words", "forward"),)),
        r"states\[1\] name 'two words' is invalid",
    ),
    "duplicate state names": (
        lambda: build(states=(FWD, State("fwd", "rotate-left"))),
        r"duplicate state names \['fwd'\]",
    ),
    "start state's behavior": (
        lambda: HFA("h", (State("start", "forward"), FWD), (), (Constant("fwd"),) * 2),
        r"states\[0\] must be the start state .*'start'/'forward'",
    ),
    "a second start": (
        lambda: build(states=(FWD, State("start", "idle"))),
        r"duplicate state names \['start'\]",
    ),
    "two done states": (
        lambda: build(states=(FWD, State("d1", "done"), State("d2", "done"))),
        r"more than one done state: \[2, 3\]",
    ),
    "parameter name": (
        lambda: build(parameters=("two words",)),
        r"parameter 'two words' is not a valid name",
    ),
    "duplicate parameters": (
        lambda: build(parameters=("A", "A")),
        r"duplicate parameters \('A', 'A'\)",
    ),
    "duplicate features": (
        lambda: build(features=(("x", "continuous"), ("x", "toroidal"))),
        r"duplicate features \['x', 'x'\]",
    ),
    "done selected as a feature": (
        lambda: build(features=(("done", "categorical"),)),
        r"'done' is implicit",
    ),
    "feature spec": (
        lambda: build(features=("x",)),
        r"feature 'x': expected a Feature",
    ),
    "feature kind": (
        lambda: build(features=(("x", "angular"),)),
        r"x: unknown feature kind 'angular'",
    ),
    "binding target": (
        lambda: build(states=(FWD, State("go", go_to(), {"A": "two words"}))),
        r"states\[2\] \('go'\): binding A='two words' is not a name",
    ),
    "atomic behavior name": (
        lambda: build(states=(State("fwd", "fly away"),)),
        r"states\[1\] \('fwd'\): behavior 'fly away' is not a name",
    ),
    "atomic behavior with bindings": (
        lambda: build(states=(State("fwd", "forward", {"A": "station"}),)),
        r"states\[1\] \('fwd'\): atomic behavior 'forward' takes no bindings",
    ),
    "behavior type": (
        lambda: build(states=(FWD, State("odd", 3))),
        r"states\[2\] \('odd'\): behavior must be a name or an HFA",
    ),
    "transition count": (
        lambda: build(transitions=(Constant("fwd"),)),
        r"2 states but 1 transition functions",
    ),
    "transition type": (
        lambda: build(transitions=(Constant("fwd"), "fwd")),
        r"transitions\[1\] \(state 'fwd'\): not a Transition",
    ),
    "tree column count": (
        lambda: build(
            features=(("x", "continuous"),),
            transitions=(Constant("fwd"), fitted(["categorical"])),
        ),
        r"transitions\[1\] \(state 'fwd'\): tree reads 1 columns, expected 2",
    ),
    "tree column kinds": (
        lambda: build(
            features=(("x", "continuous"),),
            transitions=(Constant("fwd"), fitted(["toroidal", "categorical"])),
        ),
        r"transitions\[1\] \(state 'fwd'\): tree column kinds "
        r"\['toroidal', 'categorical'\] do not match the features' kinds "
        r"\['continuous', 'categorical'\]",
    ),
    "unknown target state": (
        lambda: build(transitions=(Constant("fwd"), Constant("nope"))),
        r"transitions\[1\] \(state 'fwd'\): goes to unknown state 'nope'",
    ),
    "done goes to start": (
        lambda: build(
            states=(FWD, done_state()),
            transitions=(Constant("fwd"), Constant("done"), Constant("fwd")),
        ),
        r"transitions\[2\] \(state 'done'\): the done state must go to 'start'",
    ),
    "only done into start": (
        lambda: build(transitions=(Constant("fwd"), Constant("start"))),
        r"transitions\[1\] \(state 'fwd'\): only the done state may transition",
    ),
    "unbound child parameter": (
        lambda: build(states=(FWD, State("go", go_to()))),
        r"states\[2\] \('go'\): parameter\(s\) \['A'\] of 'go-to' are not bound",
    ),
    "binding a parameter the child lacks": (
        lambda: build(states=(FWD, State("go", go_to(), {"A": "x", "B": "y"}))),
        r"states\[2\] \('go'\): binds \['B'\], which 'go-to' does not have "
        r"\(its parameters: \['A'\]\)",
    ),
    "recursion": (
        lambda: build(name="go-to", states=(FWD, State("go", go_to(), {"A": "x"}))),
        r"states\[2\] \('go'\): recursion: 'go-to' would contain itself",
    ),
}


@pytest.mark.parametrize("rule", list(RULES))
def test_each_construction_rule_names_what_broke_it(rule):
    make, message = RULES[rule]
    with pytest.raises(ValidationError, match=message):
        make()


def test_the_rule_cases_are_otherwise_valid():
    """The breakers above start from HFAs that are valid: each case fails only by
    the rule it names."""
    assert build().state_names == ("start", "fwd")
    assert build(states=(FWD, done_state())).done_index == 2
    assert build(features=(("x", "continuous"),),
                 transitions=(Constant("fwd"), fitted(["continuous", "categorical"])))
    assert build(states=(FWD, State("go", go_to(), {"A": "station"}))).depth() == 2


def test_a_state_that_is_not_a_state_is_a_validation_error():
    with pytest.raises(ValidationError, match=r"states\[1\] is not a State"):
        HFA("h", (start_state(), ("fwd", "forward")), (), (Constant("fwd"),) * 2)
