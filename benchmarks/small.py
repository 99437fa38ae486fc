"""Small worlds: one 10-agent env through PettingZoo dicts beside a Mesa model of the
same forager, and many 10-agent episodes through ``evaluate``.

Measures, in one process run:

* one ``foraging_v0`` env of 10 agents driven by the learned ``forage`` through
  dicts (``group.act(obs)`` then ``env.step(actions)``), end to end, with the parts
  of its tick timed apart: the world's step (its observation included), the
  observation alone, the dict layer (``env.step`` less ``world.step``), the group's
  decision (``act_array``) and ``Group.act`` less the decision;
* a plain Mesa model (``mesa.Model``, ``mesa.Agent``, ``mesa.space.ContinuousSpace``,
  Mesa's stable API) of 10 foragers on the same layout, each running the hand-coded
  rule of ``envs/forager.py`` (go to the nearest food, load until full, go to the
  station, unload; bang-bang steering) in Python, one agent at a time;
* 64 ten-agent episodes of the learned ``forage`` through
  ``evaluate(..., max_workers=0)`` in this process (which runs episodes that differ
  only by seed as one batch: one ``ArenaWorld`` of 64 arenas and one group over all
  640 agents), each call timed whole, five calls, each right after three Mesa
  blocks (the figure against Mesa is the median of those paired ratios: the
  machine's speed drifts over seconds), beside the same 64 episodes run one by
  one with ``run_episode`` (records compared equal).

The machine is shared: the load average is printed at the start and the end, and the
10-agent benchmarks are interleaved in blocks (medians, block spread in brackets).

Targets: one 10-agent env through dicts >= 0.5x Mesa's agent-steps/s; 64 ten-agent
episodes through evaluate >= 5x Mesa's agent-steps/s.

Run: ``python benchmarks/small.py`` (``--quick`` for a smoke run). Mesa is a
benchmark-only dependency (``pip install mesa`` or the ``bench`` extra).
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import time

import _common
import numpy as np

from hfa_marl.analysis.evaluate import episodes, evaluate, run_episode
from hfa_marl.envs import foraging_v0
from hfa_marl.envs.world import ACTIONS
from hfa_marl.groups import Group
from hfa_marl.library import load_library

WORLD_KW = {"food_per_patch": 10**6, "max_cycles": 10**9}
SEED = 0
N = 10
FORWARD, LEFT, RIGHT, LOAD, UNLOAD, IDLE = (ACTIONS.index(a) for a in (
    "forward", "rotate-left", "rotate-right", "load-food", "unload-food", "idle"))


# ---------------------------------------------------------------------- Mesa


def mesa_model(layout, cfg, seed: int = SEED):
    """A Mesa model of ``cfg.n_agents`` hand-coded foragers on ``layout``."""
    import mesa
    from mesa.space import ContinuousSpace

    size = cfg.arena_size
    half = cfg.turn_rate / 2

    def rel(dx: float, dy: float, heading: float) -> float:
        a = math.atan2(dy, dx) - heading
        return (a + math.pi) % (2 * math.pi) - math.pi

    class Forager(mesa.Agent):
        def __init__(self, model: mesa.Model, heading: float) -> None:
            super().__init__(model)
            self.heading = heading
            self.stored = 0
            self.depositing = False

        def step(self) -> None:
            m = self.model
            x, y = self.pos
            # the nearest patch with food, and the station
            best, bd2 = None, math.inf
            for p in m.patches:
                if p[2] > 0:
                    d2 = (p[0] - x) ** 2 + (p[1] - y) ** 2
                    if d2 < bd2:
                        best, bd2 = p, d2
            sx, sy = m.station
            inside = math.hypot(sx - x, sy - y) <= cfg.station_radius
            below = best is not None and bd2 <= cfg.patch_radius ** 2
            # the hand-coded rule (envs/forager.py, no obstacles here)
            if self.depositing:
                self.depositing = self.stored > 0
            else:
                self.depositing = self.stored >= cfg.capacity
            if self.depositing:
                angle = rel(sx - x, sy - y, self.heading)
            elif best is not None:
                angle = rel(best[0] - x, best[1] - y, self.heading)
            else:
                angle = 0.0
            steer = LEFT if angle > half else RIGHT if angle < -half else FORWARD
            if self.depositing:
                act = UNLOAD if inside else steer
            else:
                act = LOAD if below else steer
            # the action
            if act == FORWARD:
                nx = min(max(x + cfg.speed * math.cos(self.heading), 0.0), size)
                ny = min(max(y + cfg.speed * math.sin(self.heading), 0.0), size)
                m.space.move_agent(self, (min(nx, m.edge), min(ny, m.edge)))
            elif act in (LEFT, RIGHT):
                h = self.heading + (cfg.turn_rate if act == LEFT else -cfg.turn_rate)
                self.heading = (h + math.pi) % (2 * math.pi) - math.pi
            elif act == LOAD and self.stored < cfg.capacity and best[2] > 0:
                best[2] -= 1
                self.stored += 1
            elif act == UNLOAD and inside:
                m.deposited += self.stored
                self.stored = 0

    class ForageModel(mesa.Model):
        def __init__(self) -> None:
            super().__init__(seed=seed)
            self.space = ContinuousSpace(size, size, torus=False)
            self.edge = math.nextafter(size, 0.0)  # the space's bounds are open
            self.station = tuple(layout.station)
            self.patches = [[p[0], p[1], p[2]] for p in layout.patches]
            self.deposited = 0
            rng = np.random.default_rng(seed)
            for _ in range(cfg.n_agents):
                a = Forager(self, float(rng.uniform(-math.pi, math.pi)))
                self.space.place_agent(a, tuple(rng.uniform(0, size, 2)))

        def step(self) -> None:
            self.agents.shuffle_do("step")

    return ForageModel()


class MesaBench:
    def __init__(self, ticks: int, warmup: int):
        env = foraging_v0.parallel_env(n_agents=N, **WORLD_KW)
        env.reset(seed=SEED)
        self.model = mesa_model(env.world.layout, env.world.config)
        for _ in range(warmup):
            self.model.step()
        self.ticks = ticks
        self.total: list[float] = []

    def block(self) -> None:
        step = self.model.step
        ts = []
        for _ in range(self.ticks):
            t0 = time.perf_counter()
            step()
            ts.append(time.perf_counter() - t0)
        self.total.append(statistics.median(ts))  # as DictBench: the median tick


# ----------------------------------------------------------------- ours, 10 agents


class DictBench:
    """group.act + env.step on one 10-agent env; beside it, in lockstep, a twin
    (same seed, same actions, so the same state every tick) whose parts are timed
    apart: its decision (``act_array``), its world step and an extra observation."""

    def __init__(self, hfa, ticks: int, warmup: int):
        self.env = foraging_v0.parallel_env(n_agents=N, **WORLD_KW)
        self.obs, _ = self.env.reset(seed=SEED)
        self.group = Group(hfa, self.env)
        self.group.reset(SEED)
        self.twin = foraging_v0.parallel_env(n_agents=N, **WORLD_KW).world
        self.twin_obs = self.twin.reset(SEED)
        self.twin_group = Group(hfa, self.twin)
        self.twin_group.reset(SEED)
        self.ticks = ticks
        self.total: list[float] = []
        self.parts: dict[str, list[float]] = {k: [] for k in (
            "Group.act", "env.step", "decision (act_array)", "world.step",
            "observation")}
        self.same = True
        for _ in range(warmup):
            self._tick()
        self.total.clear()
        for v in self.parts.values():
            v.clear()

    def _tick(self) -> None:
        c = time.perf_counter
        t0 = c()
        actions = self.group.act(self.obs)
        t1 = c()
        self.obs = self.env.step(actions)[0]
        t2 = c()
        a = self.twin_group.act_array(self.twin_obs)
        t3 = c()
        self.twin_obs = self.twin.step(a)[0]
        t4 = c()
        self.twin.observe()
        t5 = c()
        self.same &= bool((a == actions.array).all())
        for k, v in zip(self.parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3, t5 - t4),
                        strict=True):
            self.parts[k].append(v)

    def block(self) -> None:
        k = len(self.parts["Group.act"])
        for _ in range(self.ticks):
            self._tick()
        act = self.parts["Group.act"][k:]
        stp = self.parts["env.step"][k:]
        # the block's median tick: a shared machine's stalls hit single ticks
        self.total.append(statistics.median(a + b for a, b in zip(act, stp,
                                                                  strict=True)))


def _each(fn, k: int) -> float:
    t0 = time.perf_counter()
    for _ in range(k):
        fn()
    return (time.perf_counter() - t0) / k


# ------------------------------------------------------------------ 64 episodes


def many_episodes(ticks: int, n_eps: int, reps: int, mesa: MesaBench
                  ) -> tuple[list[float], list[float], float, bool]:
    """(agent-steps/s of each whole ``evaluate`` call, Mesa's agent-steps/s in the
    blocks right before each call, one by one, records equal). Each call is timed
    whole (library, compile, worlds, reset, ticks, records) and paired with Mesa
    blocks run just before it: a shared machine's speed drifts over seconds, so
    the figure is the median of the paired ratios."""
    kw = {"n_agents": N, "seeds": range(n_eps), "ticks": ticks}
    steps = n_eps * N * ticks
    rates, mesa_rates, runs = [], [], []
    for _ in range(reps):
        k = len(mesa.total)
        for _ in range(3):
            mesa.block()
        mesa_rates.append(N / statistics.median(mesa.total[k:]))
        t0 = time.perf_counter()
        runs.append(evaluate("forage", **kw, max_workers=0, progress=False))
        rates.append(steps / (time.perf_counter() - t0))
    t0 = time.perf_counter()
    single = [run_episode(e) for e in episodes("forage", **kw)]
    t_one = time.perf_counter() - t0
    same = all([_strip(r) for r in b] == [_strip(r) for r in single] for b in runs)
    return rates, mesa_rates, steps / t_one, same


def _strip(r: dict) -> dict:
    return {k: v for k, v in r.items() if k != "wall_time"}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="a smoke run")
    args = parser.parse_args(argv)
    q = args.quick
    nb = 3 if q else 7
    ticks = 200 if q else 1000
    print(_common.machine_line())
    hfa = load_library()["forage"]
    try:
        import mesa
    except ImportError:
        print("Mesa is NOT installed (pip install mesa): no baseline.")
        return 1
    print(f"mesa {mesa.__version__}; forage from the shipped library, stochastic "
          f"leaves; world: foraging_v0 defaults + {WORLD_KW}, {N} agents, seed {SEED}; "
          f"{nb} interleaved blocks of {ticks} ticks; medians [block spread]\n")
    ours = DictBench(hfa, ticks, 200)
    base = MesaBench(ticks, 200)
    for _ in range(nb):
        ours.block()
        base.block()
    t_ours = statistics.median(ours.total)
    t_mesa = statistics.median(base.total)
    r_ours, r_mesa = N / t_ours, N / t_mesa
    print("One 10-agent env:")
    print(f"  foraging_v0 + Group through dicts: {t_ours * 1e6:8.1f} us/tick = "
          f"{r_ours:>10,.0f} agent-steps/s  [{_common.spread(ours.total)}]")
    med = {k: statistics.median(v) * 1e6 for k, v in ours.parts.items()}
    print(f"    its tick (medians per tick, a twin in lockstep for the parts; twin's "
          f"actions equal: {ours.same}):")
    for k, v in med.items():
        print(f"      {k:<22s} {v:8.1f} us")
    print(f"      {'dict layer (env.step - world.step)':<22s} "
          f"{med['env.step'] - med['world.step']:8.1f} us; Group.act - decision "
          f"{med['Group.act'] - med['decision (act_array)']:.1f} us")
    print(f"  Mesa, hand-coded foragers:         {t_mesa * 1e6:8.1f} us/tick = "
          f"{r_mesa:>10,.0f} agent-steps/s  [{_common.spread(base.total)}]")
    ratio = r_ours / r_mesa
    print(f"  ours / Mesa: {ratio:.2f}x (target >= 0.5x: "
          f"{'met' if ratio >= 0.5 else 'NOT met'})\n")

    n_eps = 64
    ep_ticks = 200 if q else 1000
    rates, mesa_rates, r_one, same = many_episodes(ep_ticks, n_eps, 1 if q else 5,
                                                   base)
    r_eval = statistics.median(rates)
    pairs = [r / m for r, m in zip(rates, mesa_rates, strict=True)]
    r2 = statistics.median(pairs)
    print(f"{n_eps} ten-agent episodes of {ep_ticks} ticks (learned forage, default "
          "world), in this process:")
    print(f"  evaluate(max_workers=0): {r_eval:>12,.0f} agent-steps/s  (median of "
          f"{len(rates)} whole calls: {', '.join(f'{r:,.0f}' for r in rates)})")
    print(f"  one by one (run_episode): {r_one:>11,.0f} agent-steps/s  "
          f"(evaluate / one by one: {r_eval / r_one:.2f}x; records equal: {same})")
    print(f"  Mesa in 3 blocks right before each call: "
          f"{', '.join(f'{m:,.0f}' for m in mesa_rates)} agent-steps/s")
    print(f"  evaluate / Mesa: {r2:.2f}x, the median of the paired ratios "
          f"{', '.join(f'{p:.2f}' for p in pairs)} (target >= 5x: "
          f"{'met' if r2 >= 5 else 'NOT met'})\n")
    print(_common.machine_line())
    return 0 if ratio >= 0.5 and r2 >= 5 and same else 1


if __name__ == "__main__":
    sys.exit(main())
