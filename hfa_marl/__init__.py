"""hfa-marl: train hierarchical finite-state automata (HFAs) from demonstration and
run them on many agents at once.

The core is domain-free: an HFA runs on any world that offers named feature columns
and atomic behaviors. The foraging testbed is :mod:`hfa_marl.envs`; batch evaluation
and plots are :mod:`hfa_marl.analysis`.
"""

from hfa_marl.controllers import Command, Team, TeamRunner
from hfa_marl.errors import (
    GroundingError,
    HFAError,
    LibraryError,
    NotFittedError,
    ValidationError,
)
from hfa_marl.features import DONE, Feature, FeatureKind
from hfa_marl.grounding import World
from hfa_marl.groups import Group
from hfa_marl.library import Library, load_library
from hfa_marl.model import (
    HFA,
    Constant,
    Function,
    State,
    Transition,
    Tree,
    done_state,
    hand_written,
    start_state,
)
from hfa_marl.runners import runner_for
from hfa_marl.runtime import Runner
from hfa_marl.training import Example, TrainingSession
from hfa_marl.tree import DecisionTree
from hfa_marl.vectorized import VectorRuntime

__version__ = "0.1.0"

__all__ = [
    "DONE",
    "HFA",
    "Command",
    "Constant",
    "DecisionTree",
    "Example",
    "Feature",
    "FeatureKind",
    "Function",
    "GroundingError",
    "Group",
    "HFAError",
    "Library",
    "LibraryError",
    "NotFittedError",
    "Runner",
    "State",
    "Team",
    "TeamRunner",
    "TrainingSession",
    "Transition",
    "Tree",
    "ValidationError",
    "VectorRuntime",
    "World",
    "__version__",
    "done_state",
    "hand_written",
    "load_library",
    "runner_for",
    "start_state",
]
