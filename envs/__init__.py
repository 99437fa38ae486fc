"""Worlds for hfa-marl: the foraging testbed.

``from hfa_marl.envs import foraging_v0`` is the PettingZoo environment (its module
docstring is the documentation page). The batched core, layouts, config and scripted
policies are importable from here too.

The modules, by role: the world (``world``, ``config``, ``foraging``,
``foraging_v0``), its drawing (``render``), hand-coded policies (``forager``);
teaching it: the scripted demonstrators (``scripted``), the one episode loop
(``episodes``), the lessons and curricula (``lessons``), the team coach (``coach``),
the library builder (``build``); the interactive trainer (``trainer``, the
controller; ``trainer_view``, its window; ``keymap``, its keys).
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
