"""The PettingZoo ``ParallelEnv`` face of the foraging world: a thin dict adapter over
:class:`~hfa_marl.envs.world.ForagingWorld`.

Each step turns the action dict into one array (``np.fromiter``), calls
``world.step`` once and zips the resulting arrays back into dicts; there is no other
per-agent Python work. Documentation of the environment: ``hfa_marl.envs.foraging_v0``.
"""

from __future__ import annotations

from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.spaces import Box, Discrete
from pettingzoo import ParallelEnv

from hfa_marl.envs.config import ForagingConfig
from hfa_marl.envs.world import ACTIONS, ForagingWorld, agent_id, invalid_action_message

__all__ = ["ForagingEnv"]


def _is_action(value: Any) -> bool:
    try:
        f = float(value)
    except (TypeError, ValueError):
        return False
    return f == int(f) and 0 <= f < len(ACTIONS)


class ForagingEnv(ParallelEnv):
    """Foraging with ``n_agents`` homogeneous agents (ids ``agent_0`` ...).

    Keyword arguments are the fields of :class:`ForagingConfig`; ``render_mode`` is
    ``None``, ``"rgb_array"`` or ``"human"``.
    """

    metadata: ClassVar[dict[str, Any]] = {
        "name": "foraging_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": 20,
        "is_parallelizable": True,
    }

    def __init__(self, render_mode: str | None = None, **kwargs: Any) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode {render_mode!r} is not supported; "
                f"known: {[None, *self.metadata['render_modes']]}"
            )
        self.render_mode = render_mode
        self.world = ForagingWorld(ForagingConfig.from_kwargs(**kwargs))
        n = self.world.n_agents
        self.possible_agents = [agent_id(i) for i in range(n)]
        self.agents: list[str] = []
        self._observation_space = Box(
            low=np.array(self.world.observation_low),
            high=np.array(self.world.observation_high),
            dtype=np.float32,
        )
        self._action_space = Discrete(len(ACTIONS))
        self.observation_spaces = dict.fromkeys(
            self.possible_agents, self._observation_space
        )
        self.action_spaces = dict.fromkeys(self.possible_agents, self._action_space)
        # every agent is alive for the whole episode, so the flag dicts are copies
        # of one template (dict.copy is ~10x cheaper than dict.fromkeys)
        self._all_false = dict.fromkeys(self.possible_agents, False)
        self._renderer: Any = None
        self._window: Any = None

    # -------------------------------------------------------------- the table
    @property
    def config(self) -> ForagingConfig:
        return self.world.config

    @property
    def columns(self) -> tuple[str, ...]:
        return self.world.columns

    @property
    def column_kinds(self) -> tuple[str, ...]:
        return self.world.column_kinds

    @property
    def actions(self) -> tuple[str, ...]:
        return self.world.actions

    @property
    def max_cycles(self) -> int:
        return self.world.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self.world.max_cycles = value

    def food_ledger(self) -> dict[str, int]:
        return self.world.food_ledger()

    def observation_space(self, agent: str) -> Box:
        return self._observation_space

    def action_space(self, agent: str) -> Discrete:
        return self._action_space

    # ---------------------------------------------------------------- the API
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        obs = np.ascontiguousarray(self.world.reset(seed))
        self.agents = self.possible_agents[:]
        return dict(zip(self.agents, obs, strict=True)), {a: {} for a in self.agents}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        agents = self.agents
        if not agents:  # the episode is over: nobody is left to act or observe
            return {}, {}, {}, {}, {}
        obs, rewards, _, truncations = self.world.step(self._action_array(actions))
        obs = np.ascontiguousarray(obs)
        truncated = bool(truncations[0])
        obs_d = dict(zip(agents, obs, strict=True))
        rew_d = dict(zip(agents, rewards.tolist(), strict=True))
        term_d = self._all_false.copy()  # nobody ever terminates
        # everybody truncates together
        trunc_d = dict.fromkeys(agents, True) if truncated else self._all_false.copy()
        info_d = {a: {} for a in agents}
        if truncated:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return obs_d, rew_d, term_d, trunc_d, info_d

    def _action_array(self, actions: dict[str, Any]) -> np.ndarray:
        """One float per live agent, in agent order; a missing or invalid action
        raises ``ValueError`` naming the agent and the value as given."""
        agents = self.agents
        try:
            a = np.fromiter(
                map(actions.__getitem__, agents), dtype=np.float64, count=len(agents)
            )
        except KeyError as err:
            raise ValueError(
                f"foraging_v0: no action for {err.args[0]}; step() needs one action "
                "per live agent."
            ) from None
        except (TypeError, ValueError):  # not numbers: found below
            a = None
        if a is None or not np.all((a >= 0) & (a < len(ACTIONS)) & (a == np.floor(a))):
            for agent in agents:  # slow path, only on error
                if not _is_action(actions[agent]):
                    raise ValueError(invalid_action_message(agent, actions[agent]))
        return a

    # -------------------------------------------------------------- rendering
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            gymnasium.logger.warn(
                "foraging_v0: render() was called without a render_mode; pass "
                "render_mode='rgb_array' or 'human' to parallel_env()."
            )
            return None
        from hfa_marl.envs.render import HumanWindow, Renderer

        if self.render_mode == "human":
            if self._window is None:
                self._window = HumanWindow(
                    self.metadata["name"], self.metadata["render_fps"]
                )
            if not self._window.available:  # no display: warned once, draw nothing
                return None
        if self._renderer is None:
            self._renderer = Renderer()
        frame = self._renderer.draw(self.world)
        if self.render_mode == "rgb_array":
            return frame
        self._window.show(frame)
        return None

    def close(self) -> None:
        if self._window is not None:
            self._window.close()
            self._window = None
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
