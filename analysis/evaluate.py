"""Batch evaluation: many independent foraging episodes, one tidy record each.

Mesa's ``batch_run`` is the pattern: a grid of (agent count, seed, env variant) in,
a list of plain dicts out, which tables and plots take as they are::

    from hfa_marl.analysis import evaluate
    records = evaluate("forage", n_agents=(10, 100), seeds=range(5), ticks=1000)

Every episode is a pure function of a small picklable :class:`Episode` (the HFA
travels as its JSON form), so one code path serves a local process pool (the
default), any ``concurrent.futures.Executor`` and a Dask cluster::

    from dask.distributed import Client
    with Client("tcp://scheduler:8786") as client:
        records = evaluate("forage", executor=client.get_executor(pure=False))

(``pure=False`` matters: with Dask's default it would merge identical calls.) The
same seeds give the same records on every executor, except ``wall_time``.

An episode runs the batched core directly: ``ForagingWorld(**env_kwargs,
n_agents=n, max_cycles=ticks)``, ``obs = world.reset(seed)``, and each tick the
behavior's actions for all agents at once (a :class:`~hfa_marl.Group` for an HFA, a
:class:`~hfa_marl.TeamRunner` for a controller, both from
:func:`hfa_marl.runners.runner_for`; the hand-coded forager or the random policy for
the baselines).
"""

from __future__ import annotations

import math
import multiprocessing
import os
import pickle
import sys
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hfa_marl.errors import HFAError, ValidationError
from hfa_marl.library import Library, load_library
from hfa_marl.model import HFA

__all__ = [
    "BASELINES",
    "HAND_CODED",
    "RANDOM",
    "Episode",
    "EvaluationError",
    "episodes",
    "evaluate",
    "run_episode",
    "run_episodes",
]

HAND_CODED = "hand-coded"
#: the hand-coded forager that also deposits a partial load once no food is left
#: (the paper's harvest, and so the learned one, has no such rule)
HAND_CODED_ENDGAME = "hand-coded-endgame"
RANDOM = "random"
#: Behaviors that are not in any library: the scripted baselines.
BASELINES = (HAND_CODED, HAND_CODED_ENDGAME, RANDOM)

Behavior = str | HFA


@dataclass(frozen=True)
class Episode:
    """Everything one episode needs, small and picklable.

    ``hierarchy`` is the HFA's file form, children first (``(name, json)`` pairs);
    ``hfa`` carries the object itself only when it has no file form (hand-written
    ``Function`` transitions), which then must pickle.
    """

    behavior: str  # the label in the records
    kind: str  # "hfa", HAND_CODED or RANDOM
    n_agents: int
    seed: int
    ticks: int
    variant: int = 0
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    env_keys: tuple[str, ...] = ()  # the env parameters recorded as columns
    hierarchy: tuple[tuple[str, dict], ...] = ()
    hfa: HFA | None = None
    bind: Mapping[str, str] = field(default_factory=dict)
    stochastic: bool = True
    order: int = 0  # position of the behavior in the request (for sorting)
    team_size: int | None = None  # a controller's teams (None: one team of all)


# ------------------------------------------------------------------ one episode


def _rebuild(ep: Episode) -> tuple[HFA, Library]:
    """The episode's behavior and the library of everything it runs (its children
    and, for a controller, the behaviors it commands)."""
    if ep.hfa is not None:
        return ep.hfa, Library([ep.hfa])
    built: dict[str, HFA] = {}
    for name, data in ep.hierarchy:
        built[name] = HFA.from_json(data, built)
    return built[ep.hierarchy[-1][0]], Library(built.values())


def _policy_seed(seed: int) -> int:
    """A stream for the random baseline apart from the world's own."""
    return int(np.random.SeedSequence([seed, 1]).generate_state(1)[0])


def _json_safe(v: Any) -> Any:
    if isinstance(v, bool | str) or v is None:
        return v
    if isinstance(v, np.generic):
        v = v.item()
    if isinstance(v, int):
        return v
    if isinstance(v, float):
        return v if math.isfinite(v) else str(v)
    return str(v)


