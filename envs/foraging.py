"""The PettingZoo ``ParallelEnv`` face of the foraging world: a thin dict adapter over
:class:`~hfa_marl.envs.world.ForagingWorld`.

Each step turns the action dict into one array (one C-level pass over the values'
types, then ``np.array``), calls ``world.step`` once and zips the resulting arrays
back into dicts; there is no other per-agent Python work. The observation dicts are
:class:`~hfa_marl.arraydict.ArrayDict` s: plain dicts whose rows are views of one
array they carry, which :meth:`hfa_marl.Group.act` takes directly; the action dict a
group returns for all agents carries its array the same way, and ``step`` takes it
without unpacking (any change to either dict drops its array). Documentation of
the environment (state layout, reset options, errors): ``hfa_marl.envs.foraging_v0``.
"""

from __future__ import annotations

import math
import numbers
import warnings
from collections.abc import Iterator, Mapping
from typing import Any, ClassVar

import gymnasium
import numpy as np
from gymnasium.spaces import Box, Discrete, Space
from pettingzoo import ParallelEnv
from pettingzoo.utils.env_logger import EnvLogger

from hfa_marl.arraydict import ArrayDict
from hfa_marl.envs.config import ForagingConfig
from hfa_marl.envs.world import (
    ACTIONS,
    PI32,
    ForagingWorld,
    agent_id,
    invalid_action_message,
)

__all__ = ["ForagingEnv", "UnknownAgentError"]

_N_ACTIONS = len(ACTIONS)
_PREFIX = "agent_"
#: Up to this many agents, a tick's reward dict is made in one zip (see step).
_FEW = 64

#: Exact types of action values the fast path of ``step`` converts without looking
#: at each value; anything else goes through :func:`_is_action` one by one.
_NUMBER_TYPES = frozenset(
    {int, float}
    | {np.dtype(c).type for c in np.typecodes["AllInteger"]}
    | {np.float16, np.float32, np.float64, np.longdouble}
)


