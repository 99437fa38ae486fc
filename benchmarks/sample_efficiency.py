"""Sample efficiency: yield of the learned forage hierarchy relative to the hand-coded
forager as the demonstration grows, beside two flat baselines trained on the same
demonstrations.

For each budget (episodes per behavior, :class:`~hfa_marl.envs.lessons.Budget`,
from tiny to the default ``Budget()``) the curriculum of
``train_forage_hierarchy(seed, budget=...)`` is run (``forage_curriculum``, which
also hands back its lessons: go-to, then harvest and deposit on the learned go-to,
then forage on them, with the scripted demonstrators); its examples are counted over
the four sessions (``len(session.examples)``). Three
learners are then evaluated on the same 20 held-out layouts:

* **hierarchy**: the learned ``forage`` (with its learned children), run by a
  vectorized :class:`~hfa_marl.Group`, stochastic leaves.
* **flat HFA**: one HFA whose states are the five atomic behaviors (forward,
  rotate-left, rotate-right, load-food, unload-food) and whose features are all the
  task world's columns (the 12 of the default world, each with its kind from
  ``world.column_kinds``).
* **BC** (plain behavior cloning): one C4.5 tree (:class:`~hfa_marl.tree.DecisionTree`)
  from the same 12 columns to the atomic action, fit on every tick of every
  demonstration episode, run as ``act(obs) = tree.predict(obs)``; reported with
  stochastic leaves (as the HFAs) and with plurality leaves.

The flat baselines see exactly the demonstrations the hierarchy was trained from:
while the four sessions record, a thin recorder (a ``TrainingSession`` subclass put in
place of the class the curriculum instantiates, for the duration of the call) keeps,
for every tick of every episode, the agent's full observation row (every column of
that episode's world) and the atomic action the session sent to the world. That
action is what the demonstrated hierarchy did: the demonstrator's choice at the
session's own level and, below it, the already-learned children (in the harvest,
deposit and forage sessions the go-to steering comes from the learned go-to). The
tick streams are then

* for BC: stacked; each row keeps the 12 task columns by name (the go-to episodes run
  in a world with one waypoint and no food; their waypoint columns are dropped and
  their food columns read the no-food sentinel, so the flat learners see those
  episodes as steering toward an invisible target: the reuse of go-to(A) under other
  bindings is exactly what a flat learner cannot do); the label is the action,
  ``idle`` included (start and done ticks perform it).
* for the flat HFA: replayed tick by tick through a ``TrainingSession`` over the
  atomic behaviors, pressing the recorded action as the choice whenever it differs
  from the current state (an ``idle`` tick presses nothing: the flat HFA has no idle
  state and stays where it is). So the examples are made by the session's own
  recording rule: on a change from ``S_i`` to ``S_j`` with features ``f`` (the row
  the transition read), ``<S_i, f, S_j>`` and the default ``<S_j, f, S_j>``.

All three learners use the session's C4.5 settings (min_leaf 1, confidence 0.25,
pruning).

Evaluation: seeds 10_000..10_019, default world (``ForagingConfig()``: 6 patches of
20 units) with 10 agents, 1000 ticks; yield is the food deposited, summed over the 20
layouts, relative to the hand-coded forager's on the same layouts (the ratio of
totals). Each layout has its own ``ForagingWorld``; the policies decide for all
20 x 10 agents in one batched call per tick. A world whose food is all deposited
stops being stepped (its yield can no longer change). Because the hand-coded forager
clears every layout well within 1000 ticks, the 1000-tick ratio saturates at 1.0 for
anything that finishes; the ratio after 250 ticks (before any layout is cleared)
shows speed and is printed beside it in brackets. The hand-coded forager is the
project's baseline (``analysis/evaluate.py`` builds it the same way), with its
empty-world rule (``no_food_distance``: once no food is left, a partial load is
deposited). The demonstrated harvest has no such rule (it loads until full), so food
an agent carries when the last patch empties is never deposited; the script prints
those stranded units and the hand-coded forager's own yield without the rule, the
ceiling of any harvest-until-full forager on these layouts.

Target: the hierarchy reaches 95% with at most 200 examples in all.

Run: ``python benchmarks/sample_efficiency.py`` (``--quick`` for a smoke run).
:func:`run` is the reusable entry point (``error_rate=`` and ``refine=`` are there for
a noisy demonstrator with corrections or unlearning).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol
from unittest import mock

import _common
import numpy as np

from hfa_marl.envs import ForagingConfig, ForagingWorld, HandCodedForager
from hfa_marl.envs import lessons as curriculum
from hfa_marl.envs.lessons import Budget
from hfa_marl.groups import Group
from hfa_marl.library import Library
from hfa_marl.model import HFA
from hfa_marl.training import TrainingSession
from hfa_marl.tree import DecisionTree

EVAL_SEEDS = tuple(range(10_000, 10_020))
N_AGENTS = 10
TICKS = 1000
EARLY = 250  # second checkpoint: before the hand-coded forager clears any layout
ATOMIC = ("forward", "rotate-left", "rotate-right", "load-food", "unload-food")
TARGET_YIELD, TARGET_EXAMPLES = 0.95, 200

#: From tiny to the default Budget() (go_to, harvest, deposit, forage episodes); five
#: budgets keep the run within about three minutes on a shared two-core machine (the
#: 20 x 1000 ticks of every evaluation, one world step per layout, dominate).
BUDGETS = (
    Budget(go_to=1, harvest=1, deposit=1, forage=1),
    Budget(go_to=3, harvest=3, deposit=2, forage=1),
    Budget(go_to=5, harvest=4, deposit=3, forage=1),
    Budget(go_to=7, harvest=6, deposit=4, forage=2),
    Budget(),
)
QUICK_BUDGETS = (BUDGETS[0], BUDGETS[2], BUDGETS[-1])


# ------------------------------------------------------------- demonstrations


@dataclass
class Stream:
    """One demonstrated episode, tick by tick: what the agent saw and did."""

    session: str
    episode: int
    columns: tuple[str, ...]
    actions_table: tuple[str, ...]
    rows: list[np.ndarray] = field(default_factory=list)  # full observation rows
    actions: list[int] = field(default_factory=list)  # action index sent each tick


class _Recorder(TrainingSession):
    """A TrainingSession that also keeps every tick of every episode."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.streams: list[Stream] = []

    def start(self, env: object, agent: str | int = 0, bind=None, **kw: Any) -> None:
        super().start(env, agent, bind=bind, **kw)
        self.streams.append(Stream(self.name, self.episode, tuple(self.columns),
                                   tuple(self.actions)))

    def act(self, obs_row, choice=None) -> int:
        action = super().act(obs_row, choice)
        s = self.streams[-1]
        s.rows.append(np.array(obs_row, dtype=np.float64))
        s.actions.append(int(action))
        return action


