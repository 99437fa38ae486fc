"""Homogeneous groups trained with the group in the loop: does it matter who else
moves while one agent is demonstrated?

For each shipped group behavior (disperse, aggregate, forage-crowd) the same lesson
(the same scripted demonstrator, situations and episode budget) is demonstrated in
three ways, then each learned HFA runs on every agent of held-out worlds:

- group: the others run what was learned so far (others="learned", retrained after
  every episode; the first episode they mirror the demonstrated agent);
- idle: the others stand still (others=None);
- alone: one agent in the world (n_agents=1).

The yardstick is a hand-coded group policy of the same rule (vectorized numpy over
all agents, envs/scripted.py). Metrics (higher is better):

- disperse: mean over agents of min(nearest-neighbour distance, 5) / 5, after 300
  ticks from one tight cluster (about one agent per 2 units of area);
- aggregate: the share of agents with a neighbour within the crowd radius (5) and
  none nearer than 1 (piling up), after 200 ticks from a uniform spread (density
  0.005); the mean distance to the group centroid and the agents piled up are
  printed beside it (piled up: agents nearer than 1 to another);
- forage-crowd (go-to-crowd trained so, under the library's harvest, deposit
  and forage): food deposited in 1000 ticks with bodies (agent_radius 0.5), at
  500 and 2,000 agents, against today's forage and the hand-coded crowd forager.

Run: ``python benchmarks/group_training.py`` (``--quick``: fewer seeds, 1,000 agents
skipped for forage's 2,000). Writes docs/group_training.png (matplotlib Agg).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import machine_line

from hfa_marl import Group, load_library
from hfa_marl.envs.forager import HandCodedForager
from hfa_marl.envs.lessons import (
    GROUP_EPISODES,
    cluster,
    crowd_config,
    crowd_hierarchy,
    group_world,
    lesson,
)
from hfa_marl.envs.scripted import SPACING, CrowdForager, GroupPolicy
from hfa_marl.envs.world import ForagingWorld

MODES = {
    "group": {"others": "learned"},
    "idle": {"others": None},
    "alone": {"n_agents": (1,)},
}
DENSITY = {"disperse": 0.01, "aggregate": 0.005}
TICKS = {"disperse": 300, "aggregate": 200}
OVERLAP = 1.0


def train(name: str, mode: str, lib, seed: int = 0):
    """The HFA and the examples it took; forage-crowd: go-to-crowd trained so,
    under the library's harvest, deposit and forage (crowd_hierarchy)."""
    lname = "go-to-crowd" if name == "forage-crowd" else name
    les = lesson(lname, lib, seed=seed, **MODES[mode])
    les.teach(np.random.default_rng([seed, 30]), GROUP_EPISODES[lname])
    hfa = les.session.train()
    if name == "forage-crowd":
        hfa = crowd_hierarchy(lib, hfa)["forage-crowd"]
    return hfa, len(les.session.examples)


def metric(name: str, world: ForagingWorld) -> dict[str, float]:
    """The behavior's metric from the world's own crowd senses (exact: the world's
    neighbour grid), and for aggregate the centroid distance and the agents that
    pile up (nearest agent nearer than 1)."""
    obs = world.observe()
    c = world.column_index
    nn = obs[:, c["distance-to(nearest-agent)"]].astype(np.float64)
    near = obs[:, c["agents-near-me"]]
    if name == "disperse":
        return {"metric": float(np.mean(np.minimum(nn, SPACING)) / SPACING)}
    pos = world.positions.astype(np.float64)
    centroid = np.linalg.norm(pos - pos.mean(axis=0), axis=1).mean()
    return {"metric": float(np.mean((near >= 1) & (nn >= OVERLAP))),
            "centroid": float(centroid), "overlaps": float(np.sum(nn < OVERLAP))}


def run_group(name: str, policy, n: int, seed: int) -> dict[str, float]:
    """``policy``: an HFA or a hand-coded policy (reset(n), act(obs))."""
    world = group_world(n, density=DENSITY[name])
    obs = world.reset(seed)
    if name == "disperse":
        cluster(world, np.random.default_rng([seed, 2]))
        obs = world.observe()
    if hasattr(policy, "states"):
        g = Group(policy, world)
        g.reset(seed)
        act = g.act_array
    else:
        policy.reset(n)
        act = policy.act
    for _ in range(TICKS[name]):
        obs, *_ = world.step(act(obs))
    return metric(name, world)


def run_forage(policy, n: int, seed: int, ticks: int = 1000) -> float:
    world = ForagingWorld(crowd_config(n, food_per_patch=2 * n))
    obs = world.reset(seed)
    if hasattr(policy, "states"):
        g = Group(policy, world)
        g.reset(seed)
        act = g.act_array
    else:
        policy.reset(n)
        act = policy.act
    for _ in range(ticks):
        obs, *_ = world.step(act(obs))
    return float(world.food_ledger()["deposited"])


