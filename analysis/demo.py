"""The main job (``hfa-marl demo``): the paper's story end to end, in one folder.

1. train go-to, harvest, deposit and forage bottom-up from the scripted
   demonstrators, and save them as a library;
2. broadcast forage to a group of agents and record a run (snapshot, heat map, GIF);
3. evaluate it beside the hand-coded forager and the random policy over a few
   seeds and two agent counts; print a table and plot the yield;
4. draw the state diagrams and one decision tree.

With the defaults (100 agents, 3 seeds, 1000 ticks) it takes well under two minutes
on two cores.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hfa_marl.display import to_dot, to_text
from hfa_marl.model import Tree

__all__ = ["DemoResult", "clear_logs", "run_demo"]


@dataclass
class DemoResult:
    """What the demo made: files by role, the records, and seconds per step."""

    out: Path
    files: dict[str, Path] = field(default_factory=dict)
    records: list[dict[str, Any]] = field(default_factory=list)
    timings: dict[str, float] = field(default_factory=dict)


def _table(records: list[dict[str, Any]]) -> str:
    from hfa_marl.analysis.records import format_table, summarize

    rows = summarize(records, by=("behavior", "n_agents"), value="yield")
    base = {r["n_agents"]: r["mean"] for r in rows if r["behavior"] == "hand-coded"}
    table = []
    for r in rows:
        ref = base.get(r["n_agents"])
        table.append({
            "behavior": r["behavior"],
            "agents": r["n_agents"],
            "seeds": r["count"],
            "yield": r["mean"],
            "s.d.": r["std"],
            "per agent": r["mean"] / r["n_agents"],
            "vs hand-coded": (r["mean"] / ref) if ref else None,
        })
    return format_table(table)


def run_demo(
    out: Path,
    *,
    agents: int | None = None,
    seeds: int | None = None,
    ticks: int | None = None,
    quick: bool = False,
    seed: int = 0,
    gif: bool = True,
    workers: int | None = None,
    progress: bool = True,
    say: Callable[[str], None] = print,
    trainer: Callable[..., Any] | None = None,
    team_size: int | None = None,
) -> DemoResult:
    """Run the demo into ``out``. ``trainer`` is
    ``train_forage_hierarchy(seed, progress=..., log_dir=...) -> Library`` (default:
    the scripted curriculum of :mod:`hfa_marl.envs.lessons`). With ``team_size``, the
    ``forage-team`` controller is trained on the new harvest and deposit too (by
    its coach) and evaluated beside them, its agents in teams of that size."""
    from hfa_marl.analysis.evaluate import default_executor, evaluate
    from hfa_marl.analysis.plots import (
        RunRecord,
        animate_run,
        plot_heatmap,
        plot_hfa,
        plot_snapshot,
        plot_tree,
        plot_yield,
        record_run,
    )
    from hfa_marl.analysis.records import save_records
    from hfa_marl.display import hierarchy
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.groups import Group

    agents = agents or (20 if quick else 100)
    seeds = seeds or (2 if quick else 3)
    ticks = ticks or (300 if quick else 1000)
    # the default world's food per agent (20 units a patch for 10 agents), so that
    # the run shows foraging rather than a crowd stranded on an empty arena
    env = {"food_per_patch": max(20, 2 * agents)}
    if trainer is None:
        from hfa_marl.envs.lessons import train_forage_hierarchy as trainer
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    res = DemoResult(out)
    t_all = time.perf_counter()

    # 1. train ------------------------------------------------------------------
    say(f"[1/4] training go-to, harvest, deposit, forage from the scripted "
        f"demonstrators (seed {seed})")
    t0 = time.perf_counter()
    from tqdm.auto import tqdm

    bar = tqdm(total=4, desc="train", unit="behavior", disable=not progress,
               leave=False)
    steps: list[str] = []

    def tick(message: str) -> None:
        if steps:
            bar.update(1)
        steps.append(message)
        bar.set_postfix_str(message)

    # a session resumes from an existing log: start the scripted ones afresh
    clear_logs(out / "logs")
    try:
        lib = trainer(seed, progress=tick, log_dir=out / "logs")
    finally:
        bar.update(4 - bar.n)
        bar.close()
    if team_size is not None:
        from hfa_marl.envs.coach import train_team_controller

        say(f"      training the forage-team controller on them (teams of "
            f"{team_size})")
        lib.add(train_team_controller(lib, seed))
    lib_dir = lib.save(out / "library")
    res.files["library"] = lib_dir
    forage = lib["forage"]
    res.timings["train"] = time.perf_counter() - t0
    say(f"      trained {', '.join(lib.order())} in {res.timings['train']:.1f} s; "
        f"saved to {lib_dir}")

    # 2. broadcast to a group, record a run ----------------------------------------
    say(f"[2/4] broadcasting forage to a group of {agents} agents for {ticks} ticks "
        f"({env['food_per_patch']} food units a patch)")
    t0 = time.perf_counter()
    world = ForagingWorld(n_agents=agents, max_cycles=ticks, **env)
    group = Group(forage, world)
    every = max(1, ticks // (20 if quick else 40)) if gif else 0
    # the snapshot is taken a tenth of the way in, while there is food to see
    mid = max(1, ticks // 10)
    first = record_run(world, group, mid, seed=seed, frame_every=every,
                       frame_size=300, progress=progress)
    res.files["snapshot"] = out / "snapshot.png"
    plot_snapshot(world, first, trail_length=None).savefig(res.files["snapshot"],
                                                           dpi=100)
    rest = record_run(world, group, ticks - mid, seed=None, frame_every=every,
                      frame_size=300, progress=progress)
    run = RunRecord(np.concatenate([first.positions, rest.positions[1:]]),
                    np.concatenate([first.rewards, rest.rewards]), first.arena_size,
                    first.frames + rest.frames)
    res.files["heatmap"] = out / "heatmap.png"
    plot_heatmap(run).savefig(res.files["heatmap"], dpi=100)
    if gif:
        res.files["gif"] = animate_run(run, out / "run.gif", fps=10)
    res.timings["run"] = time.perf_counter() - t0
    total = run.total_yield
    say(f"      yield {total:.0f} ({total / agents:.2f} per agent); "
        f"snapshot, heat map{' and GIF' if gif else ''} in {res.timings['run']:.1f} s")

    # 3. evaluate beside the baselines --------------------------------------------
    counts = sorted({max(1, agents // 10), agents})
    contenders = [forage] + ([lib["forage-team"]] if team_size is not None else [])
    say(f"[3/4] evaluating {', '.join(h.name for h in contenders)}, hand-coded and "
        f"random on {counts} agents x {seeds} seeds x {ticks} ticks")
    t0 = time.perf_counter()
    pool = None if workers == 0 else default_executor(workers)
    try:
        res.records = evaluate([*contenders, "hand-coded", "random"],
                               n_agents=counts, seeds=range(seeds), ticks=ticks,
                               env_kwargs=env, executor=pool, progress=progress,
                               max_workers=workers, library=lib,
                               team_size=team_size)
    finally:
        if pool is not None:
            pool.shutdown()
    res.files["records"] = save_records(res.records, out / "records.csv")
    res.files["yield"] = out / "yield.png"
    plot_yield(res.records).savefig(res.files["yield"], dpi=110)
    res.timings["evaluate"] = time.perf_counter() - t0
    say(_table(res.records).rstrip())

    # 4. the behaviors themselves ---------------------------------------------------
    say("[4/4] drawing the state diagrams and a decision tree")
    t0 = time.perf_counter()
    res.files["states"] = out / "states.png"
    plot_hfa(forage).savefig(res.files["states"], dpi=90)
    for h in hierarchy(forage):
        path = out / f"states-{h.name}.png"
        plot_hfa(h, children=False).savefig(path, dpi=90)
        res.files[f"states-{h.name}"] = path
    (out / "forage.txt").write_text(to_text(forage), encoding="utf-8")
    (out / "forage.dot").write_text(to_dot(forage), encoding="utf-8")
    res.files["text"], res.files["dot"] = out / "forage.txt", out / "forage.dot"
    tree_of = _first_tree(forage)
    if tree_of is not None:
        h, state, tree = tree_of
        path = out / f"tree-{h.name}-{state}.png"
        plot_tree(tree, [f.name for f in h.features],
                  title=f"{h.name}: transition function of state {state!r}"
                  ).savefig(path, dpi=100)
        res.files["tree"] = path
    res.timings["draw"] = time.perf_counter() - t0
    res.timings["total"] = time.perf_counter() - t_all
    say(f"wrote {len(res.files)} outputs to {out} in {res.timings['total']:.1f} s:")
    for role, path in res.files.items():
        say(f"  {role:<16} {path}")
    return res


def clear_logs(folder: Path) -> None:
    """Remove the demonstration logs of an earlier run (``*.jsonl``)."""
    if folder.is_dir():
        for log in folder.glob("*.jsonl"):
            log.unlink()


def _first_tree(root: Any) -> tuple[Any, str, Any] | None:
    """The largest learned tree of the hierarchy's bottom level (go-to's steering)."""
    from hfa_marl.display import hierarchy

    best = None
    for h in reversed(hierarchy(root)):
        for s, t in zip(h.states, h.transitions, strict=True):
            if isinstance(t, Tree) and (best is None or
                                        t.tree.n_leaves_ > best[2].n_leaves_):
                best = (h, s.name, t.tree)
        if best is not None:
            return best
    return None
