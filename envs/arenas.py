"""Many independent arenas in one batched world, stepped together.

``ArenaWorld(config, n_arenas=K)`` holds ``K`` arenas of ``config.n_agents`` agents
each, one after the other in its arrays (arena ``k``'s agents are rows
``k * n ... (k + 1) * n - 1``). Each arena has its own layout, food, station and
generator, and draws from it exactly what a single :class:`ForagingWorld` of the same
seed would (layout, placement, headings, contested-loading priorities), so arena ``k``
after ``reset(seeds=s)`` follows, tick for tick and bit for bit, a single world after
``reset(s[k])`` given the same actions. Every tick is one pass over all agents of all
arenas: small episodes batch into one world.

Supported: every option that keeps arenas apart without geometry shared between
agents: no obstacles, no bodies (``agent_radius=0``), no agent senses
(``sense_agents=False``), a drawn layout (or a given one without agent placement).
:func:`arenas_supported` says whether a config qualifies.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hfa_marl.envs.config import ForagingConfig, draw_layout
from hfa_marl.envs.world import _BELOW_PI32, PI32, ForagingWorld

__all__ = ["ArenaWorld", "arenas_supported"]


def arenas_supported(config: ForagingConfig) -> str | None:
    """None if ``config`` can run as arenas of an :class:`ArenaWorld`, else why not."""
    lay = config.layout
    if config.agent_radius > 0:
        return "agent bodies (agent_radius > 0)"
    if config.sense_agents:
        return "agent senses (sense_agents=True)"
    if (lay is not None and lay.obstacles) or (lay is None and config.n_obstacles):
        return "obstacles"
    if lay is not None and lay.agents is not None:
        return "a layout that places the agents"
    return None


class ArenaWorld(ForagingWorld):
    """``n_arenas`` independent arenas of ``config.n_agents`` agents each, stepped
    together (see the module documentation). ``n_agents`` is all arenas' agents;
    ``agents_per_arena`` one arena's."""

    def __init__(self, config: ForagingConfig | None = None, *, n_arenas: int,
                 **kwargs: Any) -> None:
        if config is None:
            config = ForagingConfig.from_kwargs(**kwargs)
        elif kwargs:
            config = dataclasses.replace(config, **kwargs)
        if isinstance(n_arenas, bool) or not isinstance(n_arenas, int) or n_arenas < 1:
            raise ValueError(f"n_arenas must be an int >= 1; got {n_arenas!r}")
        why = arenas_supported(config)
        if why is not None:
            raise ValueError(f"ArenaWorld does not support {why}")
        self.arena_config = config
        self.n_arenas = n_arenas
        self.agents_per_arena = config.n_agents
        super().__init__(dataclasses.replace(config,
                                             n_agents=n_arenas * config.n_agents))
        n = self.agents_per_arena
        #: the arena of each agent (row)
        self.arena_of = np.repeat(np.arange(n_arenas), n)
        self._rngs: list[np.random.Generator] = []

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, *,
              seeds: Sequence[int] | None = None) -> np.ndarray:
        """Start every arena over: arena ``k`` as a single world after
        ``reset(seeds[k])`` (``seed``: arena ``k`` gets ``seed + k``)."""
        k_ar, n = self.n_arenas, self.agents_per_arena
        if seeds is None:
            if seed is None:
                raise ValueError("ArenaWorld.reset needs seeds=[...] (or a seed)")
            seeds = [int(seed) + k for k in range(k_ar)]
        seeds = [int(s) for s in seeds]
        if len(seeds) != k_ar:
            raise ValueError(f"reset(seeds=...): {len(seeds)} seeds for {k_ar} arenas")
        cfg = self.arena_config
        self._rngs = [np.random.default_rng(s) for s in seeds]
        self._rng = self._rngs[0]
        layouts = [cfg.layout if cfg.layout is not None else draw_layout(cfg, r)
                   for r in self._rngs]
        self._layouts = layouts
        self._layout = layouts[0]
        self._stations = np.array([lay.station for lay in layouts], dtype=np.float32)
        self._station = self._stations[0]
        p = len(layouts[0].patches)
        pxy = np.array([[q[:2] for q in lay.patches] for lay in layouts],
                       dtype=np.float32).reshape(k_ar, p, 2)
        self._patch_xy = pxy[0].T.copy()
        self._kpx = np.ascontiguousarray(pxy[:, :, 0])  # (K, P)
        self._kpy = np.ascontiguousarray(pxy[:, :, 1])
        a = self.arena_of
        self._amounts0 = np.array([[q[2] for q in lay.patches] for lay in layouts],
                                  dtype=np.int64).reshape(k_ar, p)
        self._amounts = self._amounts0.copy()
        self._flat_base = a * p  # row of each agent's arena in (K * P) tables
        self._kpxy = (self._kpx.reshape(-1), self._kpy.reshape(-1))
        self._obstacles = np.zeros((0, 3), dtype=np.float32)
        wps = np.array([[lay.waypoints[w] for w in self.waypoint_names]
                        for lay in layouts], dtype=np.float32).reshape(k_ar, -1, 2)
        self._waypoints = wps[0]
        self._awp = np.ascontiguousarray(wps[a].transpose(1, 2, 0))  # (W, 2, N)
        self._asx = self._stations[a, 0].copy()
        self._asy = self._stations[a, 1].copy()
        for k, rng in enumerate(self._rngs):
            rows = slice(k * n, (k + 1) * n)
            self._pos[:, rows] = self._free_positions(n, rng).T
            h = rng.uniform(-np.pi, np.pi, n).astype(np.float32)
            self._h[rows] = np.clip(h, -PI32, _BELOW_PI32)
        self._stored[:] = 0
        self._t = 0
        self._deposited = np.zeros(k_ar, dtype=np.int64)
        self._regrow_acc = 0.0
        # the compiled pass reads each agent's arena's rows of these
        self._arena = a
        self._tables = (a, self._stations, wps, np.stack(self._kpxy))
        return self._observe()

    # ------------------------------------------------------ spatial protocol
    def target_positions(
        self, target: str, *, indexed: bool = False
    ) -> tuple[np.ndarray, ...]:
        """As :meth:`ForagingWorld.target_positions`, each agent's target in its
        own arena (the base class's tables hold one layout): the station, the
        waypoints, and the nearest patch (sensed while its arena has food)."""
        self._require_reset()
        if self._stale:
            self._observe()
        n = self.n_agents
        if target == "station":
            pos = np.stack([self._asx, self._asy], axis=1)
            ok = np.ones(n, dtype=bool)
        elif target in self.waypoint_names:
            pos = np.ascontiguousarray(
                self._awp[self.waypoint_names.index(target)].T
            )
            ok = np.ones(n, dtype=bool)
        elif target == "nearest-food":
            ok = (self._amounts > 0).any(axis=1)[self.arena_of]
            if math.isfinite(self.arena_config.sight_range):
                ok &= self._seen
            pos = np.zeros((n, 2), dtype=np.float32)
            if self._amounts.shape[1]:
                flat = self._flat_base + self._near
                kx, ky = self._kpxy
                pos[:, 0] = np.where(ok, kx.take(flat), 0.0)
                pos[:, 1] = np.where(ok, ky.take(flat), 0.0)
        else:
            return super().target_positions(target, indexed=indexed)
        if indexed:
            return pos, np.arange(n), ok
        return pos, ok

    # ---------------------------------------------------------------- ledgers
    def food_ledger(self, arena: int | None = None) -> dict[str, int]:
        """Food units of all arenas together, or of ``arena``."""
        self._require_reset()
        if arena is None:
            amounts, stored, dep = self._amounts, self._stored, self._deposited
        else:
            n = self.agents_per_arena
            amounts = self._amounts[arena]
            stored = self._stored[arena * n:(arena + 1) * n]
            dep = self._deposited[arena]
        return {
            "in_patches": int(amounts.sum()),
            "carried": int(stored.sum(dtype=np.int64)),
            "deposited": int(np.sum(dep)),
        }

    def ledgers(self) -> list[dict[str, int]]:
        """One :meth:`food_ledger` per arena."""
        return [self.food_ledger(k) for k in range(self.n_arenas)]

    # ------------------------------------------------------------------- load
    def _load(self, loaders: np.ndarray) -> None:
        """As the single world's, arena by arena where a patch is contested (each
        arena's generator draws its own loaders' priorities, as alone)."""
        k_ar, p = self._amounts.shape
        amounts = self._amounts.reshape(-1)
        g = self.arena_of.take(loaders) * p + self._near.take(loaders)
        demand = np.bincount(g, minlength=k_ar * p)
        contested = demand > amounts
        if contested.any():
            in_c = contested.take(g)
            keep = [loaders[~in_c]]
            c_loaders, c_g = loaders[in_c], g[in_c]
            c_arena = c_g // p
            for k in np.unique(c_arena).tolist():
                mine = c_arena == k
                c_idx = c_loaders[mine]
                c_patch = c_g[mine] - k * p
                key = c_patch.astype(np.int64) << 32
                key |= self._rngs[k].integers(0, 1 << 32, size=c_idx.size,
                                              dtype=np.int64)
                order = np.argsort(key)
                c_patch = c_patch[order]
                counts = np.bincount(c_patch, minlength=p)
                starts = np.cumsum(counts) - counts
                rank = np.arange(c_idx.size) - starts.take(c_patch)
                keep.append(c_idx[order][rank < self._amounts[k].take(c_patch)])
            loaders = np.concatenate(keep)
            g = self.arena_of.take(loaders) * p + self._near.take(loaders)
            demand = np.bincount(g, minlength=k_ar * p)
        self._stored[loaders] += 1
        amounts -= demand
