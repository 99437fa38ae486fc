"""Agent-steps per second of the learned ``forage`` driving many agents, end to end.

Measures, in one process run, the shipped ``forage`` (``load_library()["forage"]``,
stochastic leaves, as in the paper's experiments) run by a :class:`hfa_marl.Group`
over the foraging world, decisions plus world:

* the PettingZoo dict API at 10,000 agents: ``actions = group.act(obs)``,
  ``obs, ... = env.step(actions)`` on ``foraging_v0.parallel_env``;
* the batched core at 1,000, 10,000 and 100,000 agents: ``group.act_array(obs)`` and
  ``ForagingWorld.step``, with the cost per agent against 1,000 agents (1.0 is
  linear growth; below 1 means fixed per-tick overheads are being amortized);
* the reference runtime (``Group(..., vectorized=False)``, one Python ``Runner`` per
  agent) on 1,000 agents, in lockstep with the vectorized one on the *same*
  observations every tick (their actions are checked equal, tick for tick);
* MAgent2's ``battle_v4`` with random actions at 12,800 agents, the outside anchor,
  with the setup of ``benchmarks/env.py`` (imported from it, unchanged).

Every figure is the median of several timed blocks after a warm-up of a few hundred
ticks (long enough for agents to spread over harvest, deposit and their go-to
children, so the per-state grouping of the vectorized runtime does its real work);
the spread of the blocks is printed beside it. A cProfile of 20 ticks at 100,000
agents shows the hot path.

Targets: vectorized >= 50x the reference per agent (decisions only, and end to end);
dict API end to end >= 2x MAgent2's random-action rate; batched core end to end
>= 3 M agent-ticks/s at 100,000 agents.

Run: ``python benchmarks/groups.py`` (``--quick`` for a smoke run).
"""

from __future__ import annotations

import argparse
import cProfile
import importlib.util
import io
import os
import pstats
import statistics
import sys
import time
from collections import Counter

import _common
import numpy as np

from hfa_marl.envs import ForagingWorld, foraging_v0
from hfa_marl.groups import Group
from hfa_marl.library import load_library

# Patches hold 10**6 units so they never run dry during a run: an empty patch drops
# out of the nearest-food search, and once the world is empty every agent sits in
# harvest/go-to steering at a sentinel; either would shrink the work per tick and
# flatter the figures. max_cycles=10**9 keeps the dict env from truncating mid-run.
WORLD_KW = {"food_per_patch": 10**6, "max_cycles": 10**9}
SEED = 0


