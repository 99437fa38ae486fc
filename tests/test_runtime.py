"""Tick semantics of the reference runtime, step by step on small hand-written HFAs."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import (
    HFA,
    Function,
    GroundingError,
    Runner,
    State,
    ValidationError,
    hand_written,
)

FWD, LEFT, RIGHT, IDLE = 0, 1, 2, 3
ROW = np.zeros(6)


def row(x: float = 0.0) -> np.ndarray:
    r = ROW.copy()
    r[0] = x
    return r


def finisher() -> HFA:
    """start -> forward -> done (when x > 0) -> start ..."""
    return hand_written(
        "finisher",
        [("forward", "forward"), ("done", "done")],
        [("x", "continuous")],
        {
            "start": "forward",
            "forward": lambda f, done: "done" if f["x"] > 0 else "forward",
        },
    )


def test_start_costs_one_tick(world):
    h = hand_written("walk", [("forward", "forward")], [], {"start": "forward"})
    r = Runner(h, world)
    r.reset(1)
    assert [r.step(ROW) for _ in range(3)] == [IDLE, FWD, FWD]
    assert r.path() == ["forward"]


def test_done_flag_is_seen_by_parent_in_the_same_tick(world):
    child = finisher()
    parent = hand_written(
        "parent",
        [("fin", child), ("left", "rotate-left")],
        [],
        {"start": "fin", "fin": lambda f, done: "left" if done else "fin"},
    )
    r = Runner(parent, world)
    r.reset(0)
    acts = []
    trace = []
    for x in [0, 0, 0, 1, 1, 1]:
        acts.append(r.step(row(x)))
        trace.append(r.path())
    # t0 parent start; t1 child start; t2 forward; t3 x>0: forward -> done and the
    # child performs done (idle, flag up); t4 the child leaves done and the parent,
    # deciding after it in the same phase, sees the flag -> left
    assert acts == [IDLE, IDLE, FWD, IDLE, LEFT, LEFT]
    assert trace[3] == ["fin", "done"]
    assert trace[4] == ["left"]


def test_child_is_reset_on_entry_and_done_flag_persists(world):
    child = finisher()
    seen = []

    def parent_t(f, done):
        seen.append(done)
        return "fin"

    parent = hand_written(
        "parent",
        [("fin", child), ("left", "rotate-left")],
        [],
        {"start": "fin", "fin": parent_t},
    )
    r = Runner(parent, world)
    r.reset(0)
    for _ in range(6):
        r.step(row(1))
    # the parent decides from t2 on: child start->forward, forward->done (performed:
    # flag up), done->start, start->forward; the flag is never cleared because the
    # parent never re-entered the child
    assert seen == [False, False, True, True]
    # re-entry clears it
    parent2 = hand_written(
        "parent2",
        [("fin", child), ("left", "rotate-left")],
        [],
        {"start": "left", "left": "fin", "fin": "fin"},
    )
    r2 = Runner(parent2, world)
    r2.reset(0)
    r2.root.children[1].done = True  # stale flag from an earlier run
    r2.step(ROW)  # start performs idle
    r2.step(ROW)  # start -> left
    r2.step(ROW)  # left -> fin: the child is reset here
    assert r2.root.children[1].done is False
    assert r2.root.children[1].state == 0


def test_parameters_ground_through_bindings(world):
    goto = hand_written(
        "go-to",
        [("fwd", "forward"), ("left", "rotate-left")],
        [("distance-to(A)", "continuous"), ("angle-to(A)", "toroidal")],
        {
            "start": "fwd",
            "fwd": lambda f, d: "left" if f["angle-to(A)"] > 0.5 else "fwd",
            "left": lambda f, d: "fwd" if f["angle-to(A)"] <= 0.5 else "left",
        },
        parameters=["A"],
    )
    top = hand_written("top", [State("go", goto, {"A": "food"})], [], {"start": "go"})
    r = Runner(top, world)
    r.reset(0)
    obs = np.zeros(6)
    obs[4] = 1.0  # angle-to(food)
    obs[2] = -1.0  # angle-to(station): must be ignored
    acts = [r.step(obs) for _ in range(4)]
    assert acts == [IDLE, IDLE, FWD, LEFT]
    with pytest.raises(GroundingError, match="not bound"):
        Runner(goto, world)
    with pytest.raises(GroundingError, match="distance-to\\(nowhere\\)"):
        Runner(goto, world, bind={"A": "nowhere"})


def test_unknown_action_is_a_grounding_error(world):
    h = hand_written("x", [("fly", "fly")], [], {"start": "fly"})
    with pytest.raises(GroundingError, match="'fly'"):
        Runner(h, world)


def test_function_returning_bad_state_is_reported(world):
    h = hand_written(
        "bad", [("fwd", "forward")], [], {"start": "fwd", "fwd": lambda f, d: "start"}
    )
    r = Runner(h, world)
    r.reset(0)
    r.step(ROW)  # start
    r.step(ROW)  # start -> fwd (a constant)
    with pytest.raises(ValidationError, match="only done"):
        r.step(ROW)


def test_vectorized_function_transition(world):
    calls = []

    def fn(f, done):
        calls.append(len(f["x"]))
        return np.where(f["x"] > 0, "left", "fwd")

    h = hand_written(
        "v",
        [("fwd", "forward"), ("left", "rotate-left")],
        [("x", "continuous")],
        {"start": "fwd", "fwd": Function(fn, ("fwd", "left"), vectorized=True)},
    )
    from hfa_marl import VectorRuntime

    vr = VectorRuntime(h, world)
    vr.reset(np.arange(4, dtype=np.uint64))
    obs = np.zeros((4, 6))
    obs[:2, 0] = 1
    vr.step(obs)
    vr.step(obs)
    assert list(vr.step(obs)) == [LEFT, LEFT, FWD, FWD]
    assert calls == [4]
