"""The batched core of the foraging world: every agent in arrays, one pass a tick.

:class:`ForagingWorld` takes and returns numpy arrays for all agents at once::

    world = ForagingWorld(ForagingConfig(n_agents=100_000))
    obs = world.reset(seed=0)                      # (n, d) float32
    obs, rewards, terminations, truncations = world.step(actions)   # actions: (n,) ints

A tick is compiled (:mod:`hfa_marl.envs._world_kernels`, numba, loaded by the first
observation): one loop over the agents moves them and loads and unloads food, one
observes them (station, nearest patch, waypoints, rays), with numpy's ``cos``,
``sin`` and ``arctan2`` between (LLVM's trigonometry need not give numpy's bits);
the same float32 operations as the numpy code it replaced (the tests' reference,
``tests/test_world_kernels.py``), so the same bits. The contested loads (random
priorities), the collision rounds and the crowd senses (:mod:`hfa_marl.envs.grid`,
the neighbour grid, itself compiled) are called from here. State is float32
(positions, headings) and int32 (stored food); patch amounts are int64.

Observations are returned as an (n, d) array in Fortran order (each column is
contiguous, which is what column-wise consumers such as a vectorized HFA runtime
read). A fresh array is returned on every call: earlier observations never change.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from hfa_marl.angles import wrap_angles
from hfa_marl.envs import grid as _grid
from hfa_marl.envs.config import ForagingConfig, Layout, draw_layout, min_distance
from hfa_marl.features import FeatureKind

#: The atomic behaviors, in action order (the ``Discrete`` action index).
ACTIONS = ("forward", "rotate-left", "rotate-right", "load-food", "unload-food", "idle")
FORWARD, ROTATE_LEFT, ROTATE_RIGHT, LOAD_FOOD, UNLOAD_FOOD, IDLE = range(6)

#: Range-sensor rays: column name and angle relative to the heading (left positive).
RAYS = (
    ("range-ahead", 0.0),
    ("range-ahead-left", math.pi / 4),
    ("range-ahead-right", -math.pi / 4),
    ("range-left", math.pi / 2),
    ("range-right", -math.pi / 2),
)

PI32 = np.float32(np.pi)  # 3.1415927 (just above pi): the float32 bound of angles
_TWO_PI32 = np.float32(2 * np.pi)
_BELOW_PI32 = np.nextafter(PI32, np.float32(0))
_EPS = 1e-4  # slack of obstacle ray hits, see _world_kernels.observe
#: Rounds of pairwise separation between bodies after the moves of a tick.
COLLISION_ROUNDS = 4
#: Passes that put still-overlapping bodies back before all movers are put back.
_MAX_FIX_PASSES = 32
_INTP = np.dtype(np.intp)
_NO_PROP = np.zeros((2, 0), dtype=np.float32)
#: The compiled kernels (:mod:`hfa_marl.envs._world_kernels`), loaded (numba
#: imported) by the first observation: importing the package does not load numba.
_kernels: Any = None
#: The compiled tick's float32 parameters, in the order of its vector (then the
#: six turns and the six moves of the actions).
_PARAM_NAMES = ("pi", "two_pi", "below_pi", "size", "station_r", "patch_r2",
                "sight2", "half", "cap", "r2", "eps", "inv0", "far")
_CAT = FeatureKind.CATEGORICAL.value
_CON = FeatureKind.CONTINUOUS.value
_TOR = FeatureKind.TOROIDAL.value


def agent_id(i: int) -> str:
    """The PettingZoo id of agent ``i``."""
    return f"agent_{i}"


def _readonly(a: np.ndarray) -> np.ndarray:
    v = a.view()
    v.flags.writeable = False
    return v


def _params(*, turn: np.ndarray, move: np.ndarray, **values: Any) -> np.ndarray:
    """The kernels' float32 parameter vector (``_PARAM_NAMES``, then ``turn`` and
    ``move`` of each action)."""
    assert set(values) == set(_PARAM_NAMES)
    return np.concatenate([
        np.array([values[k] for k in _PARAM_NAMES], dtype=np.float32),
        np.asarray(turn, dtype=np.float32), np.asarray(move, dtype=np.float32),
    ])


def _load_kernels() -> Any:
    """The compiled tick (numba imported on the first call)."""
    global _kernels
    if _kernels is None:
        from hfa_marl.envs import _world_kernels

        _kernels = _world_kernels
    return _kernels


class ForagingWorld:
    """The foraging world for ``config.n_agents`` agents, as arrays.

    Construct with a :class:`ForagingConfig` or its keyword arguments; call
    :meth:`reset` before :meth:`step`. See ``hfa_marl.envs.foraging_v0`` for the
    semantics of actions and observation columns.
    """

    actions: tuple[str, ...] = ACTIONS

    def __init__(self, config: ForagingConfig | None = None, **kwargs: Any) -> None:
        if config is None:
            config = ForagingConfig.from_kwargs(**kwargs)
        elif kwargs:
            unknown = sorted(set(kwargs) - set(ForagingConfig.parameter_names()))
            if unknown:
                raise TypeError(
                    f"foraging_v0 got unknown parameters {unknown}; known: "
                    f"{list(ForagingConfig.parameter_names())}"
                )
            config = dataclasses.replace(config, **kwargs)  # checks the result
        self._config = config
        n = config.n_agents
        lay = config.layout
        if lay is not None:
            self._n_patches = len(lay.patches)
            self._n_obstacles = len(lay.obstacles)
            self.waypoint_names: tuple[str, ...] = tuple(lay.waypoints)
        else:
            self._n_patches = config.n_food_patches
            self._n_obstacles = config.n_obstacles
            self.waypoint_names = tuple(
                f"waypoint-{k + 1}" for k in range(config.n_waypoints)
            )
        size = config.arena_size
        #: distance-to(nearest-food) when no patch holds food (and
        #: distance-to(nearest-agent) when there is no other agent).
        self.no_food_distance = float(np.float32(2.0 * math.sqrt(2.0) * size))
        self._build_columns()
        # state
        self._pos = np.zeros((2, n), dtype=np.float32)
        self._h = np.zeros(n, dtype=np.float32)
        self._stored = np.zeros(n, dtype=np.int32)
        self._rng: np.random.Generator | None = None
        self._layout: Layout | None = None
        self._t = 0
        self._deposited = np.zeros(1, dtype=np.int64)
        self._regrow_acc = 0.0
        self._stale = True
        self._turn_table = np.array(
            [0.0, config.turn_rate, -config.turn_rate, 0.0, 0.0, 0.0], dtype=np.float32
        )
        self._move_table = np.array([config.speed, 0, 0, 0, 0, 0], dtype=np.float32)
        # the compiled tick's inputs: cosines and sines of the headings (of the
        # last observation), the caches it leaves for the next step, every float32
        # constant (each computed as the numpy formulas did)
        self._cs = np.zeros((2, n), dtype=np.float32)  # (no views of it are kept:
        # a copied world's would be copies)
        self._near = np.zeros(n, dtype=np.intp)
        self._flags = np.zeros((3, n), dtype=bool)  # inside, under, seen
        #: ``relative``'s scratch (the rotated y), kept: a fresh one a call
        #: costs page faults
        self._ly = np.empty(0, dtype=np.float32)
        self._arena = np.zeros(n, dtype=np.intp)  # one arena: every agent's is 0
        self._bodies = config.agent_radius > 0
        r = np.float32(config.patch_radius)
        self._prm = _params(
            pi=PI32, two_pi=_TWO_PI32, below_pi=_BELOW_PI32,
            size=np.float32(size), station_r=np.float32(config.station_radius),
            patch_r2=r * r, sight2=np.float32(config.sight_range) ** 2,
            half=np.float32(size / 2), cap=np.float32(config.sensor_range),
            r2=np.float32(math.sqrt(0.5)), eps=np.float32(_EPS),
            inv0=np.float32(1.0 / (config.sensor_range + _EPS)),
            far=np.float32(self.no_food_distance),
            turn=self._turn_table, move=self._move_table,
        )

    # ----------------------------------------------------------------- columns
    def _build_columns(self) -> None:
        cfg = self._config
        cols: list[tuple[str, str, float, float]] = []
        far = self.no_food_distance
        if cfg.layout is not None:
            max_food = max((p[2] for p in cfg.layout.patches), default=0)
        else:
            max_food = cfg.food_per_patch

        def target(name: str) -> None:
            cols.append((f"distance-to({name})", _CON, 0.0, far))
            cols.append((f"angle-to({name})", _TOR, -PI32, PI32))

        target("station")
        cols.append(("inside-station", _CAT, 0.0, 1.0))
        target("nearest-food")
        cols.append(("food-below-me", _CON, 0.0, float(max_food)))
        cols.append(("food-stored-in-me", _CON, 0.0, float(cfg.capacity)))
        for name in self.waypoint_names:
            target(name)
        for name, _ in RAYS:
            cols.append((name, _CON, 0.0, cfg.sensor_range))
        if cfg.sense_agents:
            target("nearest-agent")
            cols.append(("agents-near-me", _CON, 0.0, float(max(cfg.n_agents - 1, 0))))
            target("crowd")
        if math.isfinite(cfg.sight_range):
            cols.append(("food-in-sight", _CAT, 0.0, 1.0))
        names = [c[0] for c in cols]
        #: rows of the observation the compiled pass does not write itself
        self._agent_row = (names.index("distance-to(nearest-agent)")
                           if cfg.sense_agents else -1)
        self._sight_row = (names.index("food-in-sight")
                           if math.isfinite(cfg.sight_range) else -1)
        self._n_targets = 2 + len(self.waypoint_names)  # station, food, waypoints
        self.columns: tuple[str, ...] = tuple(c[0] for c in cols)
        self.column_kinds: tuple[str, ...] = tuple(c[1] for c in cols)
        self.column_index: Mapping[str, int] = {
            c: k for k, c in enumerate(self.columns)
        }
        self.observation_low = _readonly(
            np.array([c[2] for c in cols], dtype=np.float32)
        )
        self.observation_high = _readonly(
            np.array([c[3] for c in cols], dtype=np.float32)
        )

    @property
    def n_columns(self) -> int:
        return len(self.columns)

    # ------------------------------------------------------------- properties
    @property
    def config(self) -> ForagingConfig:
        return self._config

    @property
    def n_agents(self) -> int:
        return self._config.n_agents

    @property
    def max_cycles(self) -> int:
        return self._config.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self._config = dataclasses.replace(self._config, max_cycles=value)

    @property
    def t(self) -> int:
        """Ticks since the last reset."""
        return self._t

    @property
    def layout(self) -> Layout:
        """The layout of the current episode (drawn or given), without agents."""
        self._require_reset()
        assert self._layout is not None
        return self._layout

    @property
    def positions(self) -> np.ndarray:
        """(n, 2) float32, read-only: agent positions."""
        return _readonly(self._pos.T)

    @property
    def headings(self) -> np.ndarray:
        """(n,) float32 in [-pi, pi), read-only: 0 is +x, counter-clockwise positive."""
        return _readonly(self._h)

    @property
    def stored(self) -> np.ndarray:
        """(n,) int32, read-only: food units each agent carries."""
        return _readonly(self._stored)

    @property
    def patch_centers(self) -> np.ndarray:
        """(P, 2) float32, read-only."""
        self._require_reset()
        return _readonly(self._patch_xy.T)

    @property
    def patch_amounts(self) -> np.ndarray:
        """(P,) int64, read-only: food units left in each patch."""
        self._require_reset()
        return _readonly(self._amounts)

    @property
    def initial_patch_amounts(self) -> np.ndarray:
        self._require_reset()
        return _readonly(self._amounts0)

    @property
    def patch_radius(self) -> float:
        return self._config.patch_radius

    @property
    def station(self) -> np.ndarray:
        """(2,) float32: the station's centre."""
        self._require_reset()
        return _readonly(self._station)

    @property
    def station_radius(self) -> float:
        return self._config.station_radius

    @property
    def obstacles(self) -> np.ndarray:
        """(K, 3) float32, read-only: x, y, radius."""
        self._require_reset()
        return _readonly(self._obstacles)

    @property
    def waypoints(self) -> np.ndarray:
        """(W, 2) float32, read-only, in the order of :attr:`waypoint_names`."""
        self._require_reset()
        return _readonly(self._waypoints)

    def food_ledger(self) -> dict[str, int]:
        """Food units ``in_patches``, ``carried`` by agents and ``deposited`` at the
        station since reset. Their sum never changes while ``regrowth`` is 0 (only
        :meth:`place` with ``stored=`` adds or removes food)."""
        self._require_reset()
        return {
            "in_patches": int(self._amounts.sum()),
            "carried": int(self._stored.sum(dtype=np.int64)),
            "deposited": int(self._deposited.sum()),
        }

    # ------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None) -> np.ndarray:
        """Start an episode; return the first observations (n, d).

        A seed makes a fresh generator; ``seed=None`` continues the current one (or
        draws one from entropy on the first reset). The layout (unless given) and
        the agents (unless the layout places them) are drawn from it.
        """
        if seed is not None or self._rng is None:
            self._rng = np.random.default_rng(seed)
        rng = self._rng
        cfg = self._config
        layout = cfg.layout if cfg.layout is not None else draw_layout(cfg, rng)
        agents = layout.agents
        if agents is not None:
            layout = dataclasses.replace(layout, agents=None)
        self._layout = layout
        self._station = np.array(layout.station, dtype=np.float32)
        self._patch_xy = (
            np.array([p[:2] for p in layout.patches], dtype=np.float32)
            .reshape(-1, 2)
            .T.copy()
        )
        self._amounts0 = np.array([p[2] for p in layout.patches], dtype=np.int64)
        self._amounts = self._amounts0.copy()
        self._obstacles = np.array(layout.obstacles, dtype=np.float32).reshape(-1, 3)
        self._waypoints = np.array(
            [layout.waypoints[k] for k in self.waypoint_names], dtype=np.float32
        ).reshape(-1, 2)
        n = cfg.n_agents
        agents = agents or {}
        if "positions" in agents:
            self._pos[:] = np.asarray(agents["positions"], dtype=np.float32).T
        else:
            self._pos[:] = self._free_positions(n, rng).T
        if "headings" in agents:
            self._h[:] = _wrap(np.asarray(agents["headings"], dtype=np.float32))
        else:
            self._h[:] = rng.uniform(-np.pi, np.pi, n).astype(np.float32)
            np.clip(self._h, -PI32, _BELOW_PI32, out=self._h)
        if "stored" in agents:
            self._stored[:] = agents["stored"]
        else:
            self._stored[:] = 0
        self._t = 0
        self._deposited = np.zeros(1, dtype=np.int64)
        self._regrow_acc = 0.0
        # the compiled pass's per-arena tables: one arena here
        self._tables = (self._arena, self._station.reshape(1, 2),
                        self._waypoints.reshape(1, -1, 2), self._patch_xy)
        return self._observe()

    def _free_positions(self, n: int, rng: np.random.Generator) -> np.ndarray:
        cfg = self._config
        size = cfg.arena_size
        pos = rng.uniform(0.0, size, size=(n, 2))
        for _ in range(1000):
            bad = self._in_obstacle(pos)
            if not bad.any():
                break
            pos[bad] = rng.uniform(0.0, size, size=(int(bad.sum()), 2))
        else:  # pragma: no cover - obstacles never cover the arena
            raise ValueError(
                "Cannot place agents outside the obstacles: lower n_obstacles."
            )
        if cfg.agent_radius > 0 and n > 1:
            pos = self._place_bodies(pos, rng)
        return pos

    def _place_bodies(self, pos: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Redraw the agents whose bodies overlap another (the later-drawn, or the
        higher index of two drawn together) until none do: random sequential
        placement, in rounds over all the overlapping agents at once."""
        cfg = self._config
        n = len(pos)
        size = cfg.arena_size
        r = cfg.agent_radius
        free = size * size - sum(math.pi * o[2] ** 2 for o in self._obstacles)
        cover = n * math.pi * r * r / max(free, 1e-300)
        if cover > 0.45:
            raise ValueError(
                f"Cannot place {n} agents of agent_radius={r:g} without overlaps: "
                f"their bodies would cover {cover:.0%} of the free arena (at most 45% "
                "fits by random placement). Lower n_agents or agent_radius, or raise "
                "arena_size."
            )
        two_r = 2.0 * r
        todo = np.arange(n)
        for _ in range(2000):
            p32 = pos.astype(np.float32)
            x = np.ascontiguousarray(p32[:, 0])
            y = np.ascontiguousarray(p32[:, 1])
            grid = _grid.Grid(x, y, size, two_r)
            i, j, _ = _grid.close_pairs(grid, two_r, among=todo)
            if i.size == 0:
                return pos
            # i is one of the new draws; redraw it if j is settled or comes later
            in_todo = np.zeros(n, dtype=bool)
            in_todo[todo] = True
            redo = np.where(in_todo[j], np.maximum(i, j), i)
            todo = np.unique(redo)
            pos[todo] = rng.uniform(0.0, size, size=(todo.size, 2))
            for _ in range(1000):
                bad = self._in_obstacle(pos[todo])
                if not bad.any():
                    break
                pos[todo[bad]] = rng.uniform(0.0, size, size=(int(bad.sum()), 2))
        raise ValueError(  # pragma: no cover - the coverage check comes first
            f"Cannot place {n} agents of agent_radius={r:g} without overlaps after "
            "2000 rounds of redrawing: lower n_agents or agent_radius."
        )

    def _in_obstacle(self, pos: np.ndarray) -> np.ndarray:
        """(k,) bool for (k, 2) float64 positions: strictly inside some obstacle."""
        bad = np.zeros(len(pos), dtype=bool)
        for ox, oy, r in self._obstacles.astype(np.float64):
            bad |= (pos[:, 0] - ox) ** 2 + (pos[:, 1] - oy) ** 2 < r * r
        return bad

    def _require_reset(self) -> None:
        if self._layout is None:
            raise RuntimeError("ForagingWorld: call reset() before using the world.")

    # ------------------------------------------------------------------ place
    def place(
        self,
        i: int | np.ndarray | list[int],
        *,
        position: Any = None,
        heading: Any = None,
        stored: Any = None,
    ) -> None:
        """Put agent(s) ``i`` into a situation: a position (x, y), a heading (radians,
        wrapped into [-pi, pi)) and/or a stored amount (an int in [0, capacity]).

        ``i`` is an index or an array of indices; values broadcast against it (one
        position (2,) for all, or (k, 2) one each). The next :meth:`observe` or
        :meth:`step` sees the new state. ``stored=`` changes the world's food total.
        """
        self._require_reset()
        n = self.n_agents
        idx = np.atleast_1d(np.asarray(i))
        if idx.dtype.kind not in "iu" or idx.ndim != 1:
            raise ValueError(
                f"place: agent index must be an int or 1-D ints. Got {i!r}."
            )
        out = (idx < 0) | (idx >= n)
        if out.any():
            raise ValueError(
                f"place: agent index {idx[out][0]} is out of range for {n} agents."
            )
        k = len(idx)
        if position is not None:
            pos = np.broadcast_to(np.asarray(position, dtype=np.float64), (k, 2))
            size = self._config.arena_size
            bad = ~np.all(np.isfinite(pos) & (pos >= 0) & (pos <= size), axis=1)
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                raise ValueError(
                    f"place: position {tuple(pos[j])} of {agent_id(int(idx[j]))} is "
                    f"outside the arena [0, {size:g}]^2."
                )
            bad = self._in_obstacle(pos)
            if bad.any():
                j = int(np.flatnonzero(bad)[0])
                raise ValueError(
                    f"place: position {tuple(pos[j])} of {agent_id(int(idx[j]))} is "
                    "inside an obstacle."
                )
        if heading is not None:
            hd = np.broadcast_to(np.asarray(heading, dtype=np.float64), (k,))
            if not np.all(np.isfinite(hd)):
                raise ValueError(f"place: heading must be finite. Got {heading!r}.")
        if stored is not None:
            st = np.broadcast_to(np.asarray(stored), (k,))
            cap = self._config.capacity
            if (
                st.dtype.kind not in "iuf"
                or np.any(st != np.round(st))
                or np.any(st < 0)
                or np.any(st > cap)
            ):
                raise ValueError(
                    f"place: stored must be ints in [0, capacity={cap}]. "
                    f"Got {stored!r}."
                )
        if position is not None and self._config.agent_radius > 0:
            new = self._pos.copy()
            new[:, idx] = pos.T
            pair = _grid.overlapping_pair(
                new.T, self._config.arena_size, min_distance(self._config.agent_radius)
            )
            if pair is not None:
                raise ValueError(
                    f"place: {agent_id(pair[0])} and {agent_id(pair[1])} would overlap "
                    f"(centres closer than 2 * agent_radius = "
                    f"{2 * self._config.agent_radius:g})."
                )
        if position is not None:
            self._pos[:, idx] = pos.T
        if heading is not None:
            self._h[idx] = _wrap(hd)
        if stored is not None:
            self._stored[idx] = st
        self._stale = True

    # ---------------------------------------------------------------- observe
    def observe(self) -> np.ndarray:
        """Observations (n, d) float32 for the current state."""
        self._require_reset()
        return self._observe()

    def _observe(self) -> np.ndarray:
        """The observation pass (compiled: ``_world_kernels.observe``, with
        numpy's ``cos``, ``sin`` and one ``arctan2`` for every target); leaves the
        caches the next step reads (``_cs``, ``_near``, ``_flags``)."""
        k = _kernels or _load_kernels()
        n = len(self._h)
        buf = np.empty((len(self.columns), n), dtype=np.float32)
        c, s = self._cs
        np.cos(self._h, out=c)
        np.sin(self._h, out=s)
        lxy = np.empty((2, self._n_targets, n), dtype=np.float32)
        near = np.empty(n, dtype=np.intp)
        flags = np.empty((3, n), dtype=bool)
        arena, stations, waypoints, pxy = self._tables
        amounts = self._amounts
        if amounts.ndim != 1:
            amounts = amounts.reshape(-1)
        k.observe(self._pos, self._cs, self._stored, arena, stations, waypoints, pxy,
                  amounts, self._obstacles, self._prm, self._sight_row, buf, lxy,
                  near, flags)
        ang = lxy[0]
        np.arctan2(lxy[1], ang, out=ang)
        k.fold_angles(ang, buf, self._prm)
        self._near = near
        self._flags = flags
        row = self._agent_row
        if row >= 0:
            x, y = self._pos
            self._agent_columns(x, y, c, s, buf[row : row + 5])
        self._stale = False
        return buf.T

    @property
    def _inside(self) -> np.ndarray:
        """(n,) bool: inside the station (at the last observation)."""
        return self._flags[0]

    @property
    def _under(self) -> np.ndarray:
        """(n,) bool: inside the nearest patch with food."""
        return self._flags[1]

    @property
    def _seen(self) -> np.ndarray:
        """(n,) bool: the nearest patch with food is in sight (some food left in
        the arena, within ``sight_range``)."""
        return self._flags[2]

    def _agent_senses(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """From one neighbour grid: the nearest other agent within sight (index, or
        -1), and how many others are within crowd_radius (and sight) with their
        centroid (float64 x, y; nan where none)."""
        cfg = self._config
        x, y = self._pos
        radius = min(cfg.crowd_radius, cfg.sight_range)
        grid = _grid.Grid(x, y, cfg.arena_size, radius)
        count, cx, cy, j = _grid.senses(grid, radius, cfg.sight_range)
        return j, count, cx, cy

    def _agent_columns(
        self,
        x: np.ndarray,
        y: np.ndarray,
        c: np.ndarray,
        s: np.ndarray,
        out: np.ndarray,
    ) -> None:
        """nearest-agent (within sight), agents-near-me and the crowd's centroid
        (within crowd_radius and sight).

        The senses and all but the arctangents of ``_target`` for the two targets
        come from one compiled pass (``_grid.agent_columns``, the same bits):
        ``out[1]`` and ``out[4]`` arrive holding the rotated x."""
        cfg = self._config
        radius = min(cfg.crowd_radius, cfg.sight_range)
        grid = _grid.Grid(x, y, cfg.arena_size, radius, with_rank=True)
        j, count, cx, cy, ly_near, ly_crowd = _grid.agent_columns(
            grid, radius, cfg.sight_range, c, s, self.no_food_distance, out
        )
        self._agent_cache = (j, count, cx, cy)
        k = _grid._k()
        for ang, ly in ((out[1], ly_near), (out[4], ly_crowd)):
            np.arctan2(ly, ang, out=ang)
            k.fold_pi(ang, PI32)  # as _target: -pi, not +pi (one compiled pass)

    # ------------------------------------------------------ spatial protocol
    def target_positions(
        self, target: str, *, indexed: bool = False
    ) -> tuple[np.ndarray, ...]:
        """Where the ground target ``target`` is as each agent senses it now: (n, 2)
        float32 positions and (n,) bools, False where the agent senses none (no
        food left or none in sight, no other agent in sight, an empty crowd).

        Targets: ``station``, ``nearest-food``, the waypoints, ``nearest-agent``
        and ``crowd`` (the last two whether or not ``sense_agents`` adds their
        columns).

        ``indexed=True``: ``(table, which, ok)`` instead, agent ``i`` sensing
        ``table[which[i]]`` where ``ok[i]`` (the world's own arrays, not to be
        written, valid until it changes): for ``nearest-food`` the patches and
        each agent's nearest, so a team reads them without an (n, 2) table."""
        self._require_reset()
        if self._stale:
            self._observe()
        n = self.n_agents
        if indexed:
            if target == "nearest-food" and self._patch_xy.shape[1]:
                # with limited sight the pass's _seen is ok (all False if no food)
                ok = self._seen if math.isfinite(self._config.sight_range) else (
                    np.full(n, (self._amounts > 0).any()))
                return (
                    _readonly(self._patch_xy.T),
                    _readonly(self._near),
                    _readonly(ok),
                )
            pos, ok = self.target_positions(target)
            return pos, np.arange(n), ok
        pos = np.zeros((n, 2), dtype=np.float32)
        if target == "station":
            pos[:] = self._station
            return pos, np.ones(n, dtype=bool)
        if target in self.waypoint_names:
            pos[:] = self._waypoints[self.waypoint_names.index(target)]
            return pos, np.ones(n, dtype=bool)
        if target == "nearest-food":
            ok = (
                np.zeros(n, dtype=bool)
                if not (self._amounts > 0).any()
                else (
                    self._seen.copy()
                    if math.isfinite(self._config.sight_range)
                    else np.ones(n, dtype=bool)
                )
            )
            n_p = self._patch_xy.shape[1]
            if n_p:
                # one gather from the patches plus a zero row (for agents that sense
                # none): a masked write over (n, 2) costs ten times as much
                table = np.zeros((n_p + 1, 2), dtype=np.float32)
                table[:-1] = self._patch_xy.T
                pos = table.take(np.where(ok, self._near, n_p), axis=0)
            return pos, ok
        if target in ("nearest-agent", "crowd"):
            cache = getattr(self, "_agent_cache", None)
            if not self._config.sense_agents or cache is None:
                cache = self._agent_senses()
            j, count, cx, cy = cache
            if target == "nearest-agent":
                ok = j >= 0
                pos[ok] = self._pos.T[j[ok]]
            else:
                ok = count > 0
                pos[ok, 0] = cx[ok]
                pos[ok, 1] = cy[ok]
            return pos, ok
        known = [
            "station",
            "nearest-food",
            *self.waypoint_names,
            "nearest-agent",
            "crowd",
        ]
        raise ValueError(f"Unknown target {target!r}; known: {known}.")

    def relative(
        self,
        points: np.ndarray,
        valid: np.ndarray,
        *,
        out: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """``distance-to`` and ``angle-to`` values (float32, the columns'
        conventions) of ``points[i]`` from agent ``i``; where ``valid`` is False,
        the values of a target nothing senses (``no_food_distance`` and 0.0).
        ``out``: two (n,) float32 arrays to write them into (a team's columns of
        its members' rows: no copy), returned."""
        if self._layout is None:
            self._require_reset()
        n = self._config.n_agents
        pts = np.asarray(points, dtype=np.float32).reshape(n, 2)
        ok = valid
        if type(ok) is not np.ndarray or ok.dtype != np.bool_ or ok.shape != (n,):
            ok = np.asarray(valid, dtype=bool).reshape(n)
        x, y = self._pos
        if self._stale:
            c = np.cos(self._h)
            s = np.sin(self._h)
        else:  # the observation pass's, of the same headings
            c, s = self._cs
        if out is None:
            dist = np.empty(n, dtype=np.float32)
            ang = np.empty(n, dtype=np.float32)
        else:
            dist, ang = out
            if dist.shape != (n,) or ang.shape != (n,) or not (
                    dist.dtype == ang.dtype == np.float32):
                raise ValueError("relative: out must be two (n,) float32 arrays")
        if n >= 512 and c.dtype == s.dtype == np.float32:
            # many agents (a team's members): _target's formulas in one compiled
            # pass (numba, loaded here), the arctangent numpy's; the same bits
            k = _grid._k()
            ly = self._ly
            if ly.shape != (n,):
                ly = self._ly = np.empty(n, dtype=np.float32)
            k.frames(pts[:, 0], pts[:, 1], x, y, c, s, dist, ang, ly)
            np.arctan2(ly, ang, out=ang)
            k.fold_pi(ang, PI32)  # as _target: -pi, not +pi
        else:
            _target(pts[:, 0], pts[:, 1], x, y, c, s, dist, ang)
        if np.count_nonzero(ok) != n:  # (faster than ok.all())
            off = ~ok
            dist[off] = self.no_food_distance
            ang[off] = 0.0
        return dist, ang

    # ------------------------------------------------------------------- step
    def step(
        self, actions: Any
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance one tick with one action per agent.

        Returns ``(obs (n, d) float32, rewards (n,) float32, terminations (n,) bool,
        truncations (n,) bool)``. Rewards are the food units each agent unloaded at
        the station this tick. No agent ever terminates; all truncate together when
        ``t`` reaches ``max_cycles`` (stepping on is allowed and keeps them truncated).
        """
        if self._layout is None:
            self._require_reset()
        n = len(self._h)
        a = actions
        if not (type(a) is np.ndarray and a.dtype is _INTP and a.shape == (n,)):
            a = self._check_actions(actions)
        if self._stale:
            self._observe()  # refresh the caches the step reads
        k = _kernels or _load_kernels()
        cfg = self._config
        rewards = np.empty(n, dtype=np.float32)
        prop = np.empty((2, n), dtype=np.float32) if self._bodies else _NO_PROP
        amounts = self._amounts
        if amounts.ndim != 1:
            amounts = amounts.reshape(-1)
        # rotate, move (obstacles block), load unless contested, unload: compiled
        done = k.step(a, self._pos, prop, self._h, self._cs, self._stored,
                      self._flags, self._near, self._arena, amounts, self._deposited,
                      self._obstacles, self._prm, cfg.capacity, rewards)
        if done < 0:  # nothing changed
            i = -1 - done
            raise ValueError(invalid_action_message(agent_id(i), a[i]))
        if self._bodies:  # the proposed moves, then no two bodies overlap
            x, y = self._pos
            self._resolve_bodies(x, y, prop[0], prop[1])
            self._pos[:] = prop
        if done == 1:  # a patch has fewer units than loaders: random priorities
            self._load(np.flatnonzero(
                (a == LOAD_FOOD) & self._under & (self._stored < cfg.capacity)
            ))
        # regrowth
        if cfg.regrowth > 0:
            self._regrow_acc += cfg.regrowth
            units = math.floor(self._regrow_acc)
            if units:
                self._regrow_acc -= units
                np.minimum(self._amounts + units, self._amounts0, out=self._amounts)
        self._t += 1
        obs = self._observe()
        terminations = np.zeros(n, dtype=bool)
        truncations = np.zeros(n, dtype=bool)
        if self._t >= cfg.max_cycles:
            truncations[:] = True
        return obs, rewards, terminations, truncations

    def _resolve_bodies(
        self, x0: np.ndarray, y0: np.ndarray, x: np.ndarray, y: np.ndarray
    ) -> None:
        """Move the proposed positions ``(x, y)`` (in place) so that no two bodies
        overlap, given that the positions ``(x0, y0)`` at the start of the tick do
        not.

        ``COLLISION_ROUNDS`` rounds of pairwise separation: every overlapping pair
        with an agent that moved or was pushed is pushed apart along the line of
        centres, each by half the overlap (pushes from all pairs add up; both
        bodies yield equally, whatever their indices). A push is clamped to the
        walls and to ``agent_radius`` per coordinate per tick; a push into an
        obstacle is undone. Then the fix passes: every agent of a pair still closer
        than ``min_distance`` that moved this tick goes back to where it started
        the tick (both, if both moved); going back can uncover a new overlap, so
        this repeats, up to ``_MAX_FIX_PASSES`` times, after which every agent that
        moved goes back: the start state is valid, so this always ends valid.

        All of it runs on one grid binned at the proposed positions: every position
        met here lies within ``D = max(sqrt(2) * agent_radius, speed)`` of the
        binned one, so the pairs binned within ``2 * agent_radius + 2 * D`` hold
        every overlap. The rounds and passes are compiled loops over those pairs
        (:mod:`hfa_marl.envs._grid_kernels`); a pair with no displaced end is
        skipped, so listing pairs of agents that never move changes nothing.
        """
        cfg = self._config
        n = cfg.n_agents
        r = cfg.agent_radius
        if n < 2 or not _grid._k().any_moved(x, y, x0, y0):
            return
        slack = max(math.sqrt(2.0) * r, cfg.speed) * (1 + 1e-6)
        reach = 2 * r + 2 * slack + 1e-6 * cfg.arena_size
        grid = _grid.Grid(x, y, cfg.arena_size, reach, with_rank=True)
        # on the grid's sorted copies: the two ends of a pair are near in memory;
        # the kernel reads the start positions through the order, and writes the
        # agents it displaced back into (x, y) itself
        obstacles = self._obstacles.astype(np.float64).reshape(-1, 3)
        lim = np.float32(min_distance(r) ** 2)
        ok = _grid._k().resolve_bodies(
            grid.xs, grid.ys, grid.order, grid.rank,
            np.ascontiguousarray(x0, dtype=np.float32),
            np.ascontiguousarray(y0, dtype=np.float32), grid.bounds, grid.nc,
            grid.size, reach, r, obstacles, COLLISION_ROUNDS, _MAX_FIX_PASSES, lim,
            x, y,
        )
        if not ok:
            x[:] = x0
            y[:] = y0

    def _load(self, loaders: np.ndarray) -> None:
        """Grant one unit to each loader; where a patch has fewer units than loaders,
        the units go to the loaders ranked first by a random priority drawn from the
        world's generator."""
        amounts = self._amounts
        n_p = len(amounts)
        patch = self._near.take(loaders)
        demand = np.bincount(patch, minlength=n_p)
        contested = demand > amounts
        if contested.any():
            in_c = contested.take(patch)
            c_idx = loaders[in_c]
            c_patch = patch[in_c]
            # sort by patch, then by a random priority (exact int64 keys)
            key = c_patch.astype(np.int64) << 32
            key |= self._rng.integers(0, 1 << 32, size=c_idx.size, dtype=np.int64)
            order = np.argsort(key)
            c_patch = c_patch[order]
            counts = np.bincount(c_patch, minlength=n_p)
            starts = np.cumsum(counts) - counts
            rank = np.arange(c_idx.size) - starts.take(c_patch)
            won = c_idx[order][rank < amounts.take(c_patch)]
            loaders = np.concatenate([loaders[~in_c], won])
            patch = self._near.take(loaders)
            demand = np.bincount(patch, minlength=n_p)
        self._stored[loaders] += 1
        amounts -= demand

    def _check_actions(self, actions: Any) -> np.ndarray:
        n = self.n_agents
        a = np.asarray(actions)
        if a.shape != (n,):
            raise ValueError(
                f"actions must have shape ({n},), one per agent. Got shape {a.shape}."
            )
        kind = a.dtype.kind
        if kind != "b" and isinstance(actions, list | tuple):
            # np.asarray made a True among numbers the action 1: not an action
            for k, v in enumerate(actions):
                if isinstance(v, bool | np.bool_):
                    raise ValueError(invalid_action_message(agent_id(k), v))
        if kind == "b":  # True is not an action (the dict path's rule too)
            bad = np.ones(n, dtype=bool)
        elif kind in "iu":
            bad = None
            # one pass: as unsigned, a negative action is a huge one
            u = a if kind == "u" else a.view(a.dtype.str.replace("i", "u"))
            if n and np.maximum.reduce(u, axis=None) >= len(ACTIONS):
                bad = (a < 0) | (a >= len(ACTIONS))
        elif kind == "f":
            with np.errstate(invalid="ignore"):
                ok = (a >= 0) & (a < len(ACTIONS)) & (a == np.floor(a))
            bad = None if ok.all() else ~ok
        else:
            bad = np.ones(n, dtype=bool)
            for k, v in enumerate(a.tolist()):  # an int, or an integral float
                if isinstance(v, bool) or not isinstance(
                        v, int | float | np.integer | np.floating):
                    continue
                if 0 <= v < len(ACTIONS) and v == int(v):
                    bad[k] = False
            if not bad.any():
                bad = None
        if bad is not None:
            k = int(np.flatnonzero(bad)[0])
            raise ValueError(invalid_action_message(agent_id(k), a[k]))
        return a.astype(np.intp, copy=False)


def invalid_action_message(agent: str, value: Any) -> str:
    if isinstance(value, np.generic):
        value = value.item()
    names = ", ".join(f"{k}={name}" for k, name in enumerate(ACTIONS))
    return (
        f"{agent}: action {value!r} is not in Discrete({len(ACTIONS)}); "
        f"valid actions: {names}."
    )


def _wrap(h: np.ndarray) -> np.ndarray:
    """Headings into [-pi, pi) as float32 (the core's one angle wrap, shifted)."""
    h = np.asarray(wrap_angles(np.asarray(h, np.float64) + np.pi) - np.pi, np.float32)
    return np.clip(h, -PI32, _BELOW_PI32)


def _target(
    tx: Any,
    ty: Any,
    x: np.ndarray,
    y: np.ndarray,
    c: np.ndarray,
    s: np.ndarray,
    dist: np.ndarray,
    ang: np.ndarray,
) -> np.ndarray:
    """Write the distance to (tx, ty) and its angle relative to the heading (in
    [-pi, pi), left positive) into ``dist`` and ``ang``; return ``dist``."""
    dx = np.subtract(tx, x, dtype=np.float32)
    dy = np.subtract(ty, y, dtype=np.float32)
    np.multiply(dx, dx, out=dist)
    lx = dy * dy
    dist += lx
    np.sqrt(dist, out=dist)
    # the target in the agent's frame: rotate (dx, dy) by -heading
    np.multiply(dx, c, out=lx)
    ly = dy * s
    lx += ly
    np.multiply(dy, c, out=ly)
    dx *= s
    ly -= dx
    np.arctan2(ly, lx, out=ang)
    np.putmask(ang, ang >= PI32, -PI32)  # atan2 gives +pi for (+0, x<0): use -pi
    return dist


def _clip(a: np.ndarray, lo: np.floating, hi: np.floating) -> None:
    """``np.clip(a, lo, hi, out=a)`` as two ufunc calls (``np.clip``'s Python
    wrapper costs more than both on small arrays): the bound goes first into
    ``maximum``, which returns its second operand on ties, so -0.0 clipped at 0
    stays -0.0, as with ``np.clip``; NaN stays NaN (``tests/test_speed_paths.py``
    checks the bits). The step's rule (``_world_kernels``' ``_min(_max(lo, a),
    hi)``, checked against this in ``tests/test_world_kernels.py``)."""
    np.maximum(lo, a, out=a)
    np.minimum(a, hi, out=a)
