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

Run: ``python benchmarks/env.py`` (``--quick`` for fewer steps).
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import platform
import sys
import time

import numpy as np

from hfa_marl.envs import ForagingWorld, foraging_v0

WORLD_KW = {"food_per_patch": 10**6, "max_cycles": 10**9}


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