def _policy(name: str, label: str, learned: dict):
    if label == "hand-coded":
        w = group_world(1, density=DENSITY[name])
        return GroupPolicy(name, w.columns, w.actions)
    return learned[name, label]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--plot", default="docs/group_training.png")
    args = ap.parse_args()
    seeds = range(1000, 1003 if args.quick else 1005)
    sizes = (10, 100, 1000)
    print(machine_line())
    lib = load_library()
    t0 = time.perf_counter()
    learned, examples = {}, {}
    for name in ("disperse", "aggregate", "forage-crowd"):
        for mode in MODES:
            learned[name, mode], examples[name, mode] = train(name, mode, lib)
    print(f"trained 9 HFAs in {time.perf_counter() - t0:.1f} s")

    results: dict[tuple[str, str, int], float] = {}
    extra: dict[tuple[str, str, int], dict[str, float]] = {}
    print()
    print("| behavior | agents | policy | examples | metric | vs hand-coded |"
          " centroid dist | piled up |")
    print("|---|---:|---|---:|---:|---:|---:|---:|")
    for name in ("disperse", "aggregate"):
        for n in sizes:
            rows = {}
            for label in ("hand-coded", *MODES):
                runs = [run_group(name, _policy(name, label, learned), n, s)
                        for s in seeds]
                rows[label] = {k: float(np.mean([r[k] for r in runs])) for k in runs[0]}
                results[name, label, n] = rows[label]["metric"]
                extra[name, label, n] = rows[label]
            ref = rows["hand-coded"]["metric"]
            for label, r in rows.items():
                ex = "" if label == "hand-coded" else str(examples[name, label])
                c = f"{r['centroid']:.1f}" if "centroid" in r else ""
                o = f"{r['overlaps']:.0f}" if "overlaps" in r else ""
                print(f"| {name} | {n:,} | {label} | {ex} | {r['metric']:.3f} | "
                      f"{r['metric'] / ref:.2f} | {c} | {o} |")

    print()
    print("| behavior | agents (bodies) | policy | examples | yield | vs hand-coded |")
    print("|---|---:|---|---:|---:|---:|")
    f_seeds = list(seeds)[:2] if args.quick else list(seeds)[:3]
    w = ForagingWorld(crowd_config(1))
    cap = w.config.capacity
    for n in (500, 2000):
        rows = {}
        pols = {
            "hand-coded crowd": lambda: CrowdForager(
                w.columns, w.actions, cap, no_food_distance=w.no_food_distance),
            "hand-coded": lambda: HandCodedForager(
                w.columns, w.actions, cap, no_food_distance=w.no_food_distance),
            "forage (today)": lambda: lib["forage"],
            **{f"forage-crowd {m}": (lambda m=m: learned["forage-crowd", m])
               for m in MODES},
        }
        for label, pol in pols.items():
            rows[label] = float(np.mean([run_forage(pol(), n, s) for s in f_seeds]))
            results["forage-crowd", label, n] = rows[label]
        ref = rows["hand-coded crowd"]
        for label, y in rows.items():
            m = label.removeprefix("forage-crowd ")
            ex = str(examples["forage-crowd", m]) if label.startswith("forage-crowd") \
                else ""
            print(f"| forage-crowd | {n:,} | {label} | {ex} | {y:.0f} | "
                  f"{y / ref:.2f} |")
    print(f"\nseeds {list(seeds)} (forage {f_seeds}); total "
          f"{time.perf_counter() - t0:.0f} s")
    plot(results, sizes, args.plot)


def plot(results, sizes, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 3, figsize=(13, 3.8))
    for ax, name in zip(axes[:2], ("disperse", "aggregate"), strict=True):
        for label in ("hand-coded", *MODES):
            ax.plot(sizes, [results[name, label, n] for n in sizes], "o-", label=label)
        ax.set_xscale("log")
        ax.set_xlabel("agents")
        ax.set_ylabel("metric")
        ax.set_title(name)
        ax.set_ylim(0, 1.05)
        ax.legend(fontsize=8)
    ax = axes[2]
    ns = (500, 2000)
    for label in ("hand-coded crowd", "hand-coded", "forage (today)",
                  *(f"forage-crowd {m}" for m in MODES)):
        ax.plot(ns, [results["forage-crowd", label, n] for n in ns], "o-", label=label)
    ax.set_xscale("log")
    ax.set_xlabel("agents (bodies, radius 0.5)")
    ax.set_ylabel("yield, 1000 ticks")
    ax.set_title("forage-crowd")
    ax.legend(fontsize=7)
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    print(f"plot: {path}")


if __name__ == "__main__":
    main()
