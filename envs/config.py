"""The foraging world's parameters (:class:`ForagingConfig`) and its layouts
(:class:`Layout`).

Both are frozen dataclasses: values, not state. A config validates itself on
construction and raises ``ValueError`` naming the bad parameter. A layout is either
given explicitly (``ForagingConfig(layout=Layout(...))``) or drawn from the reset
seed by :func:`draw_layout`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from hfa_marl.features import is_valid_name

#: Ground target names the world reserves; a waypoint may not use them.
RESERVED_TARGETS = frozenset({"station", "nearest-food", "nearest-agent", "crowd"})

#: Largest length (arena_size, speed, radii, ranges) the float32 positions carry:
#: float32 has a 24-bit significand, so at 1e6 a coordinate resolves 0.0625, a
#: sixteenth of the default speed; beyond that moves and distances lose their meaning.
MAX_LENGTH = 1e6
#: Smallest step, relative to arena_size, a float32 position can still make: a move
#: of speed must span at least 64 float32 spacings of the largest coordinate.
MIN_STEP = 64 * 2.0**-23
#: Most food units a world may hold (patches, drawn or given): the ledger is int64 and
#: amounts are read as float64, exact only below 2**53.
MAX_FOOD = 2**53
#: Bodies may overlap by at most this fraction of ``agent_radius`` (float32 slack).
OVERLAP_SLACK = 0.01

_AGENT_KEYS = ("positions", "headings", "stored")


def _pair(value: Any, where: str) -> tuple[float, float]:
    try:
        x, y = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(
            f"{where} must be a pair (x, y) of numbers. Got {value!r}."
        ) from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise ValueError(f"{where} must be finite. Got {value!r}.")
    return (x, y)


def _triples(
    value: Any, where: str, third: str
) -> tuple[tuple[float, float, float], ...]:
    out = []
    for k, item in enumerate(value):
        try:
            x, y, z = (float(v) for v in item)
        except (TypeError, ValueError):
            raise ValueError(
                f"{where}[{k}] must be a triple (x, y, {third}) of numbers. "
                f"Got {item!r}."
            ) from None
        if not all(math.isfinite(v) for v in (x, y, z)):
            raise ValueError(f"{where}[{k}] must be finite. Got {item!r}.")
        out.append((x, y, z))
    return tuple(out)


@dataclass(frozen=True)
class Layout:
    """Where things are: the station, the food patches, obstacles, waypoints, agents.

    ``station``: the station's centre ``(x, y)``.
    ``patches``: ``((x, y, amount), ...)``: centre and food units (an int >= 0) of each
    patch; every patch has the config's ``patch_radius``.
    ``obstacles``: ``((x, y, radius), ...)``.
    ``waypoints``: ``{"waypoint-1": (x, y), ...}``, in column order.
    ``agents``: ``None`` (random free positions, random headings, nothing stored) or a
    mapping with any of ``positions`` (n, 2), ``headings`` (n,) and ``stored`` (n,).

    Inputs are normalized to tuples (mappings are copied into fresh dicts), so a
    layout compares by value and hashes; treat it as read-only.
    """

    station: tuple[float, float]
    patches: tuple[tuple[float, float, float], ...] = ()
    obstacles: tuple[tuple[float, float, float], ...] = ()
    waypoints: Mapping[str, tuple[float, float]] = field(default_factory=dict)
    agents: Mapping[str, tuple] | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        put(self, "station", _pair(self.station, "Layout.station"))
        patches = _triples(self.patches, "Layout.patches", "amount")
        for k, (_, _, amount) in enumerate(patches):
            if amount < 0 or amount != int(amount):
                raise ValueError(
                    f"Layout.patches[{k}] amount must be an int >= 0. Got {amount!r}."
                )
        put(self, "patches", tuple((x, y, int(a)) for x, y, a in patches))
        obstacles = _triples(self.obstacles, "Layout.obstacles", "radius")
        for k, (_, _, r) in enumerate(obstacles):
            if r <= 0:
                raise ValueError(
                    f"Layout.obstacles[{k}] radius must be > 0. Got {r!r}."
                )
        put(self, "obstacles", obstacles)
        if not isinstance(self.waypoints, Mapping):
            raise ValueError(
                "Layout.waypoints must be a mapping name -> (x, y). "
                f"Got {self.waypoints!r}."
            )
        wps = {}
        for name, xy in self.waypoints.items():
            if not is_valid_name(name) or name in RESERVED_TARGETS:
                raise ValueError(
                    f"Layout.waypoints: bad waypoint name {name!r}: it must match "
                    "[A-Za-z_][A-Za-z0-9_-]* and not be one of "
                    f"{sorted(RESERVED_TARGETS)}."
                )
            wps[name] = _pair(xy, f"Layout.waypoints[{name!r}]")
        put(self, "waypoints", wps)
        if self.agents is not None:
            put(self, "agents", _normalize_agents(self.agents))

    def __hash__(self) -> int:
        agents = None if self.agents is None else tuple(self.agents.items())
        return hash(
            (
                self.station,
                self.patches,
                self.obstacles,
                tuple(self.waypoints.items()),
                agents,
            )
        )

    @property
    def n_agents(self) -> int | None:
        """How many agents the layout places, or ``None`` if it places none."""
        if not self.agents:
            return None
        return len(next(iter(self.agents.values())))


def _normalize_agents(agents: Any) -> dict[str, tuple]:
    if not isinstance(agents, Mapping):
        raise ValueError(
            "Layout.agents must be None or a mapping with keys "
            f"{list(_AGENT_KEYS)}. Got {type(agents).__name__}."
        )
    unknown = set(agents) - set(_AGENT_KEYS)
    if unknown:
        raise ValueError(
            f"Layout.agents has unknown keys {sorted(unknown)}; "
            f"known: {list(_AGENT_KEYS)}."
        )
    out: dict[str, tuple] = {}
    n = None
    for key in _AGENT_KEYS:
        if agents.get(key) is None:
            continue
        arr = np.asarray(agents[key], dtype=np.float64)
        want = (2,) if key == "positions" else ()
        if arr.ndim != 1 + len(want) or arr.shape[1:] != want:
            shape = "(n, 2)" if want else "(n,)"
            raise ValueError(
                f"Layout.agents[{key!r}] must have shape {shape}. "
                f"Got shape {arr.shape}."
            )
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"Layout.agents[{key!r}] must be finite.")
        if n is not None and len(arr) != n:
            raise ValueError(
                f"Layout.agents entries must have the same length. Got {len(arr)} for "
                f"{key!r} and {n} before."
            )
        n = len(arr)
        if key == "stored":
            if np.any(arr < 0) or np.any(arr != np.round(arr)):
                raise ValueError("Layout.agents['stored'] must hold ints >= 0.")
            out[key] = tuple(int(v) for v in arr)
        elif key == "positions":
            out[key] = tuple((float(a), float(b)) for a, b in arr)
        else:
            out[key] = tuple(float(v) for v in arr)
    return out


def _check_int(name: str, value: Any, low: int) -> int:
    if (
        isinstance(value, bool)
        or not isinstance(value, int | np.integer)
        or value < low
    ):
        raise ValueError(
            f"The {name!r} parameter of foraging_v0 must be an int >= {low}. "
            f"Got {value!r} instead."
        )
    return int(value)


def _check_float(
    name: str, value: Any, low: float, *, strict: bool = True, high: float | None = None
) -> float:
    ok = isinstance(value, int | float | np.integer | np.floating) and not isinstance(
        value, bool
    )
    if ok:
        value = float(value)
        ok = math.isfinite(value) and (value > low if strict else value >= low)
        ok = ok and (high is None or value <= high)
    if not ok:
        rel = ">" if strict else ">="
        rng = f"a finite number {rel} {low:g}" + (f" and <= {high:g}" if high else "")
        raise ValueError(
            f"The {name!r} parameter of foraging_v0 must be {rng}. "
            f"Got {value!r} instead."
        )
    return value


@dataclass(frozen=True)
class ForagingConfig:
    """Every parameter of the foraging world, validated on construction.

    With an explicit ``layout``, ``n_food_patches``, ``food_per_patch``,
    ``n_obstacles`` and ``n_waypoints`` are not used: the layout says what is where.
    """

    n_agents: int = 10
    arena_size: float = 100.0
    n_food_patches: int = 6
    food_per_patch: int = 20
    patch_radius: float = 4.0
    station_radius: float = 5.0
    capacity: int = 5
    speed: float = 1.0
    turn_rate: float = math.pi / 8
    n_obstacles: int = 0
    obstacle_radius: float = 5.0
    n_waypoints: int = 0
    sensor_range: float = 20.0
    sense_agents: bool = False
    regrowth: float = 0.0
    max_cycles: int = 1000
    agent_radius: float = 0.0
    sight_range: float = math.inf
    crowd_radius: float = 5.0
    layout: Layout | None = None

    def __post_init__(self) -> None:
        put = object.__setattr__
        for name in ("n_agents", "capacity", "max_cycles"):
            put(self, name, _check_int(name, getattr(self, name), 1))
        for name in ("n_food_patches", "food_per_patch", "n_obstacles", "n_waypoints"):
            put(self, name, _check_int(name, getattr(self, name), 0))
        for name in (
            "arena_size",
            "patch_radius",
            "station_radius",
            "speed",
            "obstacle_radius",
            "sensor_range",
        ):
            put(self, name, _check_float(name, getattr(self, name), 0.0))
        put(
            self,
            "turn_rate",
            _check_float("turn_rate", self.turn_rate, 0.0, high=math.pi),
        )
        put(
            self,
            "regrowth",
            _check_float("regrowth", self.regrowth, 0.0, strict=False, high=MAX_FOOD),
        )
        put(
            self,
            "agent_radius",
            _check_float("agent_radius", self.agent_radius, 0.0, strict=False),
        )
        put(self, "crowd_radius", _check_float("crowd_radius", self.crowd_radius, 0.0))
        if self.sight_range == math.inf:
            put(self, "sight_range", math.inf)
        else:
            put(self, "sight_range", _check_float("sight_range", self.sight_range, 0.0))
        if not isinstance(self.sense_agents, bool | np.bool_):
            raise ValueError(
                "The 'sense_agents' parameter of foraging_v0 must be a bool. "
                f"Got {self.sense_agents!r} instead."
            )
        put(self, "sense_agents", bool(self.sense_agents))
        half = self.arena_size / 2
        for name in ("station_radius", "patch_radius", "obstacle_radius"):
            if getattr(self, name) > half:
                raise ValueError(
                    f"The {name!r} parameter of foraging_v0 must be <= arena_size / 2 "
                    f"= {half:g}. Got {getattr(self, name)!r} instead."
                )
        if self.layout is not None:
            layout = self.layout
            if isinstance(layout, Mapping):
                layout = Layout(**layout)
            if not isinstance(layout, Layout):
                raise ValueError(
                    "The 'layout' parameter of foraging_v0 must be a Layout, a mapping "
                    f"of its fields, or None. Got {type(layout).__name__} instead."
                )
            put(self, "layout", layout)
        self._check_limits()
        if self.layout is not None:
            self._check_layout(self.layout)

    def _check_limits(self) -> None:
        """Values that validate but would corrupt a run: lengths beyond float32,
        food beyond the exact ledger, more agents than the memory holds."""
        for name in (
            "arena_size",
            "speed",
            "sensor_range",
            "agent_radius",
            "crowd_radius",
            "sight_range",
        ):
            v = getattr(self, name)
            if math.isfinite(v) and v > MAX_LENGTH:
                raise ValueError(
                    f"The {name!r} parameter of foraging_v0 must be <= {MAX_LENGTH:g}: "
                    "positions are float32 (24-bit significand), which at 1e6 resolve "
                    f"only 0.0625. Got {v!r} instead."
                )
        step = MIN_STEP * self.arena_size
        if self.speed < step:
            raise ValueError(
                f"The 'speed' parameter of foraging_v0 must be >= {step:.3g} "
                f"(64 float32 spacings of arena_size={self.arena_size:g}): a smaller "
                f"move is lost to float32 rounding. Got {self.speed!r} instead."
            )
        if self.agent_radius > self.arena_size / 4:
            raise ValueError(
                "The 'agent_radius' parameter of foraging_v0 must be <= arena_size / 4 "
                f"= {self.arena_size / 4:g}. Got {self.agent_radius!r} instead."
            )
        food = self.food_per_patch * self.n_food_patches
        if self.layout is None and food >= MAX_FOOD:
            raise ValueError(
                "The 'food_per_patch' parameter of foraging_v0 times n_food_patches "
                f"must stay below 2**53 = {MAX_FOOD:,} (the exact range of the food "
                f"ledger). Got {self.food_per_patch} x {self.n_food_patches} = "
                f"{food:,}."
            )
        need = self.n_agents * estimate_bytes_per_agent(self)
        have = physical_memory()
        if have and need > have:
            raise ValueError(
                f"The 'n_agents' parameter of foraging_v0 is too large for this "
                f"machine: {self.n_agents:,} agents need about {need / 2**30:,.1f} GiB "
                f"({estimate_bytes_per_agent(self):,} bytes an agent while stepping) "
                f"and it has {have / 2**30:,.1f} GiB of physical memory."
            )

    def _check_layout(self, layout: Layout) -> None:
        size = self.arena_size

        def inside(xy: tuple[float, ...]) -> bool:
            return 0.0 <= xy[0] <= size and 0.0 <= xy[1] <= size

        where = "The 'layout' parameter of foraging_v0"
        if not inside(layout.station):
            raise ValueError(f"{where}: station {layout.station} is outside the arena.")
        pr = self.patch_radius
        total = sum(p[2] for p in layout.patches)
        if total >= MAX_FOOD:
            raise ValueError(
                f"{where}: its patches hold {total:,} food units; the food ledger is "
                f"exact only below 2**53 = {MAX_FOOD:,}."
            )
        for k, p in enumerate(layout.patches):
            if not (pr <= p[0] <= size - pr and pr <= p[1] <= size - pr):
                raise ValueError(
                    f"{where}: patches[{k}] {p[:2]} (patch_radius={pr:g}) is not "
                    f"wholly inside the arena [0, {size:g}]^2."
                )
        eps = 1e-9 * size
        sx, sy = layout.station
        sr = self.station_radius
        for k, (x, y, _) in enumerate(layout.patches):
            if math.hypot(x - sx, y - sy) < sr + pr - eps:
                raise ValueError(f"{where}: patches[{k}] overlaps the station.")
            for k2, (x2, y2, _) in enumerate(layout.patches[:k]):
                if math.hypot(x - x2, y - y2) < 2 * pr - eps:
                    raise ValueError(
                        f"{where}: patches[{k}] overlaps patches[{k2}] "
                        f"(patch_radius={pr:g})."
                    )
        for k, (ox, oy, r) in enumerate(layout.obstacles):
            if math.hypot(ox - sx, oy - sy) < sr + r - eps:
                raise ValueError(f"{where}: obstacles[{k}] overlaps the station.")
            for k2, (x, y, _) in enumerate(layout.patches):
                if math.hypot(ox - x, oy - y) < pr + r - eps:
                    raise ValueError(f"{where}: obstacles[{k}] overlaps patches[{k2}].")
            for name, (wx, wy) in layout.waypoints.items():
                if math.hypot(ox - wx, oy - wy) < r:
                    raise ValueError(
                        f"{where}: waypoint {name!r} is inside obstacles[{k}]."
                    )
        for k, o in enumerate(layout.obstacles):
            if not inside(o):
                raise ValueError(
                    f"{where}: obstacles[{k}] {o[:2]} is outside the arena."
                )
        for name, xy in layout.waypoints.items():
            if not inside(xy):
                raise ValueError(
                    f"{where}: waypoint {name!r} {xy} is outside the arena."
                )
        if layout.agents:
            n = layout.n_agents
            if n != self.n_agents:
                raise ValueError(
                    f"{where}: it places {n} agents but n_agents={self.n_agents}."
                )
            stored = layout.agents.get("stored", ())
            if any(s > self.capacity for s in stored):
                raise ValueError(
                    f"{where}: agents['stored'] exceeds capacity={self.capacity}."
                )
            pos = layout.agents.get("positions")
            if pos is not None:
                pos_a = np.asarray(pos)
                if np.any(pos_a < 0) or np.any(pos_a > size):
                    raise ValueError(f"{where}: agents['positions'] leave the arena.")
                for k, (ox, oy, r) in enumerate(layout.obstacles):
                    bad = np.flatnonzero(
                        np.hypot(pos_a[:, 0] - ox, pos_a[:, 1] - oy) < r
                    )
                    if bad.size:
                        raise ValueError(
                            f"{where}: agent_{bad[0]} starts inside obstacles[{k}]."
                        )
                if self.agent_radius > 0:
                    from hfa_marl.envs.grid import overlapping_pair

                    pair = overlapping_pair(
                        pos_a.astype(np.float32),
                        size,
                        min_distance(self.agent_radius),
                    )
                    if pair is not None:
                        i, j = pair
                        raise ValueError(
                            f"{where}: agent_{i} and agent_{j} overlap (their centres "
                            f"are closer than 2 * agent_radius = "
                            f"{2 * self.agent_radius:g})."
                        )

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))

    @classmethod
    def from_kwargs(cls, **kwargs: Any) -> ForagingConfig:
        """Build a config, naming unknown parameters and the known ones."""
        known = cls.parameter_names()
        unknown = sorted(set(kwargs) - set(known))
        if unknown:
            raise TypeError(
                f"foraging_v0 got unknown parameters {unknown}; known: {list(known)}"
            )
        return cls(**kwargs)


def min_distance(agent_radius: float) -> float:
    """Closest two bodies' centres may be after a step: 2 * agent_radius less the
    float32 slack (:data:`OVERLAP_SLACK` of the radius)."""
    return 2.0 * agent_radius - OVERLAP_SLACK * agent_radius


def estimate_bytes_per_agent(config: ForagingConfig) -> int:
    """Peak bytes an agent costs while the world steps, a deliberate overestimate:
    the observation buffer (float32 columns, returned and one in flight), about 40
    float32/int temporaries of the step and sensors, and the neighbour grid and
    chunked candidate pairs when agents interact. ``benchmarks/env.py`` measured
    (tracemalloc, 1,000,000 agents) 185 bytes plain (this says 264) and 664 with
    bodies, sense_agents and sight (this says 704)."""
    n_lay = len(config.layout.waypoints) if config.layout is not None else None
    waypoints = config.n_waypoints if n_lay is None else n_lay
    d = 12 + 2 * waypoints + 5 * config.sense_agents + 1
    est = 2 * 4 * d + 40 * 4
    if config.sense_agents or config.agent_radius > 0:
        est += 400  # grid, candidate pairs (chunked) and per-agent sums
    return est


def physical_memory() -> int:
    """Bytes of physical memory, or 0 when the system does not say."""
    try:
        return os.sysconf("SC_PHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):  # pragma: no cover - not POSIX
        return 0


def draw_layout(config: ForagingConfig, rng: np.random.Generator) -> Layout:
    """Draw a layout from ``rng``: station, patches and obstacles do not overlap each
    other or the station, and lie wholly inside the arena; obstacles keep a gap of
    ``2 * speed`` from everything so agents can pass; waypoints lie outside obstacles.
    Agents are not part of the drawn layout (the world places them).

    Raises ``ValueError`` naming the parameters when the objects do not fit.
    """
    size = config.arena_size
    placed: list[tuple[float, float, float]] = []  # (x, y, radius) of solid things

    def draw(radius: float, gap: float, what: str) -> tuple[float, float]:
        for _ in range(64):
            cand = rng.uniform(radius, size - radius, size=(64, 2))
            ok = np.ones(len(cand), dtype=bool)
            for x, y, r in placed:
                ok &= np.hypot(cand[:, 0] - x, cand[:, 1] - y) >= r + radius + gap
            hit = np.flatnonzero(ok)
            if hit.size:
                x, y = cand[hit[0]]
                return float(x), float(y)
        raise ValueError(
            f"Cannot fit {what} into the arena: lower n_food_patches, patch_radius, "
            f"n_obstacles, obstacle_radius or station_radius, or raise arena_size "
            f"(n_food_patches={config.n_food_patches}, "
            f"patch_radius={config.patch_radius}, n_obstacles={config.n_obstacles}, "
            f"obstacle_radius={config.obstacle_radius}, "
            f"station_radius={config.station_radius}, arena_size={config.arena_size})."
        )

    station = draw(config.station_radius, 0.0, "the station")
    placed.append((*station, config.station_radius))
    patches = []
    for k in range(config.n_food_patches):
        x, y = draw(config.patch_radius, 0.0, f"food patch {k + 1}")
        placed.append((x, y, config.patch_radius))
        patches.append((x, y, config.food_per_patch))
    obstacles = []
    for k in range(config.n_obstacles):
        x, y = draw(config.obstacle_radius, 2 * config.speed, f"obstacle {k + 1}")
        placed.append((x, y, config.obstacle_radius))
        obstacles.append((x, y, config.obstacle_radius))
    waypoints = {}
    margin = 0.05 * size
    for k in range(config.n_waypoints):
        for _ in range(1000):
            x, y = rng.uniform(margin, size - margin, size=2)
            if all(math.hypot(x - ox, y - oy) >= r for ox, oy, r in obstacles):
                break
        else:  # pragma: no cover - obstacles cannot cover the whole arena
            raise ValueError("Cannot place waypoints outside the obstacles.")
        waypoints[f"waypoint-{k + 1}"] = (float(x), float(y))
    return Layout(
        station=station,
        patches=tuple(patches),
        obstacles=tuple(obstacles),
        waypoints=waypoints,
    )
