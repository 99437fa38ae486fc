"""A team controller against independent foragers: yield and station congestion.

Three policies forage the same layouts (one world seed per layout, so station and
patches are identical across policies and team sizes), every agent starting empty:

* ``team``: the ``forage-team`` controller (from the library, or trained by the
  scripted coach of ``hfa_marl.envs.coach`` if the library lacks it) commanding one
  team of all the agents: harvest, recalled together to deposit when the team is
  mostly full, out again when all are empty;
* ``forage``: independent learned foragers, ``Group(load_library()["forage"], world)``;
* ``hand-coded``: the hand-coded forager of ``hfa_marl.envs.forager``.

Per episode: **yield** (food units deposited), the number of agents **inside the
station** each tick (mean over ticks, and the peak), and **near-station** time: the
share of agent-ticks spent within two station radii of the centre (arriving,
unloading, or waiting there), and **recalls** (team only: deposit commands issued).
Figures are means over layouts (yield also its standard deviation).

Food is plentiful by default (``--food-per-patch 500``) so that yield measures the
policies rather than the food supply: with scarce food a team whose total food left
cannot bring its mean load to the recall point is never recalled (the coach has no
"food ran out" rule), and the learned forager likewise keeps a partial load when no
food is left.

Run: ``python benchmarks/teams.py`` (``--quick`` for 5 layouts of 300 ticks).
"""

from __future__ import annotations

import argparse
import platform
import sys
import time
from collections.abc import Callable, Mapping

import numpy as np

from hfa_marl.controllers import Team, TeamRunner
from hfa_marl.envs import ForagingConfig, ForagingWorld, HandCodedForager
from hfa_marl.envs.coach import NAME, train_team_controller
from hfa_marl.groups import Group
from hfa_marl.library import load_library
from hfa_marl.model import HFA

POLICIES = ("team", "forage", "hand-coded")


Policy = tuple[
    Callable[[int], None], Callable[[np.ndarray], np.ndarray], Callable[[], int]
]


def make_policy(
    name: str, world: ForagingWorld, library: Mapping[str, HFA], controller: HFA
) -> Policy:
    """(reset(seed), act(obs) -> actions for all agents, recalls()) of a policy."""
    if name == "team":
        team = Team.for_controller(controller, world, library)
        runner = TeamRunner(controller, team)
        deposit = team.actions.index("deposit")
        return (runner.reset, runner.act_array,
                lambda: int(team.issued[:, deposit].sum()))
    if name == "forage":
        group = Group(library["forage"], world)
        return group.reset, group.act_array, lambda: 0
    cfg = world.config
    forager = HandCodedForager(world.columns, world.actions, cfg.capacity,
                               cfg.turn_rate, no_food_distance=world.no_food_distance)
    return (lambda _seed: forager.reset(world.n_agents), forager.act, lambda: 0)


def episode(world: ForagingWorld, policy: Policy, seed: int, ticks: int) -> dict:
    reset, act, recalls = policy
    obs = world.reset(seed)
    reset(seed)
    inside_col = world.column_index["inside-station"]
    dist_col = world.column_index["distance-to(station)"]
    near_r = 2.0 * world.station_radius
    inside = np.empty(ticks, dtype=np.int64)
    near = 0
    for t in range(ticks):
        obs, *_ = world.step(act(obs))
        inside[t] = int(np.count_nonzero(obs[:, inside_col] > 0.5))
        near += int(np.count_nonzero(obs[:, dist_col] <= near_r))
    return {
        "yield": world.food_ledger()["deposited"],
        "inside_mean": float(inside.mean()),
        "inside_peak": int(inside.max()),
        "near_share": near / (ticks * world.n_agents),
        "recalls": recalls(),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--layouts", type=int, default=20)
    ap.add_argument("--ticks", type=int, default=1000)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 50])
    ap.add_argument("--food-per-patch", type=int, default=500)
    ap.add_argument("--seed", type=int, default=0, help="first layout seed")
    ap.add_argument("--quick", action="store_true", help="5 layouts of 300 ticks")
    args = ap.parse_args(argv)
    if args.quick:
        args.layouts, args.ticks = 5, 300
    library = load_library()
    if NAME in library:
        controller, origin = library[NAME], "library"
    else:
        controller, origin = train_team_controller(library, 0), "trained by the coach"
    seeds = range(args.seed, args.seed + args.layouts)
    print(f"# {args.layouts} layouts x {args.ticks} ticks, food_per_patch="
          f"{args.food_per_patch}; {NAME} {origin}; "
          f"python {platform.python_version()}, numpy {np.__version__}")
    results: dict[tuple[int, str], list[dict]] = {}
    for n in args.sizes:
        cfg = ForagingConfig(n_agents=n, food_per_patch=args.food_per_patch,
                             max_cycles=args.ticks + 1)
        world = ForagingWorld(cfg)
        for name in POLICIES:
            policy = make_policy(name, world, library, controller)
            t0 = time.perf_counter()
            results[n, name] = [episode(world, policy, s, args.ticks) for s in seeds]
            secs = time.perf_counter() - t0
            print(f"  {n:>3} agents  {name:<10} {secs:6.1f} s", file=sys.stderr)
    header = ("agents", "policy", "yield", "yield/agent", "inside/tick",
              "peak inside", "near-station", "recalls")
    rows = []
    for (n, name), eps in results.items():
        y = np.array([e["yield"] for e in eps], dtype=float)
        rows.append((
            str(n), name, f"{y.mean():.0f} ± {y.std():.0f}", f"{y.mean() / n:.1f}",
            f"{np.mean([e['inside_mean'] for e in eps]):.2f}",
            f"{np.mean([e['inside_peak'] for e in eps]):.1f}",
            f"{100 * np.mean([e['near_share'] for e in eps]):.1f}%",
            f"{np.mean([e['recalls'] for e in eps]):.1f}" if name == "team" else "-",
        ))
    widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
    print()
    print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
    for r in rows:
        print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))
    print()
    print("| " + " | ".join(header) + " |")
    print("|" + "|".join("---" if i < 2 else "---:" for i in range(len(header))) + "|")
    for r in rows:
        print("| " + " | ".join(r) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