class UnknownAgentError(KeyError):
    """An agent id that is not one of ``possible_agents`` (a ``KeyError``, as a dict
    lookup would raise, with a readable message)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


def _is_action(value: Any) -> bool:
    """The one rule for an action value: an int (Python or numpy, not a bool) or an
    integral float, in ``[0, 6)``; a 0-d numpy array of such a number counts as the
    number. Strings, bytes, bools, None, nan, inf and sequences are not actions."""
    if isinstance(value, np.ndarray) and value.ndim == 0:
        value = value[()]
    if isinstance(value, bool | np.bool_):
        return False
    if isinstance(value, numbers.Integral):
        return 0 <= int(value) < _N_ACTIONS
    if isinstance(value, float | np.floating):
        f = float(value)
        return math.isfinite(f) and f.is_integer() and 0 <= f < _N_ACTIONS
    return False


class _SpaceMap(Mapping):
    """A read-only ``{agent: space}`` view that creates an agent's space only when it
    is looked up (through ``env.observation_space``/``env.action_space``)."""

    __slots__ = ("_env", "_get")

    def __init__(self, env: ForagingEnv, get: Any) -> None:
        self._env = env
        self._get = get

    def __getitem__(self, agent: Any) -> Space:
        return self._get(agent)

    def __contains__(self, agent: object) -> bool:
        return self._env._agent_index(agent) is not None

    def __iter__(self) -> Iterator[str]:
        return iter(self._env.possible_agents)

    def __len__(self) -> int:
        return len(self._env.possible_agents)

    def __repr__(self) -> str:
        return f"<lazy {{agent: space}} mapping of {len(self)} agents>"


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
        self._has_reset = False
        self._np_random: np.random.Generator | None = None
        # one space object per agent, made on first request (100,000 agents cost
        # nothing until someone asks), then the same object on every call
        self._obs_low = np.array(self.world.observation_low)
        self._obs_high = np.array(self.world.observation_high)
        self._obs_spaces: dict[str, Box] = {}
        self._act_spaces: dict[str, Discrete] = {}
        self._state_space: Box | None = None
        self._state_space_cycles = -1
        self._build_state_layout()
        # every agent is alive for the whole episode, so the flag dicts are copies
        # of one template (dict.copy is ~10x cheaper than dict.fromkeys)
        self._all_false = dict.fromkeys(self.possible_agents, False)
        self._all_zero = dict.fromkeys(self.possible_agents, 0.0)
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

    # ---------------------------------------------------------------- spaces
    def _agent_index(self, agent: object) -> int | None:
        """``i`` for ``agent_<i>`` with ``0 <= i < n_agents`` (canonical decimal),
        else None; no table of ids is kept."""
        if type(agent) is not str or not agent.startswith(_PREFIX):
            return None
        digits = agent[len(_PREFIX) :]
        if not (digits.isascii() and digits.isdecimal()):
            return None
        if len(digits) > 1 and digits[0] == "0":
            return None
        i = int(digits)
        return i if i < self.world.n_agents else None

    def _unknown_agent(self, agent: object, what: str) -> UnknownAgentError:
        n = self.world.n_agents
        return UnknownAgentError(
            f"foraging_v0: {what}({agent!r}): no such agent; possible agents are "
            f"agent_0 ... agent_{n - 1}."
        )

    def observation_space(self, agent: str) -> Box:
        """This agent's own ``Box`` (the same object on every call); raises
        :class:`UnknownAgentError` (a ``KeyError``) for an id not in
        ``possible_agents``."""
        try:
            return self._obs_spaces[agent]
        except (KeyError, TypeError):
            if self._agent_index(agent) is None:
                raise self._unknown_agent(agent, "observation_space") from None
        space = Box(low=self._obs_low, high=self._obs_high, dtype=np.float32)
        return self._obs_spaces.setdefault(agent, space)

    def action_space(self, agent: str) -> Discrete:
        """This agent's own ``Discrete(6)`` (the same object on every call, so
        seeding one agent's space leaves the others alone); raises
        :class:`UnknownAgentError` for an id not in ``possible_agents``."""
        try:
            return self._act_spaces[agent]
        except (KeyError, TypeError):
            if self._agent_index(agent) is None:
                raise self._unknown_agent(agent, "action_space") from None
        return self._act_spaces.setdefault(agent, Discrete(_N_ACTIONS))

    @property
    def observation_spaces(self) -> Mapping[str, Box]:
        """A lazy read-only mapping ``{agent: observation_space(agent)}``."""
        return _SpaceMap(self, self.observation_space)

    @property
    def action_spaces(self) -> Mapping[str, Discrete]:
        """A lazy read-only mapping ``{agent: action_space(agent)}``."""
        return _SpaceMap(self, self.action_space)

    # ---------------------------------------------------------------- randomness
    @property
    def np_random(self) -> np.random.Generator:
        """The env's generator for wrappers and users (frame skipping with a random
        count, say): ``reset(seed=s)`` makes it afresh from ``s``, as a stream
        independent of the world's (drawing from it never changes a trajectory);
        ``reset(seed=None)`` continues it. Made from entropy if read before any
        seeded reset."""
        if self._np_random is None:
            self._np_random = np.random.default_rng()
        return self._np_random

    @np_random.setter
    def np_random(self, value: np.random.Generator) -> None:
        if not isinstance(value, np.random.Generator):
            raise TypeError(
                "foraging_v0: np_random must be a numpy.random.Generator. "
                f"Got {type(value).__name__}."
            )
        self._np_random = value

    @property
    def world_np_random(self) -> np.random.Generator:
        """The world's generator (layouts, placement, contested loading), made by
        ``reset(seed)`` as ``np.random.default_rng(seed)``."""
        rng = self.world._rng
        if rng is None:
            raise RuntimeError("foraging_v0: call reset() before world_np_random.")
        return rng

    # ------------------------------------------------------------------ state
    def _build_state_layout(self) -> None:
        cfg = self.world.config
        lay = cfg.layout
        n = cfg.n_agents
        if lay is not None:
            n_p, n_k = len(lay.patches), len(lay.obstacles)
            food0 = [p[2] for p in lay.patches]
            max_r = max((o[2] for o in lay.obstacles), default=0.0)
        else:
            n_p, n_k = cfg.n_food_patches, cfg.n_obstacles
            food0 = [cfg.food_per_patch] * n_p
            max_r = cfg.obstacle_radius
        n_w = len(self.world.waypoint_names)
        size = cfg.arena_size
        blocks = (  # name, length, low, high
            ("t", 1, 0.0, None),
            ("deposited", 1, 0.0, None),
            ("regrowth_carry", 1, 0.0, 1.0),
            ("station", 2, 0.0, size),
            ("patch_xy", 2 * n_p, 0.0, size),
            ("patch_amounts", n_p, 0.0, float(max(food0, default=0))),
            ("obstacles", 3 * n_k, 0.0, None),
            ("waypoints", 2 * n_w, 0.0, size),
            ("agent_xy", 2 * n, 0.0, size),
            ("agent_headings", n, -PI32, PI32),
            ("agent_stored", n, 0.0, float(cfg.capacity)),
        )
        layout: dict[str, slice] = {}
        low = []
        high = []
        at = 0
        for name, length, lo, hi in blocks:
            layout[name] = slice(at, at + length)
            at += length
            low.append(np.full(length, lo, dtype=np.float32))
            high.append(np.full(length, np.nan if hi is None else hi, np.float32))
        high_a = np.concatenate(high)
        ob = high_a[layout["obstacles"]].reshape(-1, 3)
        ob[:, :2] = size
        ob[:, 2] = max_r
        self._state_low = np.concatenate(low)
        self._state_high = high_a
        self.state_layout: Mapping[str, slice] = layout
        self._food0 = float(sum(food0))
        self._n_patches = n_p

    @property
    def state_space(self) -> Box:
        """The ``Box`` of :meth:`state` (float32, finite bounds; the bounds of ``t``
        and ``deposited`` follow ``max_cycles``: a new object when it changes)."""
        cfg = self.world.config
        if self._state_space is None or self._state_space_cycles != cfg.max_cycles:
            high = self._state_high.copy()
            high[self.state_layout["t"]] = cfg.max_cycles
            # all food there can be: in the patches, carried at the start, regrown
            regrown = self._n_patches * math.ceil(cfg.regrowth * cfg.max_cycles)
            food = self._food0 + cfg.n_agents * cfg.capacity + regrown
            high[self.state_layout["deposited"]] = np.nextafter(
                np.float32(food), np.float32(np.inf)
            )
            self._state_space = Box(self._state_low, high, dtype=np.float32)
            self._state_space_cycles = cfg.max_cycles
        return self._state_space

    def state(self) -> np.ndarray:
        """The global state, one flat float32 array (layout: ``state_layout`` and the
        module documentation); a fresh array on every call."""
        if not self._has_reset:
            raise RuntimeError("foraging_v0: call reset() before state().")
        w = self.world
        lay = self.state_layout
        out = np.empty(self._state_low.shape, dtype=np.float32)
        ledger = w.food_ledger()
        out[lay["t"]] = w.t
        out[lay["deposited"]] = ledger["deposited"]
        out[lay["regrowth_carry"]] = getattr(w, "_regrow_acc", 0.0)
        out[lay["station"]] = w.station
        out[lay["patch_xy"]] = w.patch_centers.ravel()
        out[lay["patch_amounts"]] = w.patch_amounts
        out[lay["obstacles"]] = w.obstacles.ravel()
        out[lay["waypoints"]] = w.waypoints.ravel()
        out[lay["agent_xy"]].reshape(-1, 2)[:] = w.positions
        out[lay["agent_headings"]] = w.headings
        out[lay["agent_stored"]] = w.stored
        return out

    # ---------------------------------------------------------------- the API
    def reset(
        self, seed: int | None = None, options: dict | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        """Start an episode. ``seed``: None or an int >= 0. foraging_v0 takes no
        reset options: a key naming an env parameter raises ``ValueError``, any
        other key is ignored with a warning (see :func:`_check_options`)."""
        _check_seed(seed)
        _check_options(options)
        obs = self.world.reset(seed)  # column-major: see step
        if seed is not None:
            # a stream of its own, independent of the world's default_rng(seed)
            self._np_random = np.random.default_rng(
                np.random.SeedSequence(int(seed), spawn_key=(0,))
            )
        self._has_reset = True
        self.agents = self.possible_agents[:]
        return ArrayDict.of(self.agents, list(obs), obs, self), {
            a: {} for a in self.agents
        }

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        agents = self.agents
        if not agents:
            if not self._has_reset:
                raise RuntimeError("foraging_v0: call reset() before step().")
            # the episode is over: nobody is left to act or observe (PettingZoo's
            # own behaviour after the end: a warning and nothing happens)
            EnvLogger.warn_step_after_terminated_truncated()
            return {}, {}, {}, {}, {}
        if (
            type(actions) is ArrayDict
            and actions.source is self
            and len(actions) == len(agents) == self.world.n_agents
        ):
            # a group's own unmutated action dict for all agents: its array, in
            # agent order (world.step checks shape and range)
            a = actions.array
        else:
            a = self._action_array(actions)
        obs, rewards, _, truncations = self.world.step(a)
        truncated = bool(truncations[0])
        # the rows are views of obs; the dict carries obs for Group.act. obs stays
        # the world's column-major array (a row's values are strided): turning it
        # rows-first cost a full copy a tick, and the group reads it column-wise
        obs_d = ArrayDict.of(agents, list(obs), obs, self)
        # rewards are mostly zero: for many agents, copy a zero template, then set
        # the few others (a few agents: one zip costs less than finding them)
        paid = None if len(agents) <= _FEW else np.flatnonzero(rewards)
        if paid is None or 8 * paid.size > len(agents):
            rew_d = dict(zip(agents, rewards.tolist(), strict=True))
        else:
            rew_d = self._all_zero.copy()
            for k, r in zip(paid.tolist(), rewards[paid].tolist(), strict=True):
                rew_d[agents[k]] = r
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
        """One number per live agent, in agent order. A missing action, an action for
        an agent that is not live, or a value that is not an action raises
        ``ValueError`` naming the agent (and the value as given)."""
        agents = self.agents
        try:
            values = list(map(actions.__getitem__, agents))
        except KeyError as err:
            raise ValueError(self._missing_message(actions, err.args[0])) from None
        except (AttributeError, TypeError):
            if not isinstance(actions, Mapping):
                raise TypeError(
                    "foraging_v0: step() takes a dict {agent: action}. Got "
                    f"{type(actions).__name__}."
                ) from None
            raise
        if len(actions) != len(agents):
            raise ValueError(self._extra_message(actions))
        if _NUMBER_TYPES.issuperset(map(type, values)):
            a = np.array(values)  # int64 or float64 (object for huge ints)
            kind = a.dtype.kind
            if kind in "iu":
                if a.min() >= 0 and a.max() < _N_ACTIONS:
                    return a
            elif kind == "f":
                with np.errstate(invalid="ignore"):
                    if np.all((a >= 0) & (a < _N_ACTIONS) & (a == np.floor(a))):
                        return a
        for agent, value in zip(agents, values, strict=True):  # slow path
            if not _is_action(value):
                raise ValueError(invalid_action_message(agent, value))
        # only unusual but valid types get here (an IntEnum, a 0-d array)
        return np.array([float(v) for v in values], dtype=np.float64)

    def _missing_message(self, actions: Mapping, agent: str) -> str:
        msg = (
            f"foraging_v0: no action for {agent}; step() needs one action per live "
            "agent (env.agents)."
        )
        extra = self._extra_keys(actions)
        if extra:
            msg += f" The actions name {extra[0]!r}, which is not a live agent."
        return msg

    def _extra_message(self, actions: Mapping) -> str:
        extra = self._extra_keys(actions)
        return (
            f"foraging_v0: action for {extra[0]!r}, which is not a live agent "
            f"(env.agents: agent_0 ... agent_{len(self.possible_agents) - 1}); "
            "step() takes one action per live agent and no others."
        )

    def _extra_keys(self, actions: Mapping) -> list:
        live = set(self.agents)
        return [k for k in actions if k not in live]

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


def _check_seed(seed: Any) -> None:
    if seed is None:
        return
    if isinstance(seed, bool | np.bool_) or not isinstance(seed, int | np.integer):
        raise TypeError(
            "foraging_v0: reset(seed=...) must be None or an int >= 0. "
            f"Got seed={seed!r} ({type(seed).__name__})."
        )
    if seed < 0:
        raise ValueError(
            "foraging_v0: reset(seed=...) must be None or an int >= 0. "
            f"Got seed={seed}."
        )


def _check_options(options: Any) -> None:
    """foraging_v0 takes no reset options. A key that names an env parameter
    (``n_agents``, ...) is an error: those are fixed when the env is made. Other
    keys are ignored with a warning naming them (PettingZoo's API tests pass
    ``options={"options": 1}`` and expect ``reset`` to take it)."""
    if options is None:
        return
    if not isinstance(options, Mapping):
        raise TypeError(
            "foraging_v0: reset(options=...) must be None or a dict. "
            f"Got {type(options).__name__}."
        )
    if not options:
        return
    params = ForagingConfig.parameter_names()
    for key in options:
        if key in params or key == "render_mode":
            raise ValueError(
                f"foraging_v0: reset() cannot change {key!r}: env parameters are "
                f"fixed when the env is made (pass {key}= to parallel_env() or "
                "env()); foraging_v0 takes no reset options."
            )
    warnings.warn(
        f"foraging_v0: reset() ignores the options {sorted(map(str, options))}; "
        "foraging_v0 takes no reset options.",
        UserWarning,
        stacklevel=3,
    )
