"""Agent-steps per second of foraging_v0 with random actions, beside MAgent2.

Measures, in one process run:

* the PettingZoo dict API (``env.step(dict)``) at 1,000 and 12,800 agents;
* the batched core (``world.step(array)``) at 100,000 agents;
* MAgent2's ``battle_v4`` (C++ core, native PettingZoo parallel API) at 12,800 agents,
  if ``magent2`` is installed (a benchmark-only dependency: ``pip install magent2``).

Every timed step includes building that step's action dict from pre-drawn random
integers (``dict(zip(agents, row.tolist()))``), the same way for both worlds. Our
worlds use the default layout with ``food_per_patch=10**6`` so that patches never run
dry (an empty world would skip the nearest-food search and flatter the figures).

Targets: dict API >= 3x MAgent2's agent-steps/s at 12,800 agents; batched core
>= 5 M agent-steps/s at 100,000 agents on one core (numpy runs single-threaded here).

Agents that meet (bodies, sight, crowd senses; the neighbour grid of
``hfa_marl.envs.grid``), in the same run: ``world.step`` at 100,000 agents in a
1,000 x 1,000 arena (0.1 agents per unit area) plain, with ``sense_agents``, and
with bodies + ``sense_agents`` + ``sight_range`` (:data:`INTERACT`), and where
the all-on step's time goes (bodies, agent senses, the rest); the curve of
the all-on world from 1,000 to 1,000,000 agents at that density, with the peak
bytes per agent of a step at 1,000,000 (tracemalloc, which sees numpy's
allocations, and the resident set's high-water mark, which also sees numba's); and a
dense world (2,000 agents in 80 x 80: each body's disk covers 25% of the area it
has). Targets: all interaction on costs at most 4x the plain step and stays >= 5 M
agent-steps/s; cost close to linear in n.

Run: ``python benchmarks/env.py`` (``--quick`` for fewer steps).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from hfa_marl.envs import ForagingWorld, foraging_v0

WORLD_KW = {"food_per_patch": 10**6, "max_cycles": 10**9}
#: The interaction rows: bodies of radius 0.5 (speed 1), crowd radius 5, sight 20.
INTERACT = {
    "agent_radius": 0.5,
    "sense_agents": True,
    "sight_range": 20.0,
    "crowd_radius": 5.0,
}
DENSITY = 0.1  # agents per unit area of the interaction rows


def bench_dict(n_agents: int, steps: int, seed: int = 0) -> float:
    env = foraging_v0.parallel_env(n_agents=n_agents, **WORLD_KW)
    env.reset(seed=seed)
    draws = np.random.default_rng(seed).integers(0, 6, size=(steps + 3, n_agents))
    for k in range(3):  # warm-up
        env.step(dict(zip(env.agents, draws[k].tolist(), strict=True)))
    done = 0
    t0 = time.perf_counter()
    for k in range(3, steps + 3):
        agents = env.agents
        env.step(dict(zip(agents, draws[k].tolist(), strict=True)))
        done += len(agents)
    return done / (time.perf_counter() - t0)


def bench_world(n_agents: int, steps: int, seed: int = 0, **kw: object) -> float:
    world = ForagingWorld(n_agents=n_agents, **{**WORLD_KW, **kw})
    world.reset(seed)
    draws = np.random.default_rng(seed).integers(0, 6, size=(steps + 3, n_agents))
    for k in range(3):
        world.step(draws[k])
    t0 = time.perf_counter()
    for k in range(3, steps + 3):
        world.step(draws[k])
    return n_agents * steps / (time.perf_counter() - t0)


def step_rate(world: ForagingWorld, steps: int, seed: int = 0) -> tuple[float, float]:
    """(agent-steps/s, reset seconds) of random actions on ``world``."""
    n = world.n_agents
    t0 = time.perf_counter()
    world.reset(seed)
    reset_s = time.perf_counter() - t0
    draws = np.random.default_rng(seed).integers(0, 6, size=(steps + 2, n))
    for k in range(2):
        world.step(draws[k])
    t0 = time.perf_counter()
    for k in range(2, steps + 2):
        world.step(draws[k])
    return n * steps / (time.perf_counter() - t0), reset_s


def arena_for(n: int) -> float:
    return float(np.sqrt(n / DENSITY))


def bytes_per_agent(n: int, **kw: object) -> float:
    """Peak traced bytes of one step (state excluded: it is allocated before), per
    agent, plus the world's own arrays."""
    import tracemalloc

    tracemalloc.start()
    world = ForagingWorld(n_agents=n, **kw)
    world.reset(0)
    base = tracemalloc.get_traced_memory()[0]
    tracemalloc.reset_peak()
    act = np.random.default_rng(0).integers(0, 6, size=n)
    world.step(act)
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return peak / n, base / n


