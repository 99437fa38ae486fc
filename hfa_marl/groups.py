"""Homogeneous groups: one shared, immutable HFA broadcast to many agents.

A :class:`Group` owns the runtime state of its agents (current state at each level,
done flags, one random stream per agent) and turns observations into actions, through
PettingZoo dicts (``act``) or the batched core's arrays (``act_array``). Several groups
with different behaviors can share one env; each picks its own agents' rows.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from hfa_marl.arraydict import ArrayDict
from hfa_marl.errors import GroundingError
from hfa_marl.library import Library, load_library
from hfa_marl.model import HFA
from hfa_marl.rng import agent_keys
from hfa_marl.runtime import Runner
from hfa_marl.vectorized import VectorRuntime


def resolve_behavior(behavior: HFA | str, library: Mapping[str, HFA] | None) -> HFA:
    if isinstance(behavior, HFA):
        return behavior
    if isinstance(behavior, str):
        lib = library if library is not None else load_library()
        if behavior not in lib:
            raise GroundingError(
                f"behavior {behavior!r} is not in the library; known: {sorted(lib)}"
            )
        return lib[behavior]
    raise GroundingError(
        f"behavior must be an HFA or a library name, got {type(behavior).__name__}"
    )


#: Up to this many agents an action dict is built afresh (a handful of numpy calls
#: cost more than zipping the values in).
_FRESH_DICT = 64


class Group:
    """Runs ``behavior`` on ``agents`` of ``env`` (default: all of its agents).

    ``vectorized=False`` runs the reference runtime once per agent: the yardstick the
    vectorized runtime is tested against (same actions, tick for tick, given the same
    ``reset`` seed, stochastic leaves included).
    """

    def __init__(
        self,
        behavior: HFA | str,
        env: object,
        *,
        agents: Sequence[str] | None = None,
        bind: Mapping[str, str] | None = None,
        stochastic: bool = True,
        vectorized: bool = True,
        library: Library | Mapping[str, HFA] | None = None,
    ):
        self.behavior = resolve_behavior(behavior, library)
        self.env = env
        world = getattr(env, "unwrapped", env)
        possible = list(getattr(world, "possible_agents", None) or
                        getattr(env, "possible_agents", None) or [])
        if not possible and isinstance(getattr(world, "n_agents", None), int):
            possible = list(range(world.n_agents))  # a batched core: rows are agents
        if agents is None:
            if not possible:
                raise GroundingError(
                    "this env lists no possible_agents; pass agents=[...] explicitly"
                )
            agents = possible
        self.agents = list(agents)
        if len(set(self.agents)) != len(self.agents):
            raise GroundingError("a group's agents must be distinct")
        if possible:
            pos = {a: i for i, a in enumerate(possible)}
            unknown = [a for a in self.agents if a not in pos]
            if unknown:
                raise GroundingError(
                    f"agents {unknown[:5]} are not agents of this env "
                    f"(it has {len(possible)}: {possible[:3]}...)"
                )
            #: row of each of the group's agents in the batched core's arrays
            self.indices = np.array([pos[a] for a in self.agents], dtype=np.intp)
        else:
            self.indices = np.arange(len(self.agents))
        self.bind = dict(bind or {})
        self.stochastic = stochastic
        self.vectorized = vectorized
        if vectorized:
            self._vec = VectorRuntime(
                self.behavior, world, bind=self.bind, stochastic=stochastic
            )
        else:
            self._runners = [
                Runner(self.behavior, world, bind=self.bind, stochastic=stochastic)
                for _ in self.agents
            ]
        self._slot = {a: i for i, a in enumerate(self.agents)}
        #: the env whose ArrayDict observations this group takes as arrays (rows:
        #: possible_agents), and whether the group is all of them, in order (then its
        #: action dicts carry their array back to that env)
        self._source = world
        n_rows = len(possible) if possible else len(self.agents)
        self._all_rows = bool(len(self.indices) == n_rows and np.array_equal(
            self.indices, np.arange(n_rows)))
        self._whole_env = self._all_rows and self.agents == possible
        self._last: ArrayDict | None = None  # the last action dict returned
        self._last_actions: np.ndarray | None = None
        self._names: np.ndarray | None = None
        self.reset(0)  # reproducible until the user reseeds with reset(seed)

    def __len__(self) -> int:
        return len(self.agents)

    def reset(self, seed: int | None = None, *,
              seeds: Sequence[int] | None = None) -> None:
        """Start every agent over; ``seed`` fixes each agent's random stream.

        ``seeds`` (instead of ``seed``): the group's agents are ``len(seeds)`` equal
        consecutive blocks (independent arenas or episodes batched together), and
        block ``k`` gets ``agent_keys(seeds[k], block size)``: the keys a group of
        one block alone would get from ``reset(seeds[k])``."""
        if seeds is not None:
            if seed is not None:
                raise ValueError("reset takes seed or seeds, not both")
            seeds = list(seeds)
            per, rest = divmod(len(self.agents), max(len(seeds), 1))
            if not seeds or rest:
                raise ValueError(
                    f"reset(seeds=...): {len(self.agents)} agents do not split into "
                    f"{len(seeds)} equal blocks")
            keys = np.concatenate([agent_keys(s, per) for s in seeds])
        else:
            keys = agent_keys(seed, len(self.agents))
        self.keys = keys
        if self.vectorized:
            self._vec.reset(keys)
        else:
            for r, k in zip(self._runners, keys, strict=True):
                r.reset(int(k))

    def act_array(self, obs: np.ndarray) -> np.ndarray:
        """Actions of the group's agents from the batched core's observation array
        (one row per agent of the world); aligned with ``self.indices``."""
        obs = np.asarray(obs)
        rows = obs if self._all_rows and len(obs) == len(self.indices) \
            else obs[self.indices]
        return self._step(rows)

    def act(self, observations: Mapping[str, np.ndarray]) -> dict[str, int]:
        """PettingZoo dict in, dict out, for the group's agents that are present.

        An unmutated observation dict of this group's own env (an
        :class:`~hfa_marl.arraydict.ArrayDict`) is read as the array it carries, with
        no per-agent work; any other mapping is read value by value. When the group
        is all of the env's agents, the returned dict carries its action array (in
        agent order) back to the env's ``step``."""
        arr = observations.array if (type(observations) is ArrayDict
                                     and observations.source is self._source) \
            else None
        if arr is not None and len(arr) == len(self._source.possible_agents):
            rows = arr if self._all_rows else arr[self.indices]
            actions = self._step(rows)
            if self._whole_env:
                return self._action_dict(actions)
            return dict(zip(self.agents, actions.tolist(), strict=True))
        present = [a for a in self.agents if a in observations]
        if not present:
            return {}
        rows = np.asarray(list(map(observations.__getitem__, present)))
        if len(present) == len(self.agents):
            actions = self._step(rows)
        else:
            idx = np.fromiter(map(self._slot.__getitem__, present), dtype=np.intp,
                              count=len(present))
            full = np.zeros((len(self.agents), rows.shape[1]), dtype=rows.dtype)
            full[idx] = rows
            actions = self._step(full, idx)
        return dict(zip(present, actions.tolist(), strict=True))

    def _action_dict(self, actions: np.ndarray) -> ArrayDict:
        """``{agent: action}`` for all agents, carrying ``actions``. Made from the
        last one this group returned when that one is untouched (its array still
        ours): a C-level copy, then only the agents whose action changed (about a
        fifth a tick) are set; for a few agents a fresh dict is cheaper."""
        last = self._last
        if (len(actions) > _FRESH_DICT and last is not None
                and last.array is self._last_actions
                and last.source is self._source and len(last) == len(actions)):
            d = ArrayDict(last)
            changed = np.flatnonzero(actions != self._last_actions)
            if len(changed):
                if self._names is None:  # the agent ids, for gathers in C
                    self._names = np.array(self.agents, dtype=object)
                dict.update(d, zip(self._names.take(changed).tolist(),
                                   actions.take(changed).tolist(), strict=True))
        else:
            d = ArrayDict(zip(self.agents, actions.tolist(), strict=True))
        actions.flags.writeable = False  # the dict's values are these, for good
        d.array = actions
        d.source = self._source
        self._last, self._last_actions = d, actions
        return d

    def _step(self, rows: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        if self.vectorized:
            return self._vec.step(rows, idx)
        which = range(len(self.agents)) if idx is None else idx
        return np.array([self._runners[i].step(rows[i]) for i in which], dtype=np.int64)

    def paths(self, agent: str) -> list[str]:
        """The agent's current state at each level, root first."""
        i = self._slot[agent]
        return self._vec.paths(i) if self.vectorized else self._runners[i].path()