@dataclass
class Demonstration:
    """One curriculum run: its lessons (each holds its session and demonstrator),
    the library trained from them, and every demonstrated tick."""

    budget: Budget
    seed: int
    error_rate: float
    lessons: dict[str, curriculum.Lesson]
    library: Library
    streams: list[Stream]

    @property
    def sessions(self) -> dict[str, TrainingSession]:
        return {k: lesson.session for k, lesson in self.lessons.items()}

    @property
    def episodes(self) -> int:
        return sum(dataclasses.astuple(self.budget))

    @property
    def examples(self) -> int:
        return sum(len(s.examples) for s in self.sessions.values())

    @property
    def ticks(self) -> int:
        return sum(len(s.actions) for s in self.streams)


def demonstrate(budget: Budget, seed: int = 0, *, error_rate: float = 0.0,
                config: ForagingConfig | None = None) -> Demonstration:
    """The curriculum of ``train_forage_hierarchy(seed, budget=budget)``
    (``forage_curriculum``), keeping its lessons and every demonstrated tick."""
    with mock.patch.object(curriculum, "TrainingSession", _Recorder):
        lib, lessons = curriculum.forage_curriculum(
            seed, budget=budget, error_rate=error_rate, config=config)
    streams = [st for lesson in lessons.values()
               for st in lesson.session.streams]  # type: ignore[attr-defined]
    return Demonstration(budget, seed, error_rate, dict(lessons), lib, streams)