def baseline_policy(kind: str, world: Any, *, seed: int | None = None) -> Any:
    """The scripted baseline ``kind`` (one of :data:`BASELINES`) for ``world``;
    ``seed`` seeds the random policy."""
    from hfa_marl.envs.forager import HandCodedForager, RandomPolicy

    if kind == RANDOM:
        return RandomPolicy(len(world.actions), seed=seed)
    if kind not in (HAND_CODED, HAND_CODED_ENDGAME):
        raise ValueError(f"unknown baseline {kind!r}; baselines: {list(BASELINES)}")
    cfg = world.config
    endgame = world.no_food_distance if kind == HAND_CODED_ENDGAME else None
    return HandCodedForager(world.columns, world.actions, capacity=cfg.capacity,
                            turn_rate=cfg.turn_rate, no_food_distance=endgame)


def run_episode(ep: Episode) -> dict[str, Any]:
    """Run one episode and return its record (a dict of JSON-safe values).

    ``wall_time`` covers building the world and the behavior, the reset and every
    tick; everything else is a function of ``ep`` alone.
    """
    from hfa_marl.controllers import TeamRunner
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.runners import runner_for

    t0 = time.perf_counter()
    team_size = 1  # an ordinary behavior, a baseline: every agent on its own
    world = ForagingWorld(**dict(ep.env_kwargs), n_agents=ep.n_agents,
                          max_cycles=ep.ticks)
    cfg = world.config
    act: Callable[[np.ndarray], np.ndarray]
    if ep.kind in BASELINES:
        policy = baseline_policy(ep.kind, world, seed=_policy_seed(ep.seed))
        policy.reset(ep.n_agents)
        act = policy.act
    else:
        hfa, lib = _rebuild(ep)
        runner = runner_for(hfa, world, bind=dict(ep.bind), library=lib,
                            stochastic=ep.stochastic, team_size=ep.team_size)
        runner.reset(ep.seed)
        act = _all_agents(runner, world)
        if isinstance(runner, TeamRunner):
            team_size = int(runner.team.sizes.max())
    obs = world.reset(ep.seed)
    food = world.food_ledger()["in_patches"]
    for _ in range(ep.ticks):
        obs, _rewards, _, _ = world.step(act(obs))
    deposited = world.food_ledger()["deposited"]
    wall = time.perf_counter() - t0
    return _record(ep, cfg, food, deposited, wall, team_size)


def _record(ep: Episode, cfg: Any, food: int, deposited: int, wall: float,
            team_size: int) -> dict[str, Any]:
    """The record of episode ``ep`` (one place for :func:`run_episode` and
    :func:`run_episodes`)."""
    record: dict[str, Any] = {
        "behavior": ep.behavior,
        "n_agents": ep.n_agents,
        "seed": ep.seed,
        "ticks": ep.ticks,
        "variant": ep.variant,
        "team_size": team_size,
    }
    for key in ep.env_keys:
        record[f"env.{key}"] = _json_safe(getattr(cfg, key))
    record.update({
        "food": int(food),
        "yield": int(deposited),
        "yield_per_agent": deposited / ep.n_agents,
        "wall_time": round(wall, 6),
    })
    return record


class _Stack:
    """The column table of ``k`` copies of a world, one after the other: what a
    group needs to run the agents of ``k`` equal episodes as one batch."""

    def __init__(self, world: Any, k: int) -> None:
        self.columns = world.columns
        self.column_kinds = world.column_kinds
        self.actions = world.actions
        self.n_agents = k * world.n_agents


def _batch_key(ep: Episode) -> tuple | None:
    """Episodes with the same key differ only by seed and can run as one batch
    (None: this one runs on its own)."""
    if ep.kind != "hfa":
        return None
    return (ep.behavior, ep.order, ep.n_agents, ep.variant, ep.ticks, ep.stochastic,
            ep.team_size)


