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

**Limited sight** (``--part search``): ``forage-recruit`` (a controller per team of
K: explore spread out, send the whole team to the patch a member sees, the team
target ``team-food``, harvest, deposit together) against ``forage-search``
(independent foragers that explore until they see food), same agents, same world
seeds. The headline world: arena 150, sight 20, 4 patches of 300 units, 50 agents
in teams of 10, 2,000 ticks, 20 seeds. Then a grid: sight 10, 20, 40 and unlimited
(1e4, beyond the arena's diagonal: every patch in sight, and the food-in-sight
column still there), food in 4 rich patches of 300 or 24 poor ones of 50 (the same
1,200 units), teams of 1, 5, 10 and 25, 50 agents (3 seeds) and, fewer cells, 500
agents (2 seeds, 1,000 ticks, ten times the food). The ratio's heat map goes to
``docs/teams_heatmap.png``. Also two levels: a coordinator over 10 squads of 5
(``Team(squads, ..., share=True)``, :func:`hfa_marl.envs.coach.colony_runner`).
**Hierarchy** (``--part hierarchy``): 10,000 agents in 100 squads of 100 led by
``forage-recruit``, 10 coordinators over 10 squads each (``share=True``): per tick,
the controllers' time (sensing the teams and their targets, both levels of
controller decisions, the command broadcast) against the members' own decisions
and the world step, timed apart (:func:`hierarchy_timing` says what is where).

Run: ``python benchmarks/teams.py`` (``--quick`` for 5 layouts of 300 ticks, and 4
headline seeds, 1 grid seed, 1,000 ticks for the search study).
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
    ap.add_argument("--part", choices=("all", "team", "search", "hierarchy"),
                    default="all")
    ap.add_argument("--workers", type=int, default=None,
                    help="processes for the search study (default: cpu count)")
    args = ap.parse_args(argv)
    if args.part in ("all", "search"):
        search_study(args.quick, args.workers)
    if args.part in ("all", "hierarchy"):
        hierarchy_timing(args.quick)
    if args.part not in ("all", "team"):
        return 0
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


# ------------------------------------------------------------- limited sight

#: "unlimited" sight: beyond the arena's diagonal, the food-in-sight column kept
UNLIMITED = 1e4
DENSITIES = {"rich": (4, 300), "poor": (24, 50)}


def search_library() -> dict[str, HFA]:
    """The shipped library, with the search behaviors trained by their
    demonstrators and coach if it lacks them."""
    from hfa_marl.envs.search import SEARCH, train_search

    lib = dict(load_library())
    if not all(n in lib for n in SEARCH):
        lib.update(train_search(lib, 0))
    return lib


def _world(sight: float, density: str, scale: int = 1, **kw: object) -> dict:
    patches, food = DENSITIES[density]
    return {"arena_size": 150.0, "sight_range": float(sight),
            "n_food_patches": patches, "food_per_patch": food * scale, **kw}


def _yields(lib, behavior, n, seeds, ticks, variants, team_size, workers):
    from hfa_marl.analysis.evaluate import evaluate

    recs = evaluate(behavior, n_agents=n, seeds=seeds, ticks=ticks,
                    env_kwargs=variants, team_size=team_size, library=lib,
                    progress=False, max_workers=workers)
    out: dict[int, list[float]] = {}
    for r in recs:
        out.setdefault(r["variant"], []).append(float(r["yield"]))
    return out


def _colony_episode(job: tuple) -> float:
    from hfa_marl.envs.coach import colony_runner

    lib, n, env, seed, ticks, squad = job
    world = ForagingWorld(ForagingConfig(n_agents=n, max_cycles=ticks, **env))
    runner = colony_runner(lib, world, squad)
    obs = world.reset(seed)
    runner.reset(seed)
    for _ in range(ticks):
        obs, *_ = world.step(runner.act_array(obs))
    return float(world.food_ledger()["deposited"])


