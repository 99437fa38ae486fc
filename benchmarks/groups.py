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
  set up as ``benchmarks/env.py`` does (map 400, ``max_cycles=10**6``, random actions
  pre-drawn, the action dict built inside the timed step).

The machine is shared, and its speed drifts over a run by more than any block-to-block
noise, so the benchmarks are *interleaved*: each is set up and warmed up first (a
few hundred ticks, long enough for agents to spread over harvest, deposit and their
go-to children, so the per-state grouping of the vectorized runtime does its real
work; half as many at 100,000 agents), then the timed blocks run round-robin, one
block of each in turn. Ratios between benchmarks are so measured under the same
load; every figure is the median of its blocks, with their spread beside it. A fixed
numpy and Python workload is timed at the start and the end as a yardstick of the
machine's speed at the time. A cProfile of 20 ticks at 100,000 agents shows the hot
path.

Also: decisions per second through dicts (``group.act`` at 10,000 and 100,000
agents), through arrays and through the reference runtime; the batched world alone
with random actions at 100,000 agents, beside the learned forage end to end; and
curves of agent-steps/s against agent count for each path (1 to 1,000,000 agents,
the slow paths to 10,000), written offscreen to ``docs/speed.png``.

Targets: vectorized >= 50x the reference per agent (decisions only, and end to end);
decisions through dicts >= 100x the reference per agent; end to end at 100,000 agents
>= 1/3 of the world alone; dict API end to end >= 2x MAgent2's random-action
rate; batched core end to end >= 3 M agent-ticks/s at 100,000 agents.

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
from hfa_marl.model import HFA

# Patches hold 10**6 units so they never run dry during a run: an empty patch drops
# out of the nearest-food search, and once the world is empty every agent sits in
# harvest/go-to steering at a sentinel; either would shrink the work per tick and
# flatter the figures. max_cycles=10**9 keeps the dict env from truncating mid-run.
WORLD_KW = {"food_per_patch": 10**6, "max_cycles": 10**9}
SEED = 0