def run_episodes(eps: Sequence[Episode]) -> list[dict[str, Any]]:
    """The records of episodes that differ only by seed (same behavior, agent
    count, env variant and ticks), identical to ``[run_episode(e) for e in eps]``
    except ``wall_time`` (the batch's, shared out evenly).

    The episodes run as one batch: one :class:`~hfa_marl.envs.arenas.ArenaWorld`
    of one arena per episode (each drawing from its own seed exactly what a
    single world would), or, for the options arenas do not support, one world per
    episode; and one group over all their agents, each episode's agents keyed by
    its own seed (per-agent counter-based streams, so an agent draws what it would
    alone). Controllers and baselines run one by one."""
    eps = list(eps)
    if len(eps) < 2 or _batch_key(eps[0]) is None:
        return [run_episode(e) for e in eps]
    first = eps[0]
    if any(_batch_key(e) != _batch_key(first) or e.env_kwargs != first.env_kwargs
           or e.bind != first.bind or e.hierarchy != first.hierarchy
           or e.hfa is not first.hfa for e in eps):
        raise ValueError("run_episodes: the episodes must differ only by seed")
    from hfa_marl.envs.arenas import ArenaWorld, arenas_supported
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.groups import Group
    from hfa_marl.runners import is_controller

    t0 = time.perf_counter()
    n, k = first.n_agents, len(eps)
    one = ForagingWorld(**dict(first.env_kwargs), n_agents=n, max_cycles=first.ticks)
    hfa, lib = _rebuild(first)
    if is_controller(hfa, one, lib):
        return [run_episode(e) for e in eps]
    seeds = [e.seed for e in eps]
    if arenas_supported(one.config) is None:
        # one world of k arenas, stepped together: arena j is episode j's world
        arenas = ArenaWorld(one.config, n_arenas=k)
        group = Group(hfa, arenas, bind=dict(first.bind),
                      stochastic=first.stochastic, library=lib)
        group.reset(seeds=seeds)
        obs = arenas.reset(seeds=seeds)
        food = [led["in_patches"] for led in arenas.ledgers()]
        for _ in range(first.ticks):
            obs = arenas.step(group.act_array(obs))[0]
        wall = (time.perf_counter() - t0) / k
        return [_record(e, one.config, f, led["deposited"], wall, 1)
                for e, f, led in zip(eps, food, arenas.ledgers(), strict=True)]
    worlds = [one] + [ForagingWorld(**dict(first.env_kwargs), n_agents=n,
                                    max_cycles=first.ticks) for _ in eps[1:]]
    group = Group(hfa, _Stack(worlds[0], k), bind=dict(first.bind),
                  stochastic=first.stochastic, library=lib)
    group.reset(seeds=seeds)
    obs = np.empty((k * n, worlds[0].n_columns), dtype=np.float32, order="F")
    for j, (w, e) in enumerate(zip(worlds, eps, strict=True)):
        obs[j * n:(j + 1) * n] = w.reset(e.seed)
    food = [w.food_ledger()["in_patches"] for w in worlds]
    for _ in range(first.ticks):
        acts = group.act_array(obs)
        for j, w in enumerate(worlds):
            obs[j * n:(j + 1) * n] = w.step(acts[j * n:(j + 1) * n])[0]
    wall = (time.perf_counter() - t0) / k
    return [_record(e, w.config, f, w.food_ledger()["deposited"], wall, 1)
            for e, w, f in zip(eps, worlds, food, strict=True)]


def _batches(eps: Sequence[Episode], chunk: int) -> list[list[Episode]]:
    """The episodes in batches of at most ``chunk`` that differ only by seed
    (the others one each)."""
    groups: dict[tuple, list[Episode]] = {}
    out: list[list[Episode]] = []
    for e in eps:
        key = _batch_key(e)
        if key is None:
            out.append([e])
        else:
            groups.setdefault(key, []).append(e)
    for g in groups.values():
        out.extend(g[i:i + chunk] for i in range(0, len(g), chunk))
    return out