def _colony_yields(lib, n, seeds, ticks, variants, squad, workers) -> dict:
    from concurrent.futures import ProcessPoolExecutor

    jobs = [(lib, n, env, s, ticks, squad) for env in variants for s in seeds]
    if workers and workers > 1:
        with ProcessPoolExecutor(workers) as ex:
            ys = list(ex.map(_colony_episode, jobs))
    else:
        ys = [_colony_episode(j) for j in jobs]
    k = len(seeds)
    return {v: ys[v * k:(v + 1) * k] for v in range(len(variants))}


def search_study(quick: bool = False, workers: int | None = None) -> dict:
    import os

    workers = workers if workers is not None else (os.cpu_count() or 1)
    lib = search_library()
    t0 = time.perf_counter()
    # the headline, and the same world with ten times the food (not food-capped)
    n_seeds = 4 if quick else 20
    seeds = range(n_seeds)
    headline = {}
    for scale in (1, 10):
        head = [_world(20, "rich", scale)]
        ind = _yields(lib, "forage-search", 50, seeds, 2000, head, None, workers)[0]
        team = _yields(lib, "forage-recruit", 50, seeds, 2000, head, 10, workers)[0]
        two = _colony_yields(lib, 50, seeds, 2000, head, 5, workers)[0]
        headline[scale] = (ind, team, two)
        ratio = np.mean(team) / np.mean(ind)
        per_seed = np.array(team) / np.array(ind)
        food = 4 * 300 * scale
        print(f"# limited sight: arena 150, sight 20, 4 patches x {300 * scale}, 50 "
              f"agents, teams of 10, 2000 ticks, {n_seeds} seeds "
              f"({time.perf_counter() - t0:.0f} s so far)")
        print(f"forage-search (independent) {np.mean(ind):.0f} ± {np.std(ind):.0f}; "
              f"forage-recruit (teams of 10) {np.mean(team):.0f} ± "
              f"{np.std(team):.0f}; ratio {ratio:.2f} (per seed: min "
              f"{per_seed.min():.2f}, median {np.median(per_seed):.2f}; teams ahead "
              f"in {int((per_seed > 1).sum())}/{n_seeds}); food in the world {food}: "
              f"no policy can beat the independents by more than "
              f"{food / np.mean(ind):.2f}x")
        per2 = np.array(two) / np.array(ind)
        print(f"two levels (a coordinator over 10 squads of 5, share=True) "
              f"{np.mean(two):.0f} ± {np.std(two):.0f}; ratio "
              f"{np.mean(two) / np.mean(ind):.2f} (per seed: min {per2.min():.2f}, "
              f"median {np.median(per2):.2f}; ahead in {int((per2 > 1).sum())}"
              f"/{n_seeds})")
    # the grid
    sizes = (1, 5, 10, 25)
    sights = (10, 20, 40, UNLIMITED)
    grid = []
    for n, gseeds, ticks, scale, cells in (
        (50, range(1 if quick else 3), 1000 if quick else 2000, 1,
         [(s, d) for d in DENSITIES for s in sights]),
        (500, range(1 if quick else 2), 1000, 10,
         [(s, d) for d in DENSITIES for s in (20, UNLIMITED)]),
    ):
        if quick and n == 500:
            cells = [(20, "rich"), (UNLIMITED, "rich")]
        variants = [_world(s, d, scale) for s, d in cells]
        t1 = time.perf_counter()
        base = _yields(lib, "forage-search", n, gseeds, ticks, variants, None,
                       workers)
        if n == 50:  # the two-level team: squads of 5 under one coordinator
            two = _colony_yields(lib, n, gseeds, ticks, variants, 5, workers)
            for v, (s, d) in enumerate(cells):
                grid.append({"agents": n, "sight": s, "food": d, "team": "5x10",
                             "independent": float(np.mean(base[v])),
                             "teams": float(np.mean(two[v])),
                             "ratio": float(np.mean(two[v]) / np.mean(base[v]))})
        for k in (sizes if n == 50 else (1, 10, 25)):
            rec = _yields(lib, "forage-recruit", n, gseeds, ticks, variants, k,
                          workers)
            for v, (s, d) in enumerate(cells):
                grid.append({"agents": n, "sight": s, "food": d, "team": k,
                             "independent": float(np.mean(base[v])),
                             "teams": float(np.mean(rec[v])),
                             "ratio": float(np.mean(rec[v]) / np.mean(base[v]))})
        print(f"  grid {n} agents: {len(cells)} worlds, {len(gseeds)} seeds, "
              f"{ticks} ticks: {time.perf_counter() - t1:.0f} s", file=sys.stderr)
    print()
    print("| agents | sight | food | team size | independent (forage-search) | "
          "teams (forage-recruit) | ratio |")
    print("|---:|---:|---|---:|---:|---:|---:|")
    for g in sorted(grid, key=lambda g: (g["agents"], g["food"], g["sight"],
                                         str(g["team"]).zfill(4))):
        sight = "unlimited" if g["sight"] == UNLIMITED else f"{g['sight']:g}"
        team = g["team"] if isinstance(g["team"], int) else \
            "10 squads of 5 + coordinator"
        print(f"| {g['agents']} | {sight} | {g['food']} | {team} | "
              f"{g['independent']:.0f} | {g['teams']:.0f} | {g['ratio']:.2f} |")
    _heatmap(grid)
    print(f"# search study: {time.perf_counter() - t0:.0f} s")
    return {"headline": headline, "grid": grid}