# ------------------------------------------------------------- flat baselines


def task_schema(
    config: ForagingConfig | None = None,
) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """Columns and their kinds of the task (evaluation) world."""
    w = ForagingWorld(config or ForagingConfig())
    return w.columns, w.column_kinds


def train_flat_hfa(demo: Demonstration, columns: Sequence[str], kinds: Sequence[str],
                   seed: int = 0) -> tuple[HFA, TrainingSession, int]:
    """One HFA over the atomic behaviors with all task columns as features, from the
    demonstration's tick streams replayed through a TrainingSession. Returns the HFA,
    the session and the number of ticks whose action the replay did not reproduce
    (``idle`` ticks, which the flat HFA has no state for)."""
    features = list(zip(columns, kinds, strict=True))
    flat = TrainingSession("flat-forage", list(ATOMIC), features, seed=seed,
                           description="flat baseline")
    missed = 0
    for st in demo.streams:
        flat.start((st.columns, st.actions_table))
        for row, a in zip(st.rows, st.actions, strict=True):
            name = st.actions_table[a]
            choice = name if name in ATOMIC and name != flat.current else None
            missed += flat.act(row, choice) != a
        flat.end_episode()
    return flat.train(), flat, missed


def bc_data(
    demo: Demonstration, columns: Sequence[str]
) -> tuple[np.ndarray, np.ndarray]:
    """Every demonstrated tick: the task columns (by name) and the action index in the
    task world's action order."""
    xs, ys = [], []
    for st in demo.streams:
        pos = [st.columns.index(c) for c in columns]
        xs.append(np.asarray(st.rows)[:, pos])
        ys.extend(ForagingWorld.actions.index(st.actions_table[a]) for a in st.actions)
    return np.concatenate(xs), np.asarray(ys, dtype=np.int64)


def train_bc(x: np.ndarray, y: np.ndarray, kinds: Sequence[str], *, stochastic: bool,
             seed: int = 0) -> DecisionTree:
    return DecisionTree(kinds=list(kinds), stochastic=stochastic, min_leaf=1,
                        confidence=0.25, prune=True, random_state=seed).fit(x, y)


# ------------------------------------------------------------------ policies


class Policy(Protocol):
    #: True when actions are a fixed function of the current observation (no
    #: memory, no randomness): then a world whose state stops changing is frozen
    #: for good, and :func:`evaluate` stops stepping it.
    memoryless: bool

    def reset(self, n_agents: int, seed: int) -> None: ...
    def act(self, obs: np.ndarray) -> np.ndarray: ...