# ------------------------------------------------------------------ the batch


def _all_agents(runner: Any, world: Any) -> Callable[[np.ndarray], np.ndarray]:
    """``act(obs)`` for every agent of ``world``: the runner's agents act, any other
    agent idles."""
    idx = np.asarray(runner.indices)
    if len(idx) == world.n_agents and np.array_equal(idx, np.arange(len(idx))):
        return runner.act_array
    actions = np.full(world.n_agents, world.actions.index("idle"), dtype=np.int64)

    def act(obs: np.ndarray) -> np.ndarray:
        actions[idx] = runner.act_array(obs)
        return actions

    return act


def _hierarchy_json(hfa: HFA, library: Callable[[], Mapping[str, HFA]]
                    ) -> tuple[tuple[str, dict], ...] | None:
    """The file form of every HFA the behavior runs (its hierarchy and, for a
    controller, the hierarchies of the behaviors it commands), children first and
    the behavior last; None when some transition is hand-written and has none."""
    from hfa_marl.controllers import parse_command
    from hfa_marl.envs.world import ACTIONS
    from hfa_marl.runners import commands_of

    lib = Library([hfa])
    for name in commands_of(hfa, ((), ACTIONS)):  # a controller: what it commands
        behavior, _ = parse_command(name)
        if behavior in library():
            lib.add(library()[behavior])
    needed = {hfa.name} | hfa.descendant_names()
    for name in list(lib):
        if name != hfa.name:
            needed |= {name} | lib[name].descendant_names()
    order = [n for n in lib.order() if n in needed and n != hfa.name] + [hfa.name]
    try:
        return tuple((name, lib[name].to_json()) for name in order)
    except ValidationError:
        return None


def _as_list(value: Any, what: str) -> list[int]:
    if isinstance(value, int | np.integer):
        return [int(value)]
    try:
        out = [int(v) for v in value]
    except (TypeError, ValueError):
        raise ValueError(
            f"{what} must be an int or a sequence of ints; got {value!r}"
        ) from None
    if not out:
        raise ValueError(f"{what} is empty")
    return out


def _resolve(
    behavior: Behavior, library: Callable[[], Mapping[str, HFA]]
) -> tuple[str, str, HFA | None]:
    """(label, kind, hfa) of one requested behavior."""
    if isinstance(behavior, HFA):
        return behavior.name, "hfa", behavior
    if not isinstance(behavior, str):
        raise ValueError(
            f"a behavior is a library name, an HFA, {HAND_CODED!r} or {RANDOM!r}; "
            f"got {type(behavior).__name__}"
        )
    if behavior in BASELINES:
        return behavior, behavior, None
    lib = library()
    if behavior not in lib:
        raise HFAError(
            f"behavior {behavior!r} is not in the library; known: "
            f"{sorted(lib)} (or the baselines {list(BASELINES)})"
        )
    return behavior, "hfa", lib[behavior]