def _status(key: str) -> int:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(key + ":"):
                return int(line.split()[1]) * 1024
    raise OSError(f"no {key} in /proc/self/status")


def resident_bytes_per_agent(n: int, **kw: object) -> float | None:
    """The resident set's peak while making the world, resetting it and stepping it
    twice, above what the process held before (numba and its kernels loaded on a
    small world first), per agent, in a fresh process: this counts what numba's
    kernels allocate, which tracemalloc does not see. None without Linux's /proc."""
    import json
    import subprocess

    code = (
        "import json, sys, numpy as np\n"
        "from hfa_marl.envs import ForagingWorld\n"
        "def status(key):\n"
        "    for line in open('/proc/self/status'):\n"
        "        if line.startswith(key + ':'):\n"
        "            return int(line.split()[1]) * 1024\n"
        "kw = json.loads(sys.argv[1]); n = int(sys.argv[2])\n"
        "w = ForagingWorld(n_agents=10, **{**kw, 'arena_size': 30.0}); w.reset(0)\n"
        "w.step(np.zeros(10, dtype=np.int64))\n"
        "act = np.random.default_rng(0).integers(0, 6, size=n)\n"
        "open('/proc/self/clear_refs', 'w').write('5')\n"
        "r0 = status('VmRSS')\n"
        "w = ForagingWorld(n_agents=n, **kw); w.reset(0); w.step(act); w.step(act)\n"
        "print(status('VmHWM') - r0)\n"
    )
    try:
        out = subprocess.run([sys.executable, "-c", code, json.dumps(kw), str(n)],
                             capture_output=True, text=True, check=True).stdout
    except (OSError, subprocess.CalledProcessError):
        return None
    return int(out.split()[-1]) / n


