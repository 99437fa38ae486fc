"""Worlds for hfa-marl: the foraging testbed.

``from hfa_marl.envs import foraging_v0`` is the PettingZoo environment (its module
docstring is the documentation page). The batched core, layouts, config and scripted
policies are importable from here too.
"""

from hfa_marl.envs import foraging_v0
from hfa_marl.envs.config import ForagingConfig, Layout, draw_layout
from hfa_marl.envs.forager import HandCodedForager, RandomPolicy
from hfa_marl.envs.foraging import ForagingEnv
from hfa_marl.envs.world import ACTIONS, RAYS, ForagingWorld

__all__ = [
    "ACTIONS",
    "RAYS",
    "ForagingConfig",
    "ForagingEnv",
    "ForagingWorld",
    "HandCodedForager",
    "Layout",
    "RandomPolicy",
    "draw_layout",
    "foraging_v0",
]