def episodes(
    behavior: Behavior | Sequence[Behavior],
    *,
    n_agents: int | Iterable[int] = (10,),
    seeds: int | Iterable[int] = range(5),
    ticks: int = 1000,
    env_kwargs: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
    bind: Mapping[str, str] | None = None,
    library: Library | Mapping[str, HFA] | str | Path | None = None,
    stochastic: bool = True,
    team_size: int | None = None,
) -> list[Episode]:
    """The episodes :func:`evaluate` runs, in record order (behavior, n_agents,
    variant, seed). ``seeds=5`` means ``range(5)``."""
    behaviors = list(behavior) if isinstance(behavior, list | tuple) else [behavior]
    counts = sorted(set(_as_list(n_agents, "n_agents")))
    if any(n < 1 for n in counts):
        raise ValueError(f"n_agents must be >= 1; got {counts}")
    seed_list = list(range(seeds)) if isinstance(seeds, int | np.integer) \
        else sorted(set(_as_list(seeds, "seeds")))
    if isinstance(ticks, bool) or not isinstance(ticks, int | np.integer) or ticks < 1:
        raise ValueError(f"ticks must be an int >= 1; got {ticks!r}")
    if env_kwargs is None:
        variants: list[dict[str, Any]] = [{}]
    elif isinstance(env_kwargs, Mapping):
        variants = [dict(env_kwargs)]
    else:
        variants = [dict(v) for v in env_kwargs]
        if not variants:
            raise ValueError("env_kwargs is an empty list of variants")
    keys: list[str] = []
    for v in variants:
        for k in ("n_agents", "max_cycles"):
            if k in v:
                raise ValueError(
                    f"env_kwargs may not set {k!r}: evaluate sets it "
                    f"({'n_agents=' if k == 'n_agents' else 'ticks='})"
                )
        keys.extend(k for k in v if k not in keys)
    _check_variants(variants, counts, int(ticks))
    from hfa_marl.runners import team_rows

    team_rows(1, team_size)  # a bad team_size fails here, not in a worker

    loaded: list[Mapping[str, HFA]] = [library] if isinstance(library, Mapping) else []

    def the_library() -> Mapping[str, HFA]:  # loaded once, when first needed
        if not loaded:
            loaded.append(load_library(library))  # type: ignore[arg-type]
        return loaded[0]

    out: list[Episode] = []
    for b_index, b in enumerate(behaviors):
        label, kind, hfa = _resolve(b, the_library)
        hierarchy: tuple[tuple[str, dict], ...] = ()
        obj = None
        if hfa is not None:
            hier = _hierarchy_json(hfa, the_library)
            if hier is None:
                obj = hfa
            else:
                hierarchy = hier
        for n in counts:
            for vi, v in enumerate(variants):
                for s in seed_list:
                    out.append(Episode(
                        behavior=label, kind=kind, n_agents=n, seed=int(s),
                        ticks=int(ticks), variant=vi, env_kwargs=v,
                        env_keys=tuple(keys), hierarchy=hierarchy, hfa=obj,
                        bind=dict(bind or {}) if kind == "hfa" else {},
                        stochastic=stochastic, order=b_index,
                        team_size=team_size,
                    ))
    return out


def _check_variants(variants: list[dict[str, Any]], counts: Sequence[int],
                    ticks: int) -> None:
    """Fail here, with the world's own message, rather than in a worker; with the
    agent counts asked for (a layout may place agents)."""
    from hfa_marl.envs.config import ForagingConfig

    for i, v in enumerate(variants):
        for n in counts:
            try:
                ForagingConfig.from_kwargs(**v, n_agents=n, max_cycles=max(ticks, 1))
            except TypeError as err:
                raise ValueError(f"env_kwargs[{i}]: {err}") from None


def _picklable(obj: Any) -> bool:
    try:
        pickle.dumps(obj)
    except (pickle.PicklingError, AttributeError, TypeError, ValueError):
        return False
    return True


def default_executor(max_workers: int | None = None) -> ProcessPoolExecutor:
    """A local process pool of ``min(2, cpu count)`` workers (forkserver on POSIX,
    so a parent with threads, e.g. a progress bar or Dask, never forks)."""
    n = max_workers or min(2, os.cpu_count() or 1)
    methods = multiprocessing.get_all_start_methods()
    ctx = multiprocessing.get_context("forkserver" if "forkserver" in methods
                                      else "spawn")
    # no forkserver preload: the server process starts with the working directory
    # first on sys.path, so in a source checkout a preload would import the bare
    # hfa_marl/ folder (which has no envs or analysis); the workers themselves get
    # this process's sys.path and import the installed package
    return ProcessPoolExecutor(max_workers=n, mp_context=ctx)


def _sort_key(r: dict[str, Any], order: int) -> tuple:
    return (order, r["n_agents"], r["variant"], r["seed"])