def bench_interaction(quick: bool) -> list[tuple[str, int, float]]:
    """The rows and curve of agents that meet (printed as they come)."""
    n = 100_000
    size = arena_for(n)
    steps = 5 if quick else 20
    print(
        f"Agents that meet: {INTERACT}, speed 1; arena side sqrt(n / {DENSITY}) "
        f"({size:,.0f} at {n:,} agents)"
    )
    rows = []
    variants = [
        ("plain", {}),
        ("sense_agents", {"sense_agents": True, "crowd_radius": 5.0}),
        ("bodies + sense_agents + sight", INTERACT),
    ]
    # Interleaved: the three worlds take turns, a few steps each, over several
    # rounds, and each reports its median round, so that a burst of load on a
    # shared machine lands on all three rather than on whichever ran then.
    worlds, resets = {}, {}
    for name, kw in variants:
        w = ForagingWorld(n_agents=n, arena_size=size, **{**WORLD_KW, **kw})
        t0 = time.perf_counter()
        w.reset(0)
        resets[name] = time.perf_counter() - t0
        worlds[name] = w
    draws = np.random.default_rng(0).integers(0, 6, size=(steps + 2, n))
    for w in worlds.values():  # warm-up (and numba's first calls)
        w.step(draws[0])
        w.step(draws[1])
    per_round = max(1, steps // 5)
    times: dict[str, list[float]] = {name: [] for name in worlds}
    for r in range(5):
        for name, w in worlds.items():
            t0 = time.perf_counter()
            for k in range(per_round):
                w.step(draws[2 + (r * per_round + k) % steps])
            times[name].append((time.perf_counter() - t0) / per_round)
    rates = {}
    for name in worlds:
        rate = n / float(np.median(times[name]))
        rates[name] = rate
        rows.append((f"world.step, {name}", n, rate))
        print(
            f"  {name:32s} {n:>9,d} agents  {rate / 1e6:6.2f} M agent-steps/s  "
            f"{n / rate * 1e3:7.1f} ms/step  (reset {resets[name]:.2f} s; median "
            f"of 5 interleaved rounds of {per_round})"
        )
    print_parts(worlds["bodies + sense_agents + sight"], draws, per_round * 5)
    ratio = rates["plain"] / rates["bodies + sense_agents + sight"]
    print(
        f"  all interaction on costs {ratio:.1f}x the plain step (target <= 4x: "
        f"{'met' if ratio <= 4 else 'NOT met'}); "
        f"{rates['bodies + sense_agents + sight'] / 1e6:.2f} M agent-steps/s "
        f"(target >= 5 M: "
        f"{'met' if rates['bodies + sense_agents + sight'] >= 5e6 else 'NOT met'})"
    )
    print("  curve, all on, same density:")
    sizes = (1_000, 10_000, 100_000, 1_000_000)
    base = None
    for m in sizes:
        w = ForagingWorld(
            n_agents=m, arena_size=arena_for(m), **{**WORLD_KW, **INTERACT}
        )
        k = max(2, steps * 100_000 // m) if m < 1_000_000 else (2 if quick else 4)
        rate, reset_s = step_rate(w, min(k, 200))
        per = 1e9 / rate
        base = base or per
        rows.append(("world.step, all on (curve)", m, rate))
        print(
            f"    {m:>9,d} agents  arena {arena_for(m):7,.0f}  {rate / 1e6:6.2f} M "
            f"agent-steps/s  {per:7.0f} ns per agent-step ({per / base:4.2f}x the "
            f"1,000 figure)  reset {reset_s:.2f} s"
        )
    m = 1_000_000
    peak, state = bytes_per_agent(
        m, arena_size=arena_for(m), **{**WORLD_KW, **INTERACT}
    )
    plain_peak, plain_state = bytes_per_agent(m, arena_size=arena_for(m), **WORLD_KW)
    print(
        f"  bytes per agent at {m:,} (tracemalloc, numpy's allocations only): all on: "
        f"step peak {peak:,.0f} + held {state:,.0f}; plain: step peak "
        f"{plain_peak:,.0f} + held {plain_state:,.0f}"
    )
    res = resident_bytes_per_agent(m, arena_size=arena_for(m),
                                   **{**WORLD_KW, **INTERACT})
    res_plain = resident_bytes_per_agent(m, arena_size=arena_for(m), **WORLD_KW)
    if res is not None and res_plain is not None:
        print(
            f"  bytes per agent at {m:,} (peak resident set of a fresh process making "
            f"the world and stepping it twice, numba's allocations included): all "
            f"on {res:,.0f}; plain {res_plain:,.0f}"
        )
    print("  dense: 2,000 agents in 80 x 80 (0.31 per unit area):")
    for name, kw in variants:
        w = ForagingWorld(n_agents=2000, arena_size=80.0, **{**WORLD_KW, **kw})
        rate, _ = step_rate(w, 50 if quick else 200)
        rows.append((f"dense 80x80, {name}", 2000, rate))
        print(
            f"    {name:32s} {rate / 1e6:6.2f} M agent-steps/s  "
            f"{2000 / rate * 1e3:6.2f} ms/step"
        )
    rows += bench_jams(quick)
    print()
    return rows


def print_parts(world: ForagingWorld, draws: np.ndarray, steps: int) -> None:
    """Where an all-on step's time goes (medians over ``steps`` steps): the bodies
    (their grid and the collision kernel), the crowd senses (their grid, the
    compiled pass, the arctangents) and the rest (the plain world's own step and
    observation). Timed by wrapping the world's two methods: a few microseconds of
    timer per step."""
    parts: dict[str, list[float]] = {"bodies": [], "agent senses": []}

    def timed(name: str, f: Callable[..., Any]) -> Callable[..., Any]:
        def g(*a: Any) -> Any:
            t0 = time.perf_counter()
            out = f(*a)
            parts[name].append(time.perf_counter() - t0)
            return out

        return g

    # instance attributes shadow the two methods until deleted below
    world._resolve_bodies = timed("bodies", world._resolve_bodies)
    world._agent_columns = timed("agent senses", world._agent_columns)
    total = []
    try:
        for k in range(steps):
            t0 = time.perf_counter()
            world.step(draws[k % len(draws)])
            total.append(time.perf_counter() - t0)
    finally:
        del world._resolve_bodies, world._agent_columns  # back to the methods
    med = {k: float(np.median(v)) * 1e3 for k, v in parts.items()}
    whole = float(np.median(total)) * 1e3
    print(
        f"  of an all-on step ({whole:.1f} ms, median of {steps}): bodies "
        f"{med['bodies']:.1f} ms, agent senses {med['agent senses']:.1f} ms, the "
        f"rest {whole - med['bodies'] - med['agent senses']:.1f} ms"
    )


def bench_jams(quick: bool) -> list[tuple[str, int, float]]:
    """Crowding at its worst: 5,000 agents all within 5 units of the station, as
    points with the crowd senses, and as bodies (radius 0.5) packed on a hexagonal
    lattice around it with the crowd senses; and the default arena's 12,800 agents
    with the crowd senses (the first version sensed its nearest agent with a scipy
    k-d tree: 12.3 ms a step)."""
    out = []
    n = 5_000
    steps = 3 if quick else 10
    print("  jams (ms a step, random actions):")
    w = ForagingWorld(n_agents=n, arena_size=200.0, sense_agents=True, **WORLD_KW)
    w.reset(0)
    rng = np.random.default_rng(0)
    r = 5.0 * np.sqrt(rng.random(n))
    a = rng.uniform(-np.pi, np.pi, n)
    w.place(
        np.arange(n), position=w.station + np.stack([r * np.cos(a), r * np.sin(a)], 1)
    )
    rate = _rate_of(w, steps)
    out.append(("jam: 5,000 points within 5 of the station", n, rate))
    print(f"    5,000 points within 5 units of the station  {n / rate * 1e3:7.1f} ms")
    w = ForagingWorld(
        n_agents=n, arena_size=200.0, sense_agents=True, agent_radius=0.5, **WORLD_KW
    )
    w.reset(0)
    side = int(np.ceil(np.sqrt(n / 0.866))) + 1
    gx, gy = np.meshgrid(np.arange(side, dtype=float), np.arange(side, dtype=float))
    gx = gx + 0.5 * (gy % 2)
    lattice = np.stack([gx.ravel(), gy.ravel() * 0.866], 1) * 1.0001
    lattice -= lattice.mean(axis=0)
    lattice = lattice[np.argsort(np.hypot(*lattice.T))[:n]]
    w.place(np.arange(n), position=w.station + lattice)
    rate = _rate_of(w, steps)
    out.append(("jam: 5,000 packed bodies at the station", n, rate))
    reach = float(np.hypot(*lattice.T).max())
    print(
        f"    5,000 bodies packed within {reach:.0f} units"
        f"          {n / rate * 1e3:7.1f} ms"
    )
    w = ForagingWorld(n_agents=12_800, sense_agents=True, **WORLD_KW)
    w.reset(0)
    rate = _rate_of(w, steps)
    out.append(("default arena, sense_agents", 12_800, rate))
    print(
        f"    12,800 agents, default arena, sense_agents"
        f"   {12_800 / rate * 1e3:7.1f} ms"
    )
    return out


def _rate_of(world: ForagingWorld, steps: int) -> float:
    """agent-steps/s of random actions from the world's current state."""
    n = world.n_agents
    draws = np.random.default_rng(1).integers(0, 6, size=(steps + 2, n))
    world.step(draws[0])
    world.step(draws[1])
    t0 = time.perf_counter()
    for k in range(steps):
        world.step(draws[2 + k])
    return n * steps / (time.perf_counter() - t0)


def bench_magent(n_agents: int, steps: int, seed: int = 0) -> tuple[float, int, str]:
    """Random actions in battle_v4 with a map sized to hold ``n_agents`` agents.

    Returns (agent-steps/s, agents at the start, map size). battle places
    2 * int(0.2 * map_size)**2 agents, so 12,800 agents need map_size 400.
    """
    from magent2.environments import battle_v4

    map_size = round(5 * np.sqrt(n_agents / 2))
    env = battle_v4.parallel_env(map_size=map_size, max_cycles=10**6)
    env.reset(seed=seed)
    n0 = len(env.agents)
    n_actions = env.action_space(env.agents[0]).n
    draws = np.random.default_rng(seed).integers(0, n_actions, size=(steps + 3, n0))
    for k in range(3):
        agents = env.agents
        env.step(dict(zip(agents, draws[k, : len(agents)].tolist(), strict=True)))
    done = 0
    t0 = time.perf_counter()
    for k in range(3, steps + 3):
        agents = env.agents
        env.step(dict(zip(agents, draws[k, : len(agents)].tolist(), strict=True)))
        done += len(agents)
    elapsed = time.perf_counter() - t0
    env.close()
    return done / elapsed, n0, str(map_size)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer steps")
    args = parser.parse_args(argv)
    q = 0.25 if args.quick else 1.0
    steps = {
        "d1k": int(400 * q),
        "d12k": int(60 * q),
        "w100k": int(60 * q),
        "mag": max(int(30 * q), 5),
    }

    print(
        f"python {platform.python_version()}, numpy {np.__version__}, "
        f"{os.cpu_count()} cores, load average {os.getloadavg()[0]:.2f}"
    )
    print(f"foraging_v0 defaults + {WORLD_KW}; random actions\n")
    rows = []
    r_d1k = bench_dict(1_000, steps["d1k"])
    rows.append(("foraging_v0 dict API", 1_000, r_d1k))
    r_d12k = bench_dict(12_800, steps["d12k"])
    rows.append(("foraging_v0 dict API", 12_800, r_d12k))
    r_w100k = bench_world(100_000, steps["w100k"])
    rows.append(("foraging_v0 world.step", 100_000, r_w100k))
    r_full = bench_world(
        100_000, max(steps["w100k"] // 2, 5), n_obstacles=4, n_waypoints=2
    )
    rows.append(("  same, 4 obstacles + 2 waypoints", 100_000, r_full))
    rows.extend(bench_interaction(args.quick))
    magent = None
    if importlib.util.find_spec("magent2") is None:
        print("MAgent2 is NOT installed (pip install magent2): no comparison run.\n")
    else:
        try:
            magent, n0, map_size = bench_magent(12_800, steps["mag"])
        except (ImportError, OSError) as err:  # installed but unusable here
            magent = None
            print(f"MAgent2 is installed but could not run ({err}): no comparison.\n")
    if magent is not None:
        threads = os.environ.get("OMP_NUM_THREADS", "unset")
        rows.append(
            (
                f"MAgent2 battle_v4 (map {map_size}, OMP_NUM_THREADS={threads})",
                n0,
                magent,
            )
        )
    width = max(len(r[0]) for r in rows)
    print(f"{'what':{width}s}  {'agents':>8s}  {'agent-steps/s':>14s}")
    for what, n, rate in rows:
        print(f"{what:{width}s}  {n:>8,d}  {rate:>14,.0f}")
    print()
    ok = True
    if magent is not None:
        ratio = r_d12k / magent
        ok &= ratio >= 3
        print(
            f"dict API / MAgent2 at 12,800 agents: {ratio:.1f}x "
            f"(target >= 3x: {'met' if ratio >= 3 else 'NOT met'})"
        )
    else:
        print("dict API / MAgent2 at 12,800 agents: not measured (MAgent2 missing)")
    ratio = r_w100k / 5e6
    ok &= ratio >= 1
    print(
        f"world.step at 100,000 agents: {r_w100k / 1e6:.1f} M agent-steps/s = "
        f"{ratio:.1f}x the 5 M target ({'met' if ratio >= 1 else 'NOT met'})"
    )
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