def _state_mix(group: Group, sample: int = 2_000) -> str:
    """Share of (a sample of) agents in each active path, e.g. forage/harvest/go-to."""
    agents = group.agents[:: max(1, len(group.agents) // sample)]
    mix = Counter("/".join(group.paths(a)) for a in agents)
    return ", ".join(f"{k} {v / len(agents):.0%}" for k, v in mix.most_common())


def bench_core(hfa, n: int, warmup: int, ticks: int, n_blocks: int) -> dict:
    """Vectorized group on the batched core: per-tick seconds (median of blocks),
    split into decisions and world."""
    world = ForagingWorld(n_agents=n, **WORLD_KW)
    obs = world.reset(SEED)
    group = Group(hfa, world)
    group.reset(SEED)
    for _ in range(warmup):
        obs = world.step(group.act_array(obs))[0]
    totals, dec, env = [], 0.0, 0.0
    for _ in range(n_blocks):
        t0 = time.perf_counter()
        for _ in range(ticks):
            a = time.perf_counter()
            act = group.act_array(obs)
            b = time.perf_counter()
            obs = world.step(act)[0]
            c = time.perf_counter()
            dec += b - a
            env += c - b
        totals.append((time.perf_counter() - t0) / ticks)
    tick = statistics.median(totals)
    share = dec / (dec + env)
    return {
        "n": n, "tick": tick, "decide": tick * share, "world": tick * (1 - share),
        "spread": _common.spread(totals), "world_obj": world, "group": group,
        "obs": obs, "deposited": world.food_ledger()["deposited"],
    }


def bench_dict(hfa, n: int, warmup: int, ticks: int, n_blocks: int) -> dict:
    """Vectorized group through the PettingZoo dict API, end to end."""
    env = foraging_v0.parallel_env(n_agents=n, **WORLD_KW)
    obs, _ = env.reset(seed=SEED)
    group = Group(hfa, env)
    group.reset(SEED)
    for _ in range(warmup):
        obs, *_ = env.step(group.act(obs))
    totals, dec, stp = [], 0.0, 0.0
    for _ in range(n_blocks):
        t0 = time.perf_counter()
        for _ in range(ticks):
            a = time.perf_counter()
            actions = group.act(obs)
            b = time.perf_counter()
            obs, _rew, _term, _trunc, _info = env.step(actions)
            c = time.perf_counter()
            dec += b - a
            stp += c - b
        totals.append((time.perf_counter() - t0) / ticks)
    tick = statistics.median(totals)
    share = dec / (dec + stp)
    return {"n": len(env.agents), "tick": tick, "decide": tick * share,
            "world": tick * (1 - share), "spread": _common.spread(totals)}


def bench_reference(hfa, n: int, warmup: int, ticks: int, n_blocks: int) -> dict:
    """Reference and vectorized groups in lockstep on one world (the world is
    stepped with the vectorized actions; both see the same observations), so both
    decide on identical inputs and state mixes. End to end = decisions + the world
    step of the same ticks."""
    world = ForagingWorld(n_agents=n, **WORLD_KW)
    obs = world.reset(SEED)
    vec = Group(hfa, world)
    ref = Group(hfa, world, vectorized=False)
    vec.reset(SEED)
    ref.reset(SEED)
    mismatched = 0
    for _ in range(warmup):
        a_vec = vec.act_array(obs)
        mismatched += int((ref.act_array(obs) != a_vec).sum())
        obs = world.step(a_vec)[0]
    t_vec, t_ref, t_world = [], [], []
    for _ in range(n_blocks):
        sv = sr = sw = 0.0
        for _ in range(ticks):
            a = time.perf_counter()
            a_vec = vec.act_array(obs)
            b = time.perf_counter()
            a_ref = ref.act_array(obs)
            c = time.perf_counter()
            obs = world.step(a_vec)[0]
            d = time.perf_counter()
            sv, sr, sw = sv + b - a, sr + c - b, sw + d - c
            mismatched += int((a_ref != a_vec).sum())
        t_vec.append(sv / ticks)
        t_ref.append(sr / ticks)
        t_world.append(sw / ticks)
    return {
        "n": n, "vec": statistics.median(t_vec), "ref": statistics.median(t_ref),
        "world": statistics.median(t_world), "ref_spread": _common.spread(t_ref),
        "vec_spread": _common.spread(t_vec), "mismatched": mismatched,
        "compared": n * (warmup + ticks * n_blocks),
    }


def profile(core: dict, ticks: int = 20, top: int = 12) -> str:
    world, group, obs = core["world_obj"], core["group"], core["obs"]

    def run(obs: np.ndarray) -> None:
        for _ in range(ticks):
            obs = world.step(group.act_array(obs))[0]

    prof = cProfile.Profile()
    prof.runcall(run, obs)
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out).strip_dirs().sort_stats("tottime")
    stats.print_stats(top)
    text = out.getvalue()
    return text[text.index("   ncalls"):].rstrip() if "   ncalls" in text else text


def met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run")
    args = parser.parse_args(argv)
    q = args.quick
    warm = 40 if q else 200
    nb = 3 if q else 7

    print(_common.machine_line())
    print(f"forage from the shipped library, stochastic leaves; world: foraging_v0 "
          f"defaults + {WORLD_KW}; seed {SEED}; warm-up {warm} ticks, median of "
          f"{nb} timed blocks (block spread min/max vs median in brackets)\n")
    hfa = load_library()["forage"]

    # -- batched core, growth with n ----------------------------------------------
    core = {}
    for n, ticks in ((1_000, 60 if q else 300), (10_000, 20 if q else 100),
                     (100_000, 4 if q else 30)):
        core[n] = bench_core(hfa, n, warm if n < 100_000 else warm // 2, ticks, nb)
    base = core[1_000]["tick"] / 1_000
    print("Batched core (ForagingWorld + group.act_array), end to end:")
    print(f"{'agents':>8s} {'ms/tick':>9s} {'decide':>8s} {'world':>8s} "
          f"{'agent-ticks/s':>14s} {'cost/agent vs 1k':>17s} {'tick x per 10x n':>17s}"
          "  blocks")
    prev = None
    for n, r in core.items():
        grow = "" if prev is None else f"{r['tick'] / prev:.1f}x"
        prev = r["tick"]
        print(f"{n:>8,d} {r['tick'] * 1e3:>9.2f} {r['decide'] * 1e3:>8.2f} "
              f"{r['world'] * 1e3:>8.2f} {n / r['tick']:>14,.0f} "
              f"{r['tick'] / n / base:>16.2f}x {grow:>17s}  [{r['spread']}]")
    r100 = core[100_000]
    print("state mix at 100,000 agents after warm-up + timing (sampled): "
          f"{_state_mix(r100['group'])}")
    print(f"food deposited at 100,000 agents so far: {r100['deposited']:,d} units\n")

    # -- dict API ----------------------------------------------------------------
    d = bench_dict(hfa, 10_000, warm, 10 if q else 60, nb)
    print("PettingZoo dict API (group.act(obs) -> env.step(actions)), end to end:")
    print(f"  {d['n']:,d} agents: {d['tick'] * 1e3:.2f} ms/tick (decide "
          f"{d['decide'] * 1e3:.2f}, env.step {d['world'] * 1e3:.2f}) = "
          f"{d['n'] / d['tick']:,.0f} agent-steps/s  [{d['spread']}]\n")

    # -- reference ---------------------------------------------------------------
    ref = bench_reference(hfa, 1_000, 20 if q else warm, 3 if q else 10, nb)
    e2e_ref = ref["ref"] + ref["world"]
    print("Reference runtime (vectorized=False) vs vectorized, 1,000 agents, lockstep "
          "on the same observations:")
    print(f"  reference decisions {ref['ref'] * 1e3:.2f} ms/tick "
          f"[{ref['ref_spread']}], "
          f"vectorized {ref['vec'] * 1e3:.3f} ms/tick [{ref['vec_spread']}], world "
          f"step {ref['world'] * 1e3:.3f} ms/tick")
    print(f"  actions differing: {ref['mismatched']} of {ref['compared']:,d} "
          "agent-ticks compared\n")

    # -- MAgent2 -----------------------------------------------------------------
    magent = None
    if importlib.util.find_spec("magent2") is None:
        print("MAgent2 is NOT installed (pip install magent2): no anchor.\n")
    else:
        try:
            env_bench = _common.load_env_benchmark()
            magent, n0, map_size = env_bench.bench_magent(12_800, 10 if q else 40)
            print(f"MAgent2 battle_v4, random actions, map {map_size}, {n0:,d} agents "
                  f"(OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}): "
                  f"{magent:,.0f} agent-steps/s\n")
        except (ImportError, OSError) as err:
            print(f"MAgent2 is installed but could not run ({err}): no anchor.\n")

    # -- profile -----------------------------------------------------------------
    print("## Hot path: cProfile of 20 ticks at 100,000 agents (act_array + "
          "world.step), top 12 by tottime")
    print(profile(r100))
    print()

    # -- targets -----------------------------------------------------------------
    ok = True
    # The reference costs the same per agent at any n (one Python Runner each), so
    # its per-agent cost at 1,000 agents is set against the vectorized per-agent
    # cost at each size; the target is judged at 100,000 agents, where batching is
    # meant to pay. The 1,000-agent row is the same-n, same-observations lockstep.
    ref_dec = ref["ref"] / ref["n"]
    ref_e2e = (ref["ref"] + ref["world"]) / ref["n"]
    print("Vectorized vs reference, cost per agent (reference: 1,000 agents, "
          f"{ref_dec * 1e6:.1f} us decisions, {ref_e2e * 1e6:.1f} us end to end):")
    print(f"{'vectorized at':>15s} {'decisions only':>15s} {'end to end':>11s}")
    lock_dec = ref["ref"] / ref["vec"]
    lock_e2e = (ref["ref"] + ref["world"]) / (ref["vec"] + ref["world"])
    print(f"{'1,000 lockstep':>15s} {lock_dec:>14.0f}x {lock_e2e:>10.0f}x")
    speedup = {}
    for n, r in core.items():
        speedup[n] = (ref_dec / (r["decide"] / n), ref_e2e / (r["tick"] / n))
        print(f"{n:>15,d} {speedup[n][0]:>14.0f}x {speedup[n][1]:>10.0f}x")
    speed_dec, speed_e2e = speedup[100_000]
    ok &= speed_dec >= 50 and speed_e2e >= 50
    print()
    print("Targets:")
    print(f"  vectorized (100,000 agents) / reference (1,000), per agent, decisions "
          f"only: {speed_dec:.0f}x (>= 50x: {met(speed_dec >= 50)}); at the same "
          f"1,000 agents: {lock_dec:.0f}x")
    print(f"  vectorized (100,000 agents) / reference (1,000), per agent, end to end "
          f"(decisions + world): {speed_e2e:.0f}x (>= 50x: {met(speed_e2e >= 50)}); "
          f"at the same 1,000 agents: {lock_e2e:.0f}x")
    rate_dict = d["n"] / d["tick"]
    if magent is not None:
        ratio = rate_dict / magent
        ok &= ratio >= 2
        print(f"  dict API end to end at 10,000 agents / MAgent2 random at 12,800: "
              f"{ratio:.2f}x (>= 2x: {met(ratio >= 2)})")
    else:
        print("  dict API / MAgent2: not measured (MAgent2 missing)")
    rate_100k = 100_000 / r100["tick"]
    ok &= rate_100k >= 3e6
    print(f"  batched core end to end at 100,000 agents: {rate_100k / 1e6:.2f} M "
          f"agent-ticks/s = {rate_100k / 3e6:.2f}x the 3 M target "
          f"({met(rate_100k >= 3e6)})")
    print()

    # -- README table ------------------------------------------------------------
    print("| run (learned `forage`, decisions + world) | agents | ms/tick | "
          "agent-steps/s | cost/agent vs 1k |")
    print("|---|---:|---:|---:|---:|")
    for n, r in core.items():
        print(f"| batched core, `group.act_array` + `world.step` | {n:,d} | "
              f"{r['tick'] * 1e3:.2f} | {n / r['tick']:,.0f} | "
              f"{r['tick'] / n / base:.2f}x |")
    print(f"| PettingZoo dict API, `group.act` + `env.step` | {d['n']:,d} | "
          f"{d['tick'] * 1e3:.2f} | {rate_dict:,.0f} | |")
    print(f"| reference runtime (`vectorized=False`) + `world.step` | 1,000 | "
          f"{e2e_ref * 1e3:.2f} | {1_000 / e2e_ref:,.0f} | |")
    if magent is not None:
        print(f"| MAgent2 `battle_v4`, random actions (anchor) | {n0:,d} | "
              f"{n0 / magent * 1e3:.2f} | {magent:,.0f} | |")
    print()
    print(f"Vectorized (100,000 agents) vs reference (1,000), per agent: "
          f"{speed_dec:.0f}x on decisions, {speed_e2e:.0f}x end to end (same 1,000 "
          f"agents: {lock_dec:.0f}x, {lock_e2e:.0f}x). {_common.machine_line()}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