def evaluate(
    behavior: Behavior | Sequence[Behavior],
    *,
    n_agents: int | Iterable[int] = (10,),
    seeds: int | Iterable[int] = range(5),
    ticks: int = 1000,
    env_kwargs: Mapping[str, Any] | Sequence[Mapping[str, Any]] | None = None,
    bind: Mapping[str, str] | None = None,
    executor: Executor | None = None,
    progress: bool = True,
    library: Library | Mapping[str, HFA] | str | Path | None = None,
    max_workers: int | None = None,
    stochastic: bool = True,
    team_size: int | None = None,
) -> list[dict[str, Any]]:
    """One independent episode per (behavior, n_agents, env variant, seed); one record
    each, sorted by those keys whatever order they finish in.

    ``behavior``: a library name (resolved in ``library``, default the shipped one),
    an :class:`~hfa_marl.HFA`, ``"hand-coded"`` or ``"random"``, or a list of these.
    ``env_kwargs``: :class:`~hfa_marl.envs.ForagingConfig` fields, or a list of such
    dicts (variants; each given key becomes an ``env.<key>`` column). ``bind``
    grounds a parameterized behavior's parameters. A controller (a behavior whose
    actions are commands to a team) runs with its agents split into consecutive
    teams of ``team_size`` (the last one smaller if it must; None: one team of
    all), one controller each; an ordinary behavior ignores ``team_size``, so one
    call can compare both.

    Runs on ``executor`` if given (left running), else on a fresh local process pool
    of ``max_workers`` (default ``min(2, cpu count)``), shut down afterwards;
    ``max_workers=0`` runs in this process. Episodes that cannot be pickled (an HFA
    with hand-written lambda transitions, say) run in this process too when no
    executor is given; with one they raise ``ValueError``. ``progress`` shows a tqdm
    bar on stderr.

    Record fields: ``behavior``, ``n_agents``, ``seed``, ``ticks``, ``variant``,
    ``team_size`` (a controller's largest team; 1 for an ordinary behavior),
    ``env.<key>``..., ``food`` (units in the patches at reset), ``yield`` (units
    deposited at the station: the sum of rewards), ``yield_per_agent``,
    ``wall_time`` (seconds).
    """
    eps = episodes(behavior, n_agents=n_agents, seeds=seeds, ticks=ticks,
                   env_kwargs=env_kwargs, bind=bind, library=library,
                   stochastic=stochastic, team_size=team_size)
    _check_groundable(eps)
    firsts = {(e.order, e.variant): e for e in reversed(eps)}.values()
    stuck = next((e for e in firsts if not _picklable(e)), None)
    if stuck is not None and executor is not None:
        raise ValueError(
            f"the episodes of {stuck.behavior!r} (env variant {stuck.variant}) cannot "
            "be sent to other processes: hand-written transitions must be top-level "
            "functions and env_kwargs plain values; or evaluate without an executor "
            "(max_workers=0)"
        )
    local = max_workers == 0 or stuck is not None
    from tqdm.auto import tqdm

    label = ", ".join(dict.fromkeys(e.behavior for e in eps))
    bar = tqdm(total=len(eps), desc=f"evaluate {label}", unit="episode",
               file=sys.stderr, disable=not progress, leave=False)
    records: list[tuple[int, dict[str, Any]]] = []
    try:
        if local:
            # episodes that differ only by seed decide as one batch (run_episodes)
            for batch in _batches(eps, 64):
                records.extend((batch[0].order, r) for r in run_episodes(batch))
                bar.update(len(batch))
        else:
            pool = executor if executor is not None else default_executor(max_workers)
            try:
                # batches of episodes that differ only by seed (run_episodes),
                # small enough to keep every worker busy; the others one each
                chunk = max(1, min(64, math.ceil(len(eps) / 8)))
                futures: dict[Future, list[Episode]] = {
                    (pool.submit(run_episode, b[0]) if len(b) == 1
                     else pool.submit(run_episodes, b)): b
                    for b in _batches(eps, chunk)}
                failed: list[tuple[Episode, BaseException]] = []
                for fut in as_completed(futures):
                    try:
                        rec = fut.result()
                    except Exception as err:
                        if not _worker_died(err):
                            raise
                        # keep the others
                        failed.extend((e, err) for e in futures[fut])
                        continue
                    batch = futures[fut]
                    records.extend((batch[0].order, r) for r in
                                   ([rec] if len(batch) == 1 else rec))
                    bar.update(len(batch))
                if failed:
                    failed.sort(key=lambda p: (p[0].order, p[0].n_agents,
                                               str(p[0].variant), p[0].seed))
                    records.sort(key=lambda pair: _sort_key(pair[1], pair[0]))
                    raise EvaluationError(_died_message(failed, len(records),
                                                        len(eps)),
                                          [r for _, r in records],
                                          [e for e, _ in failed]) from failed[0][1]
            finally:
                if executor is None:
                    pool.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()
    records.sort(key=lambda pair: _sort_key(pair[1], pair[0]))
    return [r for _, r in records]