def _heatmap(grid: list[dict]) -> None:
    import matplotlib

    matplotlib.use("Agg")
    from pathlib import Path

    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(10, 3.8), constrained_layout=True)
    sights = (10, 20, 40, UNLIMITED)
    sizes = (1, 5, 10, 25, "5x10")
    im = None
    for ax, food in zip(axes, DENSITIES, strict=True):
        m = np.full((len(sights), len(sizes)), np.nan)
        for g in grid:
            if g["agents"] == 50 and g["food"] == food:
                m[sights.index(g["sight"]), sizes.index(g["team"])] = g["ratio"]
        im = ax.imshow(m, cmap="RdBu", vmin=0.0, vmax=2.0, origin="lower")
        for i in range(len(sights)):
            for j in range(len(sizes)):
                if np.isfinite(m[i, j]):
                    ax.text(j, i, f"{m[i, j]:.2f}", ha="center", va="center")
        ax.set_xticks(range(len(sizes)), [str(k) for k in sizes[:-1]]
                      + ["10 x 5\n+coord."])
        ax.set_yticks(range(len(sights)),
                      ["10", "20", "40", "unlimited"])
        ax.set_xlabel("team size")
        ax.set_ylabel("sight range")
        n, food_each = DENSITIES[food]
        ax.set_title(f"{n} patches x {food_each} ({food})")
    fig.colorbar(im, ax=axes, label="yield: forage-recruit / forage-search")
    fig.suptitle("Teams that share what they see (50 agents, arena 150)")
    out = Path(__file__).resolve().parent.parent / "docs" / "teams_heatmap.png"
    fig.savefig(out, dpi=110)
    plt.close(fig)
    print(f"# heat map: {out}")


# ------------------------------------------------------- a two-level hierarchy