class GroupPolicy:
    """An HFA run by a vectorized Group over all evaluation agents at once."""

    memoryless = False

    def __init__(self, hfa: HFA, stochastic: bool = True):
        self.hfa, self.stochastic = hfa, stochastic

    def reset(self, n_agents: int, seed: int) -> None:
        self.group = Group(self.hfa, ForagingWorld(n_agents=n_agents),
                           stochastic=self.stochastic)
        self.group.reset(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.group.act_array(obs)


class TreePolicy:
    """Behavior cloning: ``act(obs) = tree.predict(obs)``."""

    def __init__(self, tree: DecisionTree):
        self.tree = tree
        self.memoryless = not tree.stochastic

    def reset(self, n_agents: int, seed: int) -> None:
        self.tree.rng_ = np.random.default_rng(seed)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.tree.predict(obs).astype(np.intp)


class HandCodedPolicy:
    """The hand-coded forager; ``empty_world_rule=False`` drops its rule of
    depositing a partial load once no food is left (harvest until full, as the
    demonstrated harvest does)."""

    memoryless = False  # its harvest/deposit mode is memory

    def __init__(self, config: ForagingConfig, empty_world_rule: bool = True):
        w = ForagingWorld(config)
        self.forager = HandCodedForager(
            w.columns, w.actions, config.capacity, turn_rate=config.turn_rate,
            no_food_distance=w.no_food_distance if empty_world_rule else None)

    def reset(self, n_agents: int, seed: int) -> None:
        self.forager.reset(n_agents)

    def act(self, obs: np.ndarray) -> np.ndarray:
        return self.forager.act(obs)


# ---------------------------------------------------------------- evaluation


@dataclass
class Yield:
    """Food deposited per layout, after ``EARLY`` ticks and at the end, and food
    still carried by the agents at the end."""

    early: np.ndarray
    final: np.ndarray
    carried: np.ndarray

    def relative(self, base: Yield) -> tuple[float, float]:
        return (float(self.final.sum() / base.final.sum()),
                float(self.early.sum() / base.early.sum()))


def evaluate(policy: Policy, layouts: Sequence[int] = EVAL_SEEDS, *,
             n_agents: int = N_AGENTS, ticks: int = TICKS, early: int = EARLY,
             config: ForagingConfig | None = None, seed: int = 0) -> Yield:
    """Run ``policy`` on every layout (one world each, all decided in one batch).

    A world stops being stepped once its yield cannot change: all its food is
    deposited, or (for a memoryless policy) its state did not change in a tick."""
    cfg = dataclasses.replace(config or ForagingConfig(), n_agents=n_agents,
                              max_cycles=max(ticks, 1))
    worlds = [ForagingWorld(cfg) for _ in layouts]
    obs = np.concatenate([w.reset(s) for w, s in zip(worlds, layouts, strict=True)])
    policy.reset(len(obs), seed)
    got = np.zeros(len(worlds))
    at_early = np.zeros(len(worlds))
    live = list(range(len(worlds)))
    before = [_state(w) for w in worlds] if policy.memoryless else []
    for t in range(1, ticks + 1):
        act = policy.act(obs)
        still = []
        for i in live:
            sl = slice(i * n_agents, (i + 1) * n_agents)
            w = worlds[i]
            o, r, *_ = w.step(act[sl])
            obs[sl] = o
            got[i] += float(r.sum())
            if not (w.patch_amounts.sum() or w.stored.sum()):
                continue  # every unit deposited: the yield is final
            if policy.memoryless:
                now = _state(w)
                if all(np.array_equal(a, b) for a, b in zip(now, before[i],
                                                             strict=True)):
                    continue  # same state, same actions, forever
                before[i] = now
            still.append(i)
        live = still
        if t == early:
            at_early[:] = got
        if not live:
            if t < early:
                at_early[:] = got
            break
    carried = np.array([float(w.stored.sum()) for w in worlds])
    return Yield(at_early, got, carried)


def _state(w: ForagingWorld) -> tuple[np.ndarray, ...]:
    """Everything that changes in a world with ``regrowth`` 0."""
    return (w.positions.copy(), w.headings.copy(), w.stored.copy(),
            w.patch_amounts.copy())


# ----------------------------------------------------------------------- run


@dataclass
class Result:
    budget: Budget
    episodes: int
    examples: int
    examples_by: dict[str, int]
    bc_ticks: int
    flat_examples: int
    flat_missed: int
    #: name -> (relative yield at the end, relative yield after EARLY ticks)
    relative: dict[str, tuple[float, float]]
    #: name -> food units still carried at the end (never deposited)
    stranded: dict[str, float]
    seconds: float


LEARNERS = ("hierarchy", "flat HFA", "BC stochastic", "BC plurality")


def run(
    budgets: Sequence[Budget] = BUDGETS, *, seed: int = 0, error_rate: float = 0.0,
    layouts: Sequence[int] = EVAL_SEEDS, n_agents: int = N_AGENTS, ticks: int = TICKS,
    refine: Callable[[Demonstration], Library] | None = None,
    progress: Callable[[str], None] | None = None,
) -> tuple[list[Result], dict[str, Yield]]:
    """Demonstrate at every budget, train the three learners from the same
    demonstrations, evaluate them against the hand-coded forager.

    ``error_rate`` goes to every scripted demonstrator (wrong key presses, corrected
    on later ticks, as a person would). ``refine(demo)``, if given, returns the
    library to evaluate instead of ``demo.library``: the place for corrections while
    the learned HFA runs, or unlearning, on ``demo.lessons``, e.g.
    ``refine=lambda d: curriculum.correct_hierarchy(d.lessons, 40, unlearn=True)[0]``.
    The flat baselines are always trained from ``demo.streams`` (the demonstration
    as first recorded, mistakes included).
    """
    say = progress or (lambda _msg: None)
    cfg = ForagingConfig()
    columns, kinds = task_schema(cfg)
    ev = {"layouts": layouts, "n_agents": n_agents, "ticks": ticks, "config": cfg,
          "seed": seed}
    base = evaluate(HandCodedPolicy(cfg), **ev)
    say(f"hand-coded forager: {base.final.sum():.0f} units in {ticks} ticks, "
        f"{base.early.sum():.0f} after {EARLY}, over {len(layouts)} layouts")
    no_rule = evaluate(HandCodedPolicy(cfg, empty_world_rule=False), **ev)
    say(f"hand-coded without its empty-world rule: {no_rule.final.sum():.0f} units "
        f"({no_rule.final.sum() / base.final.sum():.3f} relative), "
        f"{no_rule.carried.sum():.0f} stranded")
    results = []
    for b in budgets:
        t0 = time.perf_counter()
        demo = demonstrate(b, seed, error_rate=error_rate)
        lib = refine(demo) if refine is not None else demo.library
        flat, flat_session, missed = train_flat_hfa(demo, columns, kinds, seed)
        x, y = bc_data(demo, columns)
        policies = {
            "hierarchy": GroupPolicy(lib["forage"]),
            "flat HFA": GroupPolicy(flat),
            "BC stochastic": TreePolicy(train_bc(x, y, kinds, stochastic=True,
                                                 seed=seed)),
            "BC plurality": TreePolicy(train_bc(x, y, kinds, stochastic=False,
                                                seed=seed)),
        }
        got = {k: evaluate(p, **ev) for k, p in policies.items()}
        r = Result(b, demo.episodes, demo.examples,
                   {k: len(s.examples) for k, s in demo.sessions.items()},
                   len(y), len(flat_session.examples), missed,
                   {k: v.relative(base) for k, v in got.items()},
                   {k: float(v.carried.sum()) for k, v in got.items()},
                   time.perf_counter() - t0)
        rel = r.relative
        results.append(r)
        say(f"{_budget(b)}: {r.examples} examples, hierarchy "
            f"{rel['hierarchy'][0]:.3f}, {r.seconds:.1f} s")
    return results, {"hand-coded": base, "hand-coded, no empty-world rule": no_rule}


def _budget(b: Budget) -> str:
    return f"{b.go_to}/{b.harvest}/{b.deposit}/{b.forage}"


def _cell(v: tuple[float, float]) -> str:
    return f"{v[0]:.3f} ({v[1]:.2f})"


def report(results: list[Result], refs: dict[str, Yield]) -> bool:
    base = refs["hand-coded"]
    ceiling = refs["hand-coded, no empty-world rule"].final.sum() / base.final.sum()
    print(f"\n{'budget g/h/d/f':>14s} {'episodes':>8s} {'examples':>8s} "
          + " ".join(f"{k:>13s}" for k in LEARNERS)
          + f" {'stranded':>8s} {'BC ticks':>8s} {'flat ex.':>8s}")
    for r in results:
        print(f"{_budget(r.budget):>14s} {r.episodes:>8d} {r.examples:>8d} "
              + " ".join(f"{_cell(r.relative[k]):>13s}" for k in LEARNERS)
              + f" {r.stranded['hierarchy']:>8.0f} {r.bc_ticks:>8d} "
              f"{r.flat_examples:>8d}")
    print(f"(yield relative to the hand-coded forager after {TICKS} ticks, after "
          f"{EARLY} in brackets; examples = hierarchy's, summed over go-to/harvest/"
          "deposit/forage; stranded = units the hierarchy's agents still carried at "
          "the end; BC ticks = rows BC was fit on; flat ex. = the flat HFA's "
          "examples)")
    print(f"ceiling of a harvest-until-full forager (the hand-coded one without its "
          f"empty-world rule): {ceiling:.3f}")
    print("examples per session: " + "; ".join(
        f"{_budget(r.budget)}: "
        + ", ".join(f"{k} {v}" for k, v in r.examples_by.items())
        for r in results))
    print("ticks the flat replay could not reproduce (idle ticks; no idle state): "
          + ", ".join(f"{r.flat_missed}/{r.bc_ticks}" for r in results))

    hits = [r for r in results if r.examples <= TARGET_EXAMPLES
            and r.relative["hierarchy"][0] >= TARGET_YIELD]
    print()
    if hits:
        r = min(hits, key=lambda r: r.examples)
        print(f"Target (hierarchy >= {TARGET_YIELD:.0%} with <= {TARGET_EXAMPLES} "
              f"examples): met at budget {_budget(r.budget)}, {r.examples} examples, "
              f"{r.episodes} episodes: {r.relative['hierarchy'][0]:.3f} "
              f"({r.relative['hierarchy'][1]:.3f} after {EARLY} ticks).")
    else:
        within = [r for r in results if r.examples <= TARGET_EXAMPLES]
        print(f"Target (hierarchy >= {TARGET_YIELD:.0%} with <= {TARGET_EXAMPLES} "
              "examples): NOT met.")
        r = max(within, key=lambda r: r.examples) if within else None
        if r is not None:
            print(f"The largest budget within {TARGET_EXAMPLES} examples is "
                  f"{_budget(r.budget)} ({r.examples} examples): hierarchy "
                  f"{r.relative['hierarchy'][0]:.3f}.")
    if r is not None:
        print(f"At that budget the baselines reach: flat HFA "
              f"{_cell(r.relative['flat HFA'])}, BC stochastic "
              f"{_cell(r.relative['BC stochastic'])}, BC plurality "
              f"{_cell(r.relative['BC plurality'])}; BC was given {r.bc_ticks} "
              f"ticks, the flat HFA made {r.flat_examples} examples from them.")

    print()
    print("| budget (go-to/harvest/deposit/forage) | episodes | examples | hierarchy "
          "| flat HFA | BC (stochastic) | BC (plurality) | BC ticks |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|")
    for q in results:
        print(f"| {_budget(q.budget)} | {q.episodes} | {q.examples} | "
              + " | ".join(_cell(q.relative[k]) for k in LEARNERS)
              + f" | {q.bc_ticks} |")
    print(f"\nYield relative to the hand-coded forager ({base.final.sum():.0f} units), "
          f"{len(EVAL_SEEDS)} held-out layouts x {N_AGENTS} agents, {TICKS} ticks "
          f"(after {EARLY} ticks in brackets); a harvest-until-full forager's "
          f"ceiling is {ceiling:.3f}.")
    return bool(hits)


# ---------------------------------------------------------------- corrections

CORRECTION_BUDGETS = (10, 20, 30, 45, 60)


def corrections(seed: int = 0, *, error_rate: float = 0.15,
                budgets: Sequence[int] = CORRECTION_BUDGETS,
                progress: Callable[[str], None] | None = None) -> bool:
    """The trainer's loop with mistakes in it: demonstrate the forage hierarchy
    (default budget) with a demonstrator that presses a wrong key ``error_rate`` of
    the time, then let each learned behavior run while an error-free trainer corrects
    it (bottom-up, the budget shared out evenly; see ``correct_hierarchy``), with
    plain correction (examples added) or with unlearning (the examples behind each
    corrected decision found and removed). Yield is relative to the hand-coded
    forager on the held-out layouts; the target is that unlearning recovers 90% of a
    mistake-free demonstration's yield with fewer corrections than plain correction
    needs."""
    say = progress or (lambda _msg: None)
    cfg = ForagingConfig()
    ev = {"layouts": EVAL_SEEDS, "n_agents": N_AGENTS, "ticks": TICKS, "config": cfg,
          "seed": seed}
    base = evaluate(HandCodedPolicy(cfg), **ev)
    clean_lib, _ = curriculum.forage_curriculum(seed)
    clean = evaluate(GroupPolicy(clean_lib["forage"]), **ev).relative(base)[0]
    say(f"mistake-free demonstration: {clean:.3f}")
    noisy_lib, _ = curriculum.forage_curriculum(seed, error_rate=error_rate)
    noisy = evaluate(GroupPolicy(noisy_lib["forage"]), **ev).relative(base)[0]
    say(f"{error_rate:.0%} wrong presses, no corrections: {noisy:.3f}")
    rows: dict[tuple[int, bool], tuple[int, float, int, int]] = {}
    for n in budgets:
        for unlearn in (False, True):
            _, lessons = curriculum.forage_curriculum(seed, error_rate=error_rate)
            lib, made = curriculum.correct_hierarchy(lessons, n, unlearn=unlearn,
                                                     seed=seed)
            cs = [c for les in lessons.values() for c in les.session.corrections]
            rel = evaluate(GroupPolicy(lib["forage"]), **ev).relative(base)[0]
            rows[n, unlearn] = (made, rel, sum(c.kind == "noise" for c in cs),
                                sum(len(c.removed) for c in cs))
            say(f"{n} corrections, {'unlearning' if unlearn else 'plain'}: made "
                f"{made}, yield {rel:.3f}")
    goal = 0.9 * clean
    need = {u: next((rows[n, u][0] for n in budgets if rows[n, u][1] >= goal), None)
            for u in (False, True)}
    print(f"\nCorrections with a {error_rate:.0%}-error demonstrator, training seed "
          f"{seed} (yield relative to the hand-coded forager, {len(EVAL_SEEDS)} "
          f"held-out layouts x {N_AGENTS} agents, {TICKS} ticks)\n")
    print("| corrections (budget) | plain: made | plain: yield | unlearning: made | "
          "unlearning: yield | found noise | examples removed |")
    print("|---:|---:|---:|---:|---:|---:|---:|")
    print(f"| mistake-free demonstration | | {clean:.3f} | | {clean:.3f} | | |")
    print(f"| 0 | 0 | {noisy:.3f} | 0 | {noisy:.3f} | | |")
    for n in budgets:
        pm, pr, _, _ = rows[n, False]
        um, ur, noise, removed = rows[n, True]
        print(f"| {n} | {pm} | {pr:.3f} | {um} | {ur:.3f} | {noise} | {removed} |")
    fmt = {u: ("not within the budgets tried" if v is None else f"{v} corrections")
           for u, v in need.items()}
    print(f"\n90% of the mistake-free yield ({goal:.3f}): plain correction needs "
          f"{fmt[False]}, unlearning {fmt[True]}.")
    ok = need[True] is not None and (need[False] is None or need[True] < need[False])
    print(f"Target (unlearning reaches 90% with fewer corrections than plain): "
          f"{'met' if ok else 'NOT met'}")
    return ok


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="three budgets only")
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument("--corrections", action="store_true",
                        help="the correction and unlearning study instead")
    args = parser.parse_args(argv)
    print(_common.machine_line())
    if args.corrections:
        t0 = time.perf_counter()
        ok = corrections(args.seed, progress=lambda m: print(f"  {m}", flush=True))
        print(f"\n{time.perf_counter() - t0:.0f} s in all. {_common.machine_line()}")
        return 0 if ok else 1
    print(f"training seed {args.seed}; evaluation: layouts {EVAL_SEEDS[0]}.."
          f"{EVAL_SEEDS[-1]}, {N_AGENTS} agents, {TICKS} ticks, default world\n")
    t0 = time.perf_counter()
    results, refs = run(QUICK_BUDGETS if args.quick else BUDGETS, seed=args.seed,
                        progress=lambda m: print(f"  {m}", flush=True))
    ok = report(results, refs)
    print(f"\n{time.perf_counter() - t0:.0f} s in all. {_common.machine_line()}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