def _state_mix(group: Group, sample: int = 2_000) -> str:
    """Share of (a sample of) agents in each active path, root first."""
    agents = group.agents[:: max(1, len(group.agents) // sample)]
    mix = Counter("/".join(group.paths(a)) for a in agents)
    return ", ".join(f"{k} {v / len(agents):.0%}" for k, v in mix.most_common())


class Core:
    """A vectorized group on the batched core; a block times ``ticks`` ticks,
    split into decisions and world."""

    def __init__(self, hfa: HFA, n: int, warmup: int, ticks: int):
        self.n, self.ticks = n, ticks
        self.world = ForagingWorld(n_agents=n, **WORLD_KW)
        self.obs = self.world.reset(SEED)
        self.group = Group(hfa, self.world)
        self.group.reset(SEED)
        for _ in range(warmup):
            self.obs = self.world.step(self.group.act_array(self.obs))[0]
        self.total: list[float] = []
        self.decide: list[float] = []
        self.step: list[float] = []

    def block(self) -> None:
        group, world, obs = self.group, self.world, self.obs
        dec = stp = 0.0
        t0 = time.perf_counter()
        for _ in range(self.ticks):
            a = time.perf_counter()
            act = group.act_array(obs)
            b = time.perf_counter()
            obs = world.step(act)[0]
            c = time.perf_counter()
            dec += b - a
            stp += c - b
        self.total.append((time.perf_counter() - t0) / self.ticks)
        self.decide.append(dec / self.ticks)
        self.step.append(stp / self.ticks)
        self.obs = obs

    @property
    def tick(self) -> float:
        return statistics.median(self.total)


class WorldAlone:
    """The batched world with random actions (pre-drawn), no decisions: the speed
    the learned forage end to end is set against."""

    def __init__(self, n: int, warmup: int, ticks: int):
        self.n, self.ticks = n, ticks
        self.world = ForagingWorld(n_agents=n, **WORLD_KW)
        self.world.reset(SEED)
        self.draws = np.random.default_rng(SEED).integers(0, 6, size=(8, n))
        for k in range(warmup):
            self.world.step(self.draws[k % 8])
        self.total: list[float] = []

    def block(self) -> None:
        world, draws = self.world, self.draws
        t0 = time.perf_counter()
        for k in range(self.ticks):
            world.step(draws[k % 8])
        self.total.append((time.perf_counter() - t0) / self.ticks)

    @property
    def tick(self) -> float:
        return statistics.median(self.total)


class DictAPI(Core):
    """The same through the PettingZoo dict API, end to end."""

    def __init__(self, hfa: HFA, n: int, warmup: int, ticks: int):
        self.n, self.ticks = n, ticks
        self.env = foraging_v0.parallel_env(n_agents=n, **WORLD_KW)
        self.obs, _ = self.env.reset(seed=SEED)
        self.group = Group(hfa, self.env)
        self.group.reset(SEED)
        for _ in range(warmup):
            self.obs = self.env.step(self.group.act(self.obs))[0]
        self.total, self.decide, self.step = [], [], []

    def block(self) -> None:
        group, env, obs = self.group, self.env, self.obs
        dec = stp = 0.0
        t0 = time.perf_counter()
        for _ in range(self.ticks):
            a = time.perf_counter()
            actions = group.act(obs)
            b = time.perf_counter()
            obs, _rew, _term, _trunc, _info = env.step(actions)
            c = time.perf_counter()
            dec += b - a
            stp += c - b
        self.total.append((time.perf_counter() - t0) / self.ticks)
        self.decide.append(dec / self.ticks)
        self.step.append(stp / self.ticks)
        self.obs = obs


class Lockstep:
    """Reference and vectorized groups on one world, stepped with the vectorized
    actions: both decide on identical observations and state mixes every tick.
    End to end = decisions + the world step of the same ticks."""

    def __init__(self, hfa: HFA, n: int, warmup: int, ticks: int):
        self.n, self.ticks = n, ticks
        self.world = ForagingWorld(n_agents=n, **WORLD_KW)
        self.obs = self.world.reset(SEED)
        self.vec = Group(hfa, self.world)
        self.ref = Group(hfa, self.world, vectorized=False)
        self.vec.reset(SEED)
        self.ref.reset(SEED)
        self.mismatched = 0
        self.compared = 0
        for _ in range(warmup):
            self._tick()
        self.t_vec: list[float] = []
        self.t_ref: list[float] = []
        self.t_world: list[float] = []

    def _tick(self) -> tuple[float, float, float]:
        a = time.perf_counter()
        a_vec = self.vec.act_array(self.obs)
        b = time.perf_counter()
        a_ref = self.ref.act_array(self.obs)
        c = time.perf_counter()
        self.obs = self.world.step(a_vec)[0]
        d = time.perf_counter()
        self.mismatched += int((a_ref != a_vec).sum())
        self.compared += self.n
        return b - a, c - b, d - c

    def block(self) -> None:
        sv = sr = sw = 0.0
        for _ in range(self.ticks):
            v, r, w = self._tick()
            sv, sr, sw = sv + v, sr + r, sw + w
        self.t_vec.append(sv / self.ticks)
        self.t_ref.append(sr / self.ticks)
        self.t_world.append(sw / self.ticks)


class MAgent:
    """battle_v4 with random actions, as in ``benchmarks/env.py``'s bench_magent."""

    def __init__(self, n_agents: int, ticks: int, n_blocks: int, seed: int = SEED):
        from magent2.environments import battle_v4

        self.map_size = round(5 * np.sqrt(n_agents / 2))
        self.env = battle_v4.parallel_env(map_size=self.map_size, max_cycles=10**6)
        self.env.reset(seed=seed)
        self.n0 = len(self.env.agents)
        n_actions = self.env.action_space(self.env.agents[0]).n
        self.draws = np.random.default_rng(seed).integers(
            0, n_actions, size=(ticks * n_blocks + 3, self.n0))
        self.k, self.ticks = 0, ticks
        for _ in range(3):  # warm-up, as benchmarks/env.py
            self._step()
        self.rates: list[float] = []

    def _step(self) -> int:
        agents = self.env.agents
        row = self.draws[self.k, : len(agents)].tolist()
        self.env.step(dict(zip(agents, row, strict=True)))
        self.k += 1
        return len(agents)

    def block(self) -> None:
        done = 0
        t0 = time.perf_counter()
        for _ in range(self.ticks):
            done += self._step()
        self.rates.append(done / (time.perf_counter() - t0))

    @property
    def rate(self) -> float:
        return statistics.median(self.rates)


def profile(core: Core, ticks: int = 20, top: int = 12) -> str:
    world, group = core.world, core.group

    def run(obs: np.ndarray) -> None:
        for _ in range(ticks):
            obs = world.step(group.act_array(obs))[0]

    prof = cProfile.Profile()
    prof.runcall(run, core.obs)
    out = io.StringIO()
    stats = pstats.Stats(prof, stream=out).strip_dirs().sort_stats("tottime")
    stats.print_stats(top)
    text = out.getvalue()
    return text[text.index("   ncalls"):].rstrip() if "   ncalls" in text else text


def yardstick() -> str:
    """A fixed workload: numpy (sin of 10**6 float32, 20 times) and pure Python
    (a 10**6-step loop), in ms, best of 3."""
    x = np.linspace(0, 1, 10**6, dtype=np.float32)
    best_np = best_py = float("inf")
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(20):
            np.sin(x)
        t1 = time.perf_counter()
        s = 0
        for i in range(10**6):
            s += i
        t2 = time.perf_counter()
        best_np, best_py = min(best_np, t1 - t0), min(best_py, t2 - t1)
    return f"yardstick: numpy {best_np * 1e3:.0f} ms, python {best_py * 1e3:.0f} ms"


def _rate(n: int, tick, budget: float, max_ticks: int, warmup: int = 3) -> float:
    """Agent-steps/s of ``tick()`` for ``n`` agents: ticks until ``budget`` seconds
    (at least 2, at most ``max_ticks``) after ``warmup``."""
    for _ in range(warmup):
        tick()
    done, t0 = 0, time.perf_counter()
    while True:
        tick()
        done += 1
        el = time.perf_counter() - t0
        if (el >= budget and done >= 2) or done >= max_ticks:
            return n * done / el


def curves(hfa: HFA, quick: bool, out: str | None) -> dict[str, dict[int, float]]:
    """Agent-steps/s against agent count for each path; a log-log PNG at ``out``."""
    sizes = [1, 10, 100, 1_000, 10_000, 100_000, 1_000_000]
    slow_max = 1_000 if quick else 10_000
    budget = 0.1 if quick else 0.3
    res: dict[str, dict[int, float]] = {}

    def world_alone(n: int) -> float:
        w = ForagingWorld(n_agents=n, **WORLD_KW)
        w.reset(SEED)
        draws = np.random.default_rng(SEED).integers(0, 6, size=(8, n))
        k = [0]

        def tick() -> None:
            w.step(draws[k[0] % 8])
            k[0] += 1
        return _rate(n, tick, budget, 2000)

    def arrays(n: int) -> float:
        w = ForagingWorld(n_agents=n, **WORLD_KW)
        g = Group(hfa, w)
        g.reset(SEED)
        obs = [w.reset(SEED)]

        def tick() -> None:
            obs[0] = w.step(g.act_array(obs[0]))[0]
        return _rate(n, tick, budget, 2000, warmup=20 if n <= 100_000 else 3)

    def dicts(n: int) -> float:
        env = foraging_v0.parallel_env(n_agents=n, **WORLD_KW)
        g = Group(hfa, env)
        g.reset(SEED)
        obs = [env.reset(seed=SEED)[0]]

        def tick() -> None:
            obs[0] = env.step(g.act(obs[0]))[0]
        return _rate(n, tick, budget, 2000, warmup=20 if n <= 10_000 else 3)

    def reference(n: int) -> float:
        w = ForagingWorld(n_agents=n, **WORLD_KW)
        g = Group(hfa, w, vectorized=False)
        g.reset(SEED)
        obs = [w.reset(SEED)]

        def tick() -> None:
            obs[0] = w.step(g.act_array(obs[0]))[0]
        return _rate(n, tick, budget, 2000, warmup=3)

    paths = {
        "world alone, random actions": (world_alone, sizes),
        "forage, arrays (act_array + world.step)": (arrays, sizes),
        "forage, dicts (group.act + env.step)": (dicts, sizes[:-1]),
        "forage, reference runtime + world.step": (
            reference, [s for s in sizes if s <= slow_max]),
    }
    if importlib.util.find_spec("mesa") is not None:
        spec = importlib.util.spec_from_file_location(
            "_bench_small", _common.HERE / "small.py")
        assert spec is not None and spec.loader is not None
        small = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(small)

        def mesa(n: int) -> float:
            env = foraging_v0.parallel_env(n_agents=n, **WORLD_KW)
            env.reset(seed=SEED)
            model = small.mesa_model(env.world.layout, env.world.config)
            return _rate(n, model.step, budget, 2000)

        paths["Mesa, hand-coded foragers"] = (
            mesa, [s for s in sizes if s <= slow_max])
    for name, (fn, ns) in paths.items():
        res[name] = {n: fn(n) for n in ns}
    print("Agent-steps/s against agent count (each point timed on its own, "
          f"~{budget:g} s):")
    print(f"{'path':<42s}" + "".join(f"{n:>12,d}" for n in sizes))
    for name, pts in res.items():
        print(f"{name:<42s}" + "".join(
            f"{pts[n]:>12,.0f}" if n in pts else f"{'':>12s}" for n in sizes))
    if out:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        for name, pts in res.items():
            ax.plot(list(pts), list(pts.values()), marker="o", label=name)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("agents")
        ax.set_ylabel("agent-steps per second")
        ax.set_title("Speed at every scale (learned forage; foraging_v0 defaults)")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        os.makedirs(os.path.dirname(out) or ".", exist_ok=True)
        fig.savefig(out, dpi=110)
        plt.close(fig)
        print(f"curves written to {out}")
    return res


def met(ok: bool) -> str:
    return "met" if ok else "NOT met"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run")
    parser.add_argument("--curves", default=str(_common.HERE.parent / "docs" /
                                                "speed.png"),
                        help="PNG of agent-steps/s against agent count "
                             "(default docs/speed.png; '' to skip the curves)")
    args = parser.parse_args(argv)
    q = args.quick
    warm = 40 if q else 200
    nb = 3 if q else 7

    print(_common.machine_line())
    print(yardstick())
    print(f"forage from the shipped library, stochastic leaves; world: foraging_v0 "
          f"defaults + {WORLD_KW}; seed {SEED}; warm-up {warm} ticks ({warm // 2} at "
          f"100,000 agents); {nb} timed "
          "blocks of each benchmark, interleaved round-robin; figures are medians "
          "(block spread, min/max vs median, in brackets)\n")
    hfa = load_library()["forage"]

    # -- set up and warm up everything, then time in turns ---------------------------
    core = {
        1_000: Core(hfa, 1_000, warm, 60 if q else 200),
        10_000: Core(hfa, 10_000, warm, 10 if q else 40),
        100_000: Core(hfa, 100_000, warm // 2, 3 if q else 12),
    }
    d = DictAPI(hfa, 10_000, warm, 5 if q else 25)
    d100 = DictAPI(hfa, 100_000, warm // 2, 2 if q else 6)
    lock = Lockstep(hfa, 1_000, 20 if q else warm, 3 if q else 15)
    alone = WorldAlone(100_000, 5, 3 if q else 12)
    benches: list = [*core.values(), d, d100, lock, alone]
    magent = None
    if importlib.util.find_spec("magent2") is None:
        print("MAgent2 is NOT installed (pip install magent2): no anchor.\n")
    else:
        try:
            magent = MAgent(12_800, 5 if q else 12, nb)
            benches.append(magent)
        except (ImportError, OSError) as err:  # installed but unusable here
            print(f"MAgent2 is installed but could not run ({err}): no anchor.\n")
    for _ in range(nb):
        for b in benches:
            b.block()

    # -- batched core ------------------------------------------------------------
    base = core[1_000].tick / 1_000
    print("Batched core (ForagingWorld + group.act_array), end to end:")
    print(f"{'agents':>8s} {'ms/tick':>9s} {'decide':>8s} {'world':>8s} "
          f"{'agent-ticks/s':>14s} {'cost/agent vs 1k':>17s} {'tick x per 10x n':>17s}"
          "  blocks")
    prev = None
    for n, r in core.items():
        grow = "" if prev is None else f"{r.tick / prev:.1f}x"
        prev = r.tick
        print(f"{n:>8,d} {r.tick * 1e3:>9.2f} "
              f"{statistics.median(r.decide) * 1e3:>8.2f} "
              f"{statistics.median(r.step) * 1e3:>8.2f} {n / r.tick:>14,.0f} "
              f"{r.tick / n / base:>16.2f}x {grow:>17s}  [{_common.spread(r.total)}]")
    r100 = core[100_000]
    print("state mix at 100,000 agents after the timed blocks (sampled): "
          f"{_state_mix(r100.group)}")
    print(f"food deposited at 100,000 agents so far: "
          f"{r100.world.food_ledger()['deposited']:,d} units\n")

    # -- dict API ----------------------------------------------------------------
    print("PettingZoo dict API (group.act(obs) -> env.step(actions)), end to end:")
    print(f"  {d.n:,d} agents: {d.tick * 1e3:.2f} ms/tick (decide "
          f"{statistics.median(d.decide) * 1e3:.2f}, env.step "
          f"{statistics.median(d.step) * 1e3:.2f}) = {d.n / d.tick:,.0f} "
          f"agent-steps/s  [{_common.spread(d.total)}]\n")

    # -- reference ---------------------------------------------------------------
    t_ref = statistics.median(lock.t_ref)
    t_vec = statistics.median(lock.t_vec)
    t_world = statistics.median(lock.t_world)
    print("Reference runtime (vectorized=False) vs vectorized, 1,000 agents, lockstep "
          "on the same observations:")
    print(f"  reference decisions {t_ref * 1e3:.2f} ms/tick "
          f"[{_common.spread(lock.t_ref)}], vectorized {t_vec * 1e3:.3f} ms/tick "
          f"[{_common.spread(lock.t_vec)}], world step {t_world * 1e3:.3f} ms/tick")
    print(f"  actions differing: {lock.mismatched} of {lock.compared:,d} "
          "agent-ticks compared\n")

    # -- decisions per second, three ways ------------------------------------------
    dec_dict10 = d.n / statistics.median(d.decide)
    dec_dict = d100.n / statistics.median(d100.decide)
    dec_arr = {n: n / statistics.median(r.decide) for n, r in core.items()}
    dec_ref = lock.n / t_ref
    print("Decisions per second (agents decided per second, the group's call only):")
    print(f"  through dicts, group.act at {d.n:,d} agents: {dec_dict10:>14,.0f}")
    print(f"  through dicts, group.act at {d100.n:,d} agents: {dec_dict:>14,.0f}")
    for n, v in dec_arr.items():
        print(f"  through arrays, group.act_array at {n:>7,d} agents: {v:>14,.0f}")
    print(f"  reference runtime at {lock.n:,d} agents: {dec_ref:>14,.0f}")
    ratio_dec = dec_dict / dec_ref
    print(f"  dicts (100,000 agents) / reference (1,000), per agent: "
          f"{ratio_dec:.0f}x (target >= 100x: {met(ratio_dec >= 100)}); at 10,000 "
          f"agents: {dec_dict10 / dec_ref:.0f}x\n")
    rate_alone = alone.n / alone.tick
    rate_e2e = r100.n / r100.tick
    share = rate_e2e / rate_alone
    print(f"End to end at 100,000 agents beside the world alone (random actions), "
          f"same run: forage {rate_e2e:,.0f} agent-steps/s, world alone "
          f"{rate_alone:,.0f} [{_common.spread(alone.total)}]: {share:.2f} of the "
          f"world's speed (target >= 1/3: {met(share >= 1 / 3)})\n")

    # -- MAgent2 -----------------------------------------------------------------
    if magent is not None:
        print(f"MAgent2 battle_v4, random actions, map {magent.map_size}, "
              f"{magent.n0:,d} agents (OMP_NUM_THREADS="
              f"{os.environ.get('OMP_NUM_THREADS', 'unset')}, as magent2 sets it "
              f"when unset): {magent.rate:,.0f} agent-steps/s  "
              f"[{_common.spread(magent.rates)}]\n")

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
    # meant to pay. The lockstep row is the same-n, same-observations comparison.
    ref_dec = t_ref / lock.n
    ref_e2e = (t_ref + t_world) / lock.n
    print("Vectorized vs reference, cost per agent (reference: 1,000 agents, "
          f"{ref_dec * 1e6:.1f} us decisions, {ref_e2e * 1e6:.1f} us end to end):")
    print(f"{'vectorized at':>15s} {'decisions only':>15s} {'end to end':>11s}")
    lock_dec = t_ref / t_vec
    lock_e2e = (t_ref + t_world) / (t_vec + t_world)
    print(f"{'1,000 lockstep':>15s} {lock_dec:>14.0f}x {lock_e2e:>10.0f}x")
    speedup = {}
    for n, r in core.items():
        speedup[n] = (ref_dec / (statistics.median(r.decide) / n),
                      ref_e2e / (r.tick / n))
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
    rate_dict = d.n / d.tick
    if magent is not None:
        ratio = rate_dict / magent.rate
        ok &= ratio >= 2
        print(f"  dict API end to end at 10,000 agents / MAgent2 random at 12,800: "
              f"{ratio:.2f}x (>= 2x: {met(ratio >= 2)})")
    else:
        print("  dict API / MAgent2: not measured (MAgent2 missing)")
    ok &= dec_dict / dec_ref >= 100 and share >= 1 / 3
    print(f"  decisions through dicts (100,000 agents) / reference (1,000), per agent: "
          f"{dec_dict / dec_ref:.0f}x (>= 100x: {met(dec_dict / dec_ref >= 100)}; "
          f"10,000 agents: {dec_dict10 / dec_ref:.0f}x)")
    print(f"  end to end at 100,000 agents / the world alone (random actions): "
          f"{share:.2f} (>= 0.33: {met(share >= 1 / 3)})")
    rate_100k = 100_000 / r100.tick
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
              f"{r.tick * 1e3:.2f} | {n / r.tick:,.0f} | {r.tick / n / base:.2f}x |")
    print(f"| PettingZoo dict API, `group.act` + `env.step` | {d.n:,d} | "
          f"{d.tick * 1e3:.2f} | {rate_dict:,.0f} | |")
    e2e_ref = t_ref + t_world
    print(f"| reference runtime (`vectorized=False`) + `world.step` | {lock.n:,d} | "
          f"{e2e_ref * 1e3:.2f} | {lock.n / e2e_ref:,.0f} | |")
    if magent is not None:
        print(f"| MAgent2 `battle_v4`, random actions (anchor) | {magent.n0:,d} | "
              f"{magent.n0 / magent.rate * 1e3:.2f} | {magent.rate:,.0f} | |")
    print()
    print(f"Vectorized (100,000 agents) vs reference (1,000), per agent: "
          f"{speed_dec:.0f}x on decisions, {speed_e2e:.0f}x end to end (same 1,000 "
          f"agents: {lock_dec:.0f}x, {lock_e2e:.0f}x).")
    if args.curves:
        del core, d, d100, lock, alone, benches, r100
        print()
        curves(hfa, q, args.curves)
    print(yardstick())
    print(_common.machine_line())
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