def hierarchy_timing(quick: bool = False, n_agents: int = 10_000,
                     squad: int = 100, per: int = 10,
                     ticks: int | None = None) -> dict:
    """Coordinators over ``per`` squads of ``squad`` agents each (``n_agents`` in
    all): squads led by ``forage-recruit``, each coordinator a controller that
    commands ``forage-recruit`` on its squads, ``Team(squads, ..., share=True)``
    passing its team-food down. Per tick, timed apart:

    * **members**: the members' own decisions, i.e. only the calls of the squads'
      member runtimes (``VectorRuntime.step`` of each command behavior; they read
      the world's observation columns where the world left them, and the
      team-target columns beside them, ``step(obs, extra=...)``);
    * **controllers**: everything else :meth:`TeamRunner.act_array` does, in four
      parts: *sensing* (``Team.sense`` of both levels: the aggregates and done
      fractions, the team targets: sensed positions, centroids, the nearest per
      team, sharing down, each member's distance and angle to it, and the members'
      rows with those columns), *coordinators* (their ``Group`` decisions),
      *squad controllers* (the forage-recruit runtime over the squads) and
      *command broadcast* (the rest of ``Team.command`` at both levels: issuing,
      restarting members, routing actions; the remainder of ``act_array``);
    * **world step**: ``ForagingWorld.step`` (its own observation pass included),
      not part of the ratio.

    The two buckets sum to the whole of ``act_array``, so nothing of the hierarchy
    goes uncounted. The split is by who does the work, not by where it is
    written: the members' bucket is only their own runtimes' steps (the
    decisions the members would make anyway, the reading of their columns
    included); what the teams add for them is the controllers': the team-target
    columns the members read (the nearest patch per coordinator, its distance
    and bearing from each member, the world's ``relative`` included, and copying
    the sees column into their view), the done fractions and aggregates, and
    the routing of their actions. The timers' own calls fall in the controllers'
    bucket too (a few per tick: the ratio errs against the controllers). One
    tick before the timed ones (then reset: the same ticks are timed) imports
    numba and loads the compiled team-target kernels; its time is printed apart,
    as a one-time cost. Printed with three decimals: the parts are tens of
    microseconds, two decimals round them to 0.01 ms."""
    import os

    from hfa_marl.envs.coach import colony_runner

    lib = search_library()
    ticks = ticks or (20 if quick else 100)
    world = ForagingWorld(ForagingConfig(n_agents=n_agents, arena_size=1000.0,
                                         sight_range=20.0, n_food_patches=150,
                                         food_per_patch=300, max_cycles=10**6))
    # each level aggregates only what its controller reads (Team's aggregate=,
    # stats=): forage-recruit selects the mean and maximum stored food
    runner = colony_runner(lib, world, squad, per, aggregate=["food-stored-in-me"],
                           stats=("mean", "max"))
    colony = runner.team
    squads = colony.world
    clock = {"all": 0.0, "members": 0.0, "sense": 0.0, "top": 0.0, "squad": 0.0}

    def timed(key, fn):
        def call(*a, **kw):
            t = time.perf_counter()
            out = fn(*a, **kw)
            clock[key] += time.perf_counter() - t
            return out
        return call

    # one untimed tick first: it imports numba and loads the compiled kernels
    # (hfa_marl._team_kernels), a one-time cost reported apart
    t_first = time.perf_counter()
    runner.reset(0)
    runner.act_array(world.reset(0))
    first = time.perf_counter() - t_first
    for key, team in (("members", squads), ("squad", colony)):
        for rt in team._runtimes:
            if rt is not None:
                rt.step = timed(key, rt.step)
    colony.sense = timed("sense", colony.sense)
    runner.group.act_array = timed("top", runner.group.act_array)
    act = timed("all", runner.act_array)
    obs = world.reset(0)
    runner.reset(0)
    step = 0.0
    t_all = time.perf_counter()
    for _ in range(ticks):
        acts = act(obs)
        t = time.perf_counter()
        obs, *_ = world.step(acts)
        step += time.perf_counter() - t
    total = time.perf_counter() - t_all
    ms = 1000.0 / ticks
    members = clock["members"]
    ctrl = clock["all"] - members
    broadcast = ctrl - clock["sense"] - clock["top"] - clock["squad"]
    load = ", ".join(f"{x:.2f}" for x in os.getloadavg())
    print(f"# two-level hierarchy: {n_agents} agents in {squads.n_teams} squads of "
          f"{squad} (forage-recruit), {colony.n_teams} coordinators over {per} "
          f"squads each (share=True); {ticks} ticks; deposited "
          f"{world.food_ledger()['deposited']}; load average {load}")
    print(f"controllers {ctrl * ms:.3f} ms/tick (sensing both levels "
          f"{clock['sense'] * ms:.3f}, coordinators {clock['top'] * ms:.3f}, squad "
          f"controllers {clock['squad'] * ms:.3f}, command broadcast "
          f"{broadcast * ms:.3f}); members' own decisions {members * ms:.3f} "
          f"ms/tick; world step {step * ms:.2f} ms/tick; total {total * ms:.2f} "
          f"ms/tick; untimed first tick (imports, kernels' load) {first * 1e3:.0f} ms")
    print(f"controllers / members = {ctrl / members:.2f}")
    return {"controllers": ctrl, "members": members, "step": step, "first": first,
            "sense": clock["sense"], "broadcast": broadcast}


if __name__ == "__main__":
    sys.exit(main())