class EvaluationError(HFAError, RuntimeError):
    """Episodes were lost with the workers running them (a process-pool worker
    killed or out of memory, Dask workers that kept dying). ``records``: the
    records of the episodes that finished, sorted as :func:`evaluate` sorts them;
    ``failed``: the :class:`Episode` objects that did not finish."""

    def __init__(self, message: str, records: list[dict[str, Any]],
                 failed: list[Episode]):
        super().__init__(message)
        self.records = records
        self.failed = failed


#: exceptions (by class name) that mean a worker died, not that an episode failed
_DEATHS = {"KilledWorker", "CommClosedError", "FutureCancelledError",
           "CancelledError", "BrokenProcessPool", "BrokenExecutor"}


def _worker_died(err: BaseException) -> bool:
    return isinstance(err, BrokenProcessPool) or any(
        k.__name__ in _DEATHS for k in type(err).__mro__)


def _main_guard_missing() -> bool:
    """Whether ``__main__`` is a script without an ``if __name__ == "__main__"``
    guard (process-pool workers import it, and would start pools of their own)."""
    main = sys.modules.get("__main__")
    path = getattr(main, "__file__", None)
    if not path:
        return False
    try:
        source = Path(path).read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    return "__main__" not in source


def _died_message(failed: list[tuple[Episode, BaseException]], done: int,
                  total: int) -> str:
    ep, err = failed[0]
    what = (f"{ep.behavior} on {ep.n_agents} agents, seed {ep.seed}"
            + (f", env variant {ep.variant}" if ep.variant else ""))
    kept = f"{done} of {total} episodes finished (their records are kept)"
    lost = f"{len(failed)} episode{'s' if len(failed) != 1 else ''} lost"
    if isinstance(err, BrokenProcessPool):
        if _main_guard_missing():
            return (f"the process pool's workers died ({lost}; {kept}): a script "
                    "that calls evaluate() at top level needs the "
                    "`if __name__ == \"__main__\":` guard (workers import it), or "
                    "pass max_workers=0 to run in this process")
        return (f"a process-pool worker died running {what} (killed, out of "
                f"memory or crashed); {lost}, {kept}")
    detail = " ".join(str(err).split())[:200]
    return (f"the workers running {what} kept dying ({type(err).__name__}"
            + (f": {detail}" if detail else "") + f"); {lost}, {kept}")


def _check_groundable(eps: list[Episode]) -> None:
    """Ground each HFA once here, so a bad binding fails fast with its message."""
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.runners import runner_for

    seen: set[tuple] = set()
    for e in eps:
        if e.kind != "hfa":
            continue
        key = (e.order, e.variant)
        if key in seen:
            continue
        seen.add(key)
        world = ForagingWorld(**dict(e.env_kwargs), n_agents=e.n_agents, max_cycles=1)
        hfa, lib = _rebuild(e)
        runner_for(hfa, world, bind=dict(e.bind), library=lib, stochastic=e.stochastic)
