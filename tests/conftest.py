"""Shared fixtures (a tiny world that is only a column table and an action list) and
the environment of the Python processes the tests start."""

from __future__ import annotations

import os

import matplotlib
import numpy as np
import pytest

os.environ.setdefault("MPLBACKEND", "Agg")
matplotlib.use("Agg")

# Python processes the tests start (``python -c``, a forkserver or spawned pool
# worker) import the installed hfa_marl, never the bare ``hfa_marl/`` folder of the
# current directory: that folder alone has no hfa_marl.envs or hfa_marl.analysis
# (the install maps envs/ and analysis/ there). The tests themselves import the
# installed copy too (pytest's importlib mode adds nothing to sys.path).
os.environ["PYTHONSAFEPATH"] = "1"


class TableWorld:
    """The least a world must offer an HFA: named columns, their kinds and atomic
    actions; and, to be a :class:`hfa_marl.grounding.World`, agents that act on
    arrays (here every observation is drawn afresh from a seeded generator, and no
    action changes anything)."""

    columns = (
        "x",
        "distance-to(station)",
        "angle-to(station)",
        "distance-to(food)",
        "angle-to(food)",
        "flag",
    )
    column_kinds = (
        "continuous",
        "continuous",
        "toroidal",
        "continuous",
        "toroidal",
        "categorical",
    )
    actions = ("forward", "rotate-left", "rotate-right", "idle")

    def __init__(self, n_agents: int = 4) -> None:
        self.n_agents = n_agents
        self._rng = np.random.default_rng(0)
        self._obs = np.zeros((n_agents, len(self.columns)))

    def _draw(self) -> np.ndarray:
        n, rng = self.n_agents, self._rng
        obs = np.empty((n, len(self.columns)))
        obs[:, 0] = rng.uniform(0, 1, n)
        obs[:, [1, 3]] = rng.uniform(0, 12, (n, 2))
        obs[:, [2, 4]] = rng.uniform(-np.pi, np.pi, (n, 2))
        obs[:, 5] = rng.integers(0, 2, n)
        self._obs = obs
        return obs.copy()

    def reset(self, seed: int | None = None) -> np.ndarray:
        self._rng = np.random.default_rng(seed)
        return self._draw()

    def observe(self) -> np.ndarray:
        return self._obs.copy()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, ...]:
        if np.shape(actions) != (self.n_agents,):
            raise ValueError(f"one action per agent: ({self.n_agents},)")
        n = self.n_agents
        return (self._draw(), np.zeros(n, np.float32), np.zeros(n, bool),
                np.zeros(n, bool))


@pytest.fixture
def world() -> TableWorld:
    return TableWorld()
