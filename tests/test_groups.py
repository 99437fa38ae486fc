"""Groups: one shared HFA over some or all of a world's agents (the runtimes
themselves are compared in test_vectorized.py)."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import (
    HFA,
    DecisionTree,
    GroundingError,
    Group,
    Tree,
    hand_written,
)


def turner() -> HFA:
    """Forward while x <= 0.5, else rotate left: one tree on a continuous column."""
    tree = DecisionTree.from_dict({
        "classes": ["fwd", "left"], "kinds": ["continuous", "categorical"],
        "nodes": [{"feature": 0, "lo": "-inf", "hi": 0.5, "inside": 1, "outside": 2},
                  {"leaf": 0}, {"leaf": 1}],
        "leaves": [[1, 0], [0, 1]]})
    return hand_written("turner", [("fwd", "forward"), ("left", "rotate-left")],
                        [("x", "continuous")],
                        {"start": "fwd", "fwd": Tree(tree), "left": Tree(tree)})


def test_group_on_table_world_with_subset_and_bad_behavior(world):
    world.n_agents = 5  # a batched core: rows are agents
    g = Group(turner(), world, agents=[1, 3])
    assert list(g.indices) == [1, 3]
    obs = np.zeros((5, len(world.columns)))
    obs[:, 0] = [0.9, 0.1, 0.9, 0.9, 0.9]  # x: agent 1 goes forward, 3 turns
    g.reset(0)
    assert g.act_array(obs).tolist() == [3, 3]  # both start: idle
    assert g.act_array(obs).tolist() == [0, 0]  # start goes to fwd
    assert g.act_array(obs).tolist() == [0, 1]  # fwd's tree on each agent's x
    with pytest.raises(GroundingError, match="not in the library"):
        Group("no-such-behavior", world, library={})
    with pytest.raises(GroundingError, match="not agents of this env"):
        Group(turner(), world, agents=[7])
