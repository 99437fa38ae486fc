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
behavior's actions for all agents at once (a :class:`~hfa_marl.Group` for an HFA, the
hand-coded forager or the random policy for the baselines).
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
    "episodes",
    "evaluate",
    "run_episode",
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


# ------------------------------------------------------------------ one episode


def _rebuild(ep: Episode) -> HFA:
    if ep.hfa is not None:
        return ep.hfa
    built: dict[str, HFA] = {}
    for name, data in ep.hierarchy:
        built[name] = HFA.from_json(data, built)
    return built[ep.hierarchy[-1][0]]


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
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.groups import Group

    t0 = time.perf_counter()
    world = ForagingWorld(**dict(ep.env_kwargs), n_agents=ep.n_agents,
                          max_cycles=ep.ticks)
    cfg = world.config
    act: Callable[[np.ndarray], np.ndarray]
    if ep.kind in BASELINES:
        policy = baseline_policy(ep.kind, world, seed=_policy_seed(ep.seed))
        policy.reset(ep.n_agents)
        act = policy.act
    else:
        group = Group(_rebuild(ep), world, bind=dict(ep.bind), stochastic=ep.stochastic)
        group.reset(ep.seed)
        act = group.act_array
    obs = world.reset(ep.seed)
    food = world.food_ledger()["in_patches"]
    for _ in range(ep.ticks):
        obs, _rewards, _, _ = world.step(act(obs))
    deposited = world.food_ledger()["deposited"]
    wall = time.perf_counter() - t0
    record: dict[str, Any] = {
        "behavior": ep.behavior,
        "n_agents": ep.n_agents,
        "seed": ep.seed,
        "ticks": ep.ticks,
        "variant": ep.variant,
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


# ------------------------------------------------------------------ the batch


def _hierarchy_json(hfa: HFA) -> tuple[tuple[str, dict], ...] | None:
    """The file form of every HFA of the hierarchy, children first; None when some
    transition is hand-written and has none."""
    lib = Library([hfa])
    try:
        return tuple((name, lib[name].to_json()) for name in _order(lib, hfa))
    except ValidationError:
        return None


def _order(lib: Library, hfa: HFA) -> list[str]:
    """The root's hierarchy only, each child before its parents, root last."""
    needed = {hfa.name} | hfa.descendant_names()
    return [n for n in lib.order() if n in needed]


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
    behavior: Behavior, library: Library | Mapping[str, HFA] | str | Path | None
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
    lib = library if isinstance(library, Mapping) else load_library(library)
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

    out: list[Episode] = []
    for b_index, b in enumerate(behaviors):
        label, kind, hfa = _resolve(b, library)
        hierarchy: tuple[tuple[str, dict], ...] = ()
        obj = None
        if hfa is not None:
            hier = _hierarchy_json(hfa)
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
    if "forkserver" in methods:
        ctx.set_forkserver_preload(["hfa_marl.analysis.evaluate", "hfa_marl.envs"])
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
) -> list[dict[str, Any]]:
    """One independent episode per (behavior, n_agents, env variant, seed); one record
    each, sorted by those keys whatever order they finish in.

    ``behavior``: a library name (resolved in ``library``, default the shipped one),
    an :class:`~hfa_marl.HFA`, ``"hand-coded"`` or ``"random"``, or a list of these.
    ``env_kwargs``: :class:`~hfa_marl.envs.ForagingConfig` fields, or a list of such
    dicts (variants; each given key becomes an ``env.<key>`` column). ``bind``
    grounds a parameterized behavior's parameters.

    Runs on ``executor`` if given (left running), else on a fresh local process pool
    of ``max_workers`` (default ``min(2, cpu count)``), shut down afterwards;
    ``max_workers=0`` runs in this process. Episodes that cannot be pickled (an HFA
    with hand-written lambda transitions, say) run in this process too when no
    executor is given; with one they raise ``ValueError``. ``progress`` shows a tqdm
    bar on stderr.

    Record fields: ``behavior``, ``n_agents``, ``seed``, ``ticks``, ``variant``,
    ``env.<key>``..., ``food`` (units in the patches at reset), ``yield`` (units
    deposited at the station: the sum of rewards), ``yield_per_agent``,
    ``wall_time`` (seconds).
    """
    eps = episodes(behavior, n_agents=n_agents, seeds=seeds, ticks=ticks,
                   env_kwargs=env_kwargs, bind=bind, library=library,
                   stochastic=stochastic)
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
            for e in eps:
                records.append((e.order, run_episode(e)))
                bar.update(1)
        else:
            pool = executor if executor is not None else default_executor(max_workers)
            try:
                futures: dict[Future, Episode] = {pool.submit(run_episode, e): e
                                                  for e in eps}
                for fut in as_completed(futures):
                    try:
                        rec = fut.result()
                    except BrokenProcessPool as err:
                        raise HFAError(
                            "the process pool's workers died; a script that calls "
                            "evaluate() at top level needs the "
                            "`if __name__ == \"__main__\":` guard (workers import it), "
                            "or pass max_workers=0 to run in this process"
                        ) from err
                    records.append((futures[fut].order, rec))
                    bar.update(1)
            finally:
                if executor is None:
                    pool.shutdown(wait=True, cancel_futures=True)
    finally:
        bar.close()
    records.sort(key=lambda pair: _sort_key(pair[1], pair[0]))
    return [r for _, r in records]


def _check_groundable(eps: list[Episode]) -> None:
    """Ground each HFA once here, so a bad binding fails fast with its message."""
    from hfa_marl.envs.world import ForagingWorld
    from hfa_marl.vectorized import VectorRuntime

    seen: set[tuple] = set()
    for e in eps:
        if e.kind != "hfa":
            continue
        key = (e.order, e.variant)
        if key in seen:
            continue
        seen.add(key)
        world = ForagingWorld(**dict(e.env_kwargs), n_agents=e.n_agents, max_cycles=1)
        VectorRuntime(_rebuild(e), world, bind=dict(e.bind), stochastic=e.stochastic)
