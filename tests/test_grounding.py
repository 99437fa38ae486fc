"""Grounding a behavior against a world (hfa_marl/grounding.py): the world's schema,
bindings, feature columns and action indices."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import GroundingError, State, hand_written
from hfa_marl.grounding import (
    check_bind,
    child_binding,
    feature_columns,
    schema_of,
    state_actions,
    top_binding,
)


def go_to():
    return hand_written(
        "go-to",
        [
            ("fwd", "forward"),
            ("left", "rotate-left"),
            ("right", "rotate-right"),
            ("done", "done"),
        ],
        [("distance-to(A)", "continuous"), ("angle-to(A)", "toroidal")],
        {"start": "fwd"},
        parameters=["A"],
    )


def between():
    """Two parameters, one feature that reads no target."""
    return hand_written(
        "between",
        [State("there", go_to(), {"A": "B"}), ("stay", "idle")],
        [("x", "continuous")],
        {"start": "there"},
        parameters=["A", "B"],
    )


# ----------------------------------------------------------------------- schema_of


def test_schema_of_a_world(world):
    assert schema_of(world) == (world.columns, world.actions)
    columns, actions = schema_of(world)
    assert isinstance(columns, tuple) and isinstance(actions, tuple)


def test_schema_of_an_env_reads_its_unwrapped_world(world):
    class Wrapper:
        unwrapped = world

    assert schema_of(Wrapper()) == (world.columns, world.actions)


def test_schema_of_a_pettingzoo_aec_env():
    from hfa_marl.envs import foraging_v0

    env = foraging_v0.env(n_agents=2)
    core = env.unwrapped.world
    assert schema_of(env) == (tuple(core.columns), tuple(core.actions))


def test_schema_of_a_pair_takes_any_sequences():
    assert schema_of((["a", "b"], ("idle",))) == (("a", "b"), ("idle",))
    assert schema_of(((), ())) == ((), ())


@pytest.mark.parametrize(
    "bad",
    [object(), 3, None, ("a", "b", "c"), ["cols", "acts"], {"columns": ("a",)}],
    ids=["object", "int", "None", "triple", "list", "dict"],
)
def test_schema_of_something_else_is_a_grounding_error(bad):
    with pytest.raises(GroundingError, match="offers no 'columns' and 'actions'") as e:
        schema_of(bad)
    assert type(bad).__name__ in str(e.value)
    assert "(columns, actions) pair" in str(e.value)


def test_a_world_needs_both_columns_and_actions():
    class OnlyColumns:
        columns = ("x",)

    class Wrapped:
        unwrapped = OnlyColumns()

    for bad in (OnlyColumns(), Wrapped()):
        with pytest.raises(GroundingError, match="offers no"):
            schema_of(bad)


# ----------------------------------------------------------------------- bindings


def test_top_binding_accepts_exactly_the_parameters():
    g = go_to()
    bind = {"A": "station"}
    got = top_binding(g, bind)
    assert got == bind and got is not bind  # a copy the caller may not change
    assert top_binding(between(), {"B": "food", "A": "station"}) == {
        "A": "station",
        "B": "food",
    }
    parameterless = hand_written("walk", [("fwd", "forward")], [], {"start": "fwd"})
    assert top_binding(parameterless, None) == {}
    assert top_binding(parameterless, {}) == {}


def test_top_binding_names_missing_parameters_and_how_to_bind_them():
    with pytest.raises(GroundingError, match=r"go-to: parameter\(s\) \['A'\] are not "
                       r"bound; pass bind=\{'A': \.\.\.\}"):
        top_binding(go_to(), None)
    with pytest.raises(GroundingError, match=r"between: parameter\(s\) \['B'\]"):
        top_binding(between(), {"A": "station"})


def test_top_binding_names_extra_parameters_and_lists_the_real_ones():
    with pytest.raises(
        GroundingError,
        match=r"go-to: bind names \['B'\], which are not parameters of this behavior "
        r"\(its parameters: \['A'\]\)",
    ):
        top_binding(go_to(), {"A": "station", "B": "food"})
    walk = hand_written("walk", [("fwd", "forward")], [], {"start": "fwd"})
    with pytest.raises(GroundingError, match=r"\['A'\].*its parameters: \[\]"):
        top_binding(walk, {"A": "station"})


def test_check_bind_gives_a_plain_dict():
    from types import MappingProxyType

    assert check_bind(None, "x") == {}
    got = check_bind(MappingProxyType({"A": "station"}), "x")
    assert type(got) is dict and got == {"A": "station"}


@pytest.mark.parametrize(
    "bad", [["A", "station"], "A=station", ("A", "station"), 3, {"A"}]
)
def test_check_bind_refuses_what_is_not_a_mapping(bad):
    with pytest.raises(
        GroundingError, match=r"^go-to: bind must be a mapping of parameter to target"
    ) as e:
        check_bind(bad, "go-to")
    assert type(bad).__name__ in str(e.value)
    assert "{'A': 'station'}" in str(e.value)  # the example of what it takes


@pytest.mark.parametrize(
    "bad", [{"A": 3}, {3: "station"}, {"A": None}, {("A",): "station"}, {"A": b"x"}]
)
def test_check_bind_refuses_names_that_are_not_strings(bad):
    with pytest.raises(
        GroundingError, match=r"^go-to: bind .*: parameters and targets are names"
    ):
        check_bind(bad, "go-to")


def test_child_binding_resolves_parent_parameters_through_the_parent():
    # the parent runs between(A=station, B=food); its child go-to binds A to B
    assert child_binding({"A": "station", "B": "food"}, {"A": "B"}) == {"A": "food"}
    # a ground target passes through; so does a name the parent does not bind
    assert child_binding({"A": "station"}, {"A": "nearest-food"}) == {
        "A": "nearest-food"
    }
    assert child_binding({}, {"A": "B"}) == {"A": "B"}
    # several parameters, swapped: each resolves once, not transitively
    assert child_binding({"A": "B", "B": "A"}, {"X": "A", "Y": "B"}) == {
        "X": "B",
        "Y": "A",
    }
    assert child_binding({"A": "station"}, {}) == {}


def test_child_binding_of_a_state_of_the_hierarchy():
    top = between()
    there = top.states[top.state_index("there")]
    parent = top_binding(top, {"A": "station", "B": "nearest-food"})
    assert child_binding(parent, there.bindings) == {"A": "nearest-food"}


# ------------------------------------------------------------------ feature columns


def test_feature_columns_are_the_indices_of_the_grounded_columns(world):
    assert feature_columns(go_to(), {"A": "station"}, world.columns) == [1, 2]
    assert feature_columns(go_to(), {"A": "food"}, world.columns) == [3, 4]
    top = between()
    assert feature_columns(top, {"A": "station", "B": "food"}, world.columns) == [0]
    walk = hand_written("walk", [("fwd", "forward")], [], {"start": "fwd"})
    assert feature_columns(walk, {}, world.columns) == []


def test_feature_columns_name_the_missing_column_and_the_binding(world):
    with pytest.raises(GroundingError) as e:
        feature_columns(go_to(), {"A": "nowhere"}, world.columns)
    message = str(e.value)
    assert message.startswith(
        "go-to: feature 'distance-to(A)' grounds to column 'distance-to(nowhere)' "
        "(with A=nowhere), which the world does not have"
    )
    assert repr(list(world.columns)) in message


def test_feature_columns_without_a_binding_say_so(world):
    with pytest.raises(
        GroundingError,
        match=r"feature 'x' grounds to column 'x', which the world does not have",
    ):
        feature_columns(between(), {}, ("y",))
    # an unbound slot stays a slot and is looked up as written
    with pytest.raises(GroundingError, match=r"column 'distance-to\(A\)', which"):
        feature_columns(go_to(), {}, world.columns)


# -------------------------------------------------------------------- state actions


def test_state_actions_map_atomic_states_to_action_indices(world):
    idle = world.actions.index("idle")
    g = go_to()
    assert state_actions(g, world.actions) == {
        0: idle,  # start performs idle
        1: world.actions.index("forward"),
        2: world.actions.index("rotate-left"),
        3: world.actions.index("rotate-right"),
        4: idle,  # done performs idle too
    }
    # a child HFA state has no action of its own
    assert state_actions(between(), world.actions) == {0: idle, 2: idle}


def test_state_actions_follow_the_world_s_action_order():
    actions = ("idle", "rotate-right", "forward", "rotate-left")
    assert state_actions(go_to(), actions) == {0: 0, 1: 2, 2: 3, 3: 1, 4: 0}


def test_state_actions_name_the_missing_action(world):
    fly = hand_written("fly", [("up", "fly-up")], [], {"start": "up"})
    with pytest.raises(GroundingError) as e:
        state_actions(fly, world.actions)
    assert str(e.value) == (
        "fly: state 'up' performs 'fly-up', which is not an action of the world; "
        f"its actions: {list(world.actions)}"
    )


@pytest.mark.parametrize("actions", [("forward", "rotate-left", "rotate-right"), ()])
def test_state_actions_require_idle(actions):
    walk = hand_written("walk", [("fwd", "forward")], [], {"start": "fwd"})
    with pytest.raises(
        GroundingError, match=r"the world has no 'idle' action, which start and done"
    ) as e:
        state_actions(walk, actions)
    assert repr(list(actions)) in str(e.value)


def test_the_world_protocol_is_met_by_the_world_a_team_and_the_test_double(world):
    from hfa_marl import load_library
    from hfa_marl.controllers import Team
    from hfa_marl.envs import ForagingWorld
    from hfa_marl.grounding import Schema, World

    forage = ForagingWorld(n_agents=3)
    team = Team(forage, ["harvest", "deposit"], library=load_library())
    for w in (world, forage, team):
        assert isinstance(w, World) and isinstance(w, Schema)
        obs = w.reset(1)
        assert obs.shape == (w.n_agents, len(w.columns))
        idle = w.actions.index("idle")
        out = w.step(np.full(w.n_agents, idle))
        assert len(out) == 4 and out[0].shape == obs.shape
        assert np.array_equal(w.observe(), out[0])
    assert not isinstance(("columns", "actions"), World)
