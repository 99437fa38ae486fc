"""The compiled tick (``hfa_marl._walk_kernels``) against the reference runtime, the
numpy paths of the vectorized runtime and a plain-Python walk of the same tables
(the tick's former small-world path, kept here as a reference): the same actions,
states, done flags and tick counters, tick for tick, for every shipped behavior,
with deterministic and stochastic leaves, NaN and infinities in the columns,
angles outside [-pi, pi), subsets of agents, a forced root and extra columns; and
the tick's own wrap of angle columns against ``wrap_angles`` and ``wrap_column``,
bit for bit, on its own and inside the tick (tests that hold only at one float)."""

from __future__ import annotations

import bisect
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as hs

import hfa_marl.vectorized as v
from hfa_marl import Runner, VectorRuntime
from hfa_marl.angles import TWO_PI, wrap_angles
from hfa_marl.grounding import child_binding
from hfa_marl.library import load_library
from hfa_marl.model import DONE_BEHAVIOR, HFA, IDLE
from hfa_marl.rng import DRAWS_PER_TICK, agent_keys, uniform, uniforms

LIBRARY = load_library()
NAMES = sorted(LIBRARY)


# -- a world for any behavior: the columns its features ground to -----------------


def schema_for(hfa: HFA) -> tuple[dict[str, str], tuple[str, ...], tuple[str, ...]]:
    """(bind, columns, actions) that ground ``hfa``: its parameters bound to targets
    ``t0, t1, ...``, one column per grounded feature of any node, one action per
    atomic behavior (and idle)."""
    bind = {p: f"t{i}" for i, p in enumerate(hfa.parameters)}
    columns: dict[str, None] = {}
    actions: dict[str, None] = {IDLE: None}

    def walk(h: HFA, binding: dict[str, str]) -> None:
        for f in h.features:
            columns[f.ground(binding)] = None
        for s in h.states:
            if isinstance(s.behavior, HFA):
                walk(s.behavior, child_binding(binding, s.bindings))
            elif s.behavior != DONE_BEHAVIOR and s.behavior_name != "start":
                actions[s.behavior_name] = None

    walk(hfa, bind)
    return bind, tuple(columns), tuple(actions)


def thresholds(rt: VectorRuntime) -> dict[int, list[float]]:
    """Per world column, the finite thresholds its tests compare with."""
    out: dict[int, list[float]] = {}
    for nd in rt.nodes:
        tests = nd.bits.tests if nd.bits is not None else ()
        for t in tests:
            if t.read.source >= 0:
                out.setdefault(t.read.source, []).extend(
                    x for x in (t.lo, t.hi) if np.isfinite(x))
    return out


def random_obs(rng: np.random.Generator, n: int, width: int,
               cuts: dict[int, list[float]], angles: set[int],
               bad_angles: bool = False) -> np.ndarray:
    """Rows crowded at the thresholds (exactly on them, an ulp either side), spread
    over their range, with NaN and infinities (on angle columns only if
    ``bad_angles``: the reference refuses them) and, on angle columns, values a
    few turns out and just around multiples of 2pi."""
    obs = rng.uniform(-2, 20, (n, width))
    for c in range(width):
        cs = cuts.get(c, [0.0, 1.0])
        lo, hi = min(cs), max(cs)
        obs[:, c] = rng.uniform(lo - 1, hi + 1, n)
        pick = rng.random(n)
        on = rng.choice(cs, n)
        near = np.where(rng.random(n) < 0.5, np.nextafter(on, np.inf),
                        np.nextafter(on, -np.inf))
        obs[:, c] = np.where(pick < 0.25, on, np.where(pick < 0.4, near, obs[:, c]))
        if c in angles:
            turns = rng.integers(-3, 4, n) * 2 * np.pi
            obs[:, c] = np.where(rng.random(n) < 0.2, obs[:, c] + turns, obs[:, c])
            edge = rng.choice([0.0, -0.0, 2 * np.pi, -2 * np.pi, 1e-300, -1e-300,
                               np.nextafter(2 * np.pi, 0), 7.0, -100.0], n)
            obs[:, c] = np.where(rng.random(n) < 0.05, edge, obs[:, c])
        if c in angles and not bad_angles:
            continue
        special = rng.random(n)
        obs[:, c] = np.where(special < 0.02, np.nan, obs[:, c])
        obs[:, c] = np.where((special >= 0.02) & (special < 0.03), np.inf, obs[:, c])
        obs[:, c] = np.where((special >= 0.03) & (special < 0.04), -np.inf,
                             obs[:, c])
    return obs


def angle_columns(rt: VectorRuntime) -> set[int]:
    """The world columns some tree reads as an angle."""
    return {r.source for nd in rt.nodes for t in nd.trans
            for r in getattr(t, "reads", ()) if r.toroidal and r.source >= 0}


# -- the plain-Python walk of the tables (the former small-world path) ------------


def scalar_reference(rt: VectorRuntime, obs: np.ndarray) -> np.ndarray:
    """One tick of all agents of ``rt`` agent by agent in Python over the tables of
    every node's Bits, as the runtime's small-world path did before it was
    compiled: the tick of :mod:`hfa_marl.runtime` over the compiled tables."""
    plan = []
    angles: list[int] = []
    width = len(rt.columns)
    for nd in rt.nodes:
        b, f = nd.bits, nd.forest
        tests = []
        for t in b.tests:
            src = t.read.source
            if t.read.toroidal and src >= 0:
                if src not in angles:
                    angles.append(src)
                src = width + angles.index(src)
            tests.append((src, t.lo, t.hi))
        plan.append((tests, b.next_state.tolist(),
                     None if b.impure is None else b.impure.tolist(),
                     b.leaf.tolist(), f.cdf.tolist(), f.cls_state.tolist(),
                     [-1 if c is None else c.id for c in nd.child], nd.action,
                     nd.done_state, nd.depth))
    rows = obs.tolist()
    if angles:
        wrapped = wrap_angles(obs[:, angles].astype(np.float64)).tolist()
        rows = [r + w for r, w in zip(rows, wrapped, strict=True)]
    st = [a.tolist() for a in rt.state]
    dn = [a.tolist() for a in rt.done]
    ticks = rt.ticks.tolist()
    keys = rt.keys.tolist()

    def decide(j: int, i: int, row: list) -> None:
        tests, nxt_t, imp_t, leaf_t, cdf, cls, child, _, _, depth = plan[j]
        s = st[j][i]
        c = child[s]
        d = 0.0
        if c >= 0:
            decide(c, i, row)
            d = 1.0 if dn[c][i] else 0.0
        code = s
        for src, lo, hi in tests:
            x = d if src < 0 else row[src]
            code = code + code + (1 if lo <= x < hi else 0)
        nxt = nxt_t[code]
        if rt.stochastic and imp_t is not None and imp_t[code]:
            leaf = leaf_t[code]
            u = uniform(keys[i], ticks[i] * DRAWS_PER_TICK + depth)
            k = bisect.bisect_right(cdf[leaf], u)
            nxt = cls[leaf][min(k, len(cls[leaf]) - 1)]
        if nxt != s:
            c = child[nxt]
            if c >= 0:
                st[c][i] = 0
                dn[c][i] = False
        st[j][i] = nxt

    def perform(j: int, i: int) -> int:
        while True:
            child, action, done_state = plan[j][6], plan[j][7], plan[j][8]
            s = st[j][i]
            if child[s] < 0:
                if s == done_state:
                    dn[j][i] = True
                return action[s]
            j = child[s]

    for i, row in enumerate(rows):
        if ticks[i]:
            decide(0, i, row)
    out = np.array([perform(0, i) for i in range(len(rows))], dtype=np.int64)
    for a, val in zip(rt.state, st, strict=True):
        a[:] = val
    for a, val in zip(rt.done, dn, strict=True):
        a[:] = val
    rt.ticks += np.uint64(1)
    return out


# -- helpers ------------------------------------------------------------------------


def compiled_step(rt: VectorRuntime, *args, **kw) -> np.ndarray:
    """``rt.step`` through the compiled tick (asserted taken)."""
    real = v._walk()
    calls = []

    class Counting:
        def __getattr__(self, name):
            return getattr(real, name)

        def tick(self, *a):
            calls.append(1)
            return real.tick(*a)

    before = v._SCALAR
    v._SCALAR, v._kernels = 10**9, Counting()
    try:
        assert rt._walk_plan() is not None
        out = rt.step(*args, **kw)
        assert calls, "the compiled tick was not taken"
        return out
    finally:
        v._SCALAR, v._kernels = before, real


def numpy_step(rt: VectorRuntime, *args, **kw) -> np.ndarray:
    """``rt.step`` through the numpy paths."""
    before = v._SCALAR
    v._SCALAR = -1
    try:
        return rt.step(*args, **kw)
    finally:
        v._SCALAR = before


def same_runtime_state(a: VectorRuntime, b: VectorRuntime) -> None:
    for j in range(len(a.nodes)):
        np.testing.assert_array_equal(a.state[j], b.state[j], err_msg=f"state {j}")
        np.testing.assert_array_equal(a.done[j], b.done[j], err_msg=f"done {j}")
    np.testing.assert_array_equal(a.ticks, b.ticks)


def same_as_runners(rt: VectorRuntime, refs: list[Runner]) -> None:
    for i, r in enumerate(refs):
        assert rt.paths(i) == r.path(), i
        assert rt.ticks[i] == r.ticks
    # every node's done flag: the reference's nodes along each path
    for i, r in enumerate(refs):
        node, ref = rt.root, r.root
        while node is not None:
            assert bool(rt.done[node.id][i]) == ref.done, (i, node.hfa.name)
            s = int(rt.state[node.id][i])
            node, ref = node.child[s], ref.children.get(s)


def three_runtimes(hfa: HFA, world: tuple, bind: dict, keys: np.ndarray
                   ) -> tuple[VectorRuntime, VectorRuntime, list[Runner]]:
    """A runtime for the compiled tick, one for the numpy passes, and one reference
    Runner per agent, all started on ``keys``."""
    comp = VectorRuntime(hfa, world, bind=bind)
    nump = VectorRuntime(hfa, world, bind=bind)
    comp.reset(keys)
    nump.reset(keys)
    refs = [Runner(hfa, world, bind=bind) for _ in keys]
    for r, k in zip(refs, keys, strict=True):
        r.reset(int(k))
    return comp, nump, refs


def runtime_for(name: str, **kw) -> VectorRuntime:
    hfa = LIBRARY[name]
    bind, columns, actions = schema_for(hfa)
    return VectorRuntime(hfa, (columns, actions), bind=bind, **kw)


# -- tests --------------------------------------------------------------------------


@pytest.mark.parametrize("name", NAMES)
def test_a_behavior_takes_the_compiled_tick_when_every_node_has_a_table(name):
    """Every node a bit table (no hand-written transition): compiled. A node
    with too many distinct tests for one table (it walks a forest) sends the
    whole tick to numpy."""
    rt = runtime_for(name)
    tables = all(nd.bits is not None and not nd.functions for nd in rt.nodes)
    assert (rt._walk_plan() is not None) == tables


def test_most_shipped_behaviors_take_the_compiled_tick():
    assert sum(runtime_for(n)._walk_plan() is not None for n in NAMES) >= 15


@pytest.mark.parametrize("stochastic", [False, True])
@pytest.mark.parametrize("name", NAMES)
def test_compiled_tick_equals_reference_numpy_and_scalar(name, stochastic):
    """Every shipped behavior, tick for tick: the compiled tick, the numpy paths,
    the plain-Python walk and one reference Runner per agent, on random rows
    (float64 and float32, rows-first and column-major). A behavior with a node
    that walks a forest: the numpy paths and the reference."""
    hfa = LIBRARY[name]
    bind, columns, actions = schema_for(hfa)
    world = (columns, actions)
    n, ticks = 13, 70
    keys = agent_keys(abs(hash(name)) % 1000, n)
    rts = []
    for _ in range(3):
        rt = VectorRuntime(hfa, world, bind=bind, stochastic=stochastic)
        rt.reset(keys)
        rts.append(rt)
    comp, nump, scal = rts
    walks = comp._walk_plan() is not None
    refs = [Runner(hfa, world, bind=bind, stochastic=stochastic) for _ in range(n)]
    for r, k in zip(refs, keys, strict=True):
        r.reset(int(k))
    cuts = thresholds(comp)
    angles = angle_columns(comp)
    rng = np.random.default_rng(len(name))
    for t in range(ticks):
        obs = random_obs(rng, n, len(columns), cuts, angles)
        if t % 3 == 1:
            obs = obs.astype(np.float32)
        if t % 2:
            obs = np.asfortranarray(obs)
        a = compiled_step(comp, obs) if walks else comp.step(obs)
        np.testing.assert_array_equal(a, numpy_step(nump, obs), err_msg=f"t {t}")
        if walks:
            np.testing.assert_array_equal(a, scalar_reference(scal, obs),
                                          err_msg=f"t {t}")
        np.testing.assert_array_equal(
            a, [r.step(obs[i]) for i, r in enumerate(refs)], err_msg=f"t {t}")
        same_runtime_state(comp, nump)
        if walks:
            same_runtime_state(comp, scal)
        same_as_runners(comp, refs)


@pytest.mark.parametrize("name", ["forage", "wall-follow", "forage-team"])
def test_compiled_subsets_forced_root_and_extra_columns(name):
    """``step(obs, idx, root_next=..., extra=...)``: the compiled tick as the numpy
    path and the reference, on changing subsets (unsorted, negative entries),
    forced root states, and the last columns passed apart."""
    hfa = LIBRARY[name]
    bind, columns, actions = schema_for(hfa)
    world = (columns, actions)
    n = 17
    keys = agent_keys(3, n)
    comp, nump, refs = three_runtimes(hfa, world, bind, keys)
    cuts = thresholds(comp)
    angles = angle_columns(comp)
    rng = np.random.default_rng(9)
    k_root = len(hfa.states)
    for t in range(120):
        obs = random_obs(rng, n, len(columns), cuts, angles)
        idx = rng.permutation(n)[: rng.integers(0, n + 1)]
        forced = None
        if t % 5 == 2:
            forced = rng.integers(0, k_root, len(idx))
        elif t % 5 == 4:
            forced = int(rng.integers(0, k_root))
        split = int(rng.integers(0, len(columns) + 1))
        kw = {} if t % 2 else {"extra": obs[:, split:]}
        rows = obs if t % 2 else obs[:, :split]
        neg = idx - n if t % 3 == 0 else idx  # negative rows count from the end
        a = compiled_step(comp, rows, neg, root_next=forced, **kw)
        np.testing.assert_array_equal(a, numpy_step(nump, rows, neg,
                                                    root_next=forced, **kw))
        want = []
        for j, i in enumerate(idx):
            hook = None
            if forced is not None:
                s = int(np.broadcast_to(forced, idx.shape)[j])

                def hook(node, row, done, s=s):
                    return s
            want.append(refs[i].step(obs[i], hook))
        np.testing.assert_array_equal(a, np.array(want, dtype=np.int64),
                                      err_msg=f"t {t}")
        same_runtime_state(comp, nump)
    same_as_runners(comp, refs)


def test_an_agent_listed_twice_ticks_once_as_in_the_numpy_path():
    hfa = LIBRARY["forage"]
    _, columns, actions = schema_for(hfa)
    world = (columns, actions)
    n = 6
    comp = VectorRuntime(hfa, world)
    nump = VectorRuntime(hfa, world)
    comp.reset(agent_keys(1, n))
    nump.reset(agent_keys(1, n))
    rng = np.random.default_rng(2)
    cuts = thresholds(comp)
    for t in range(40):
        obs = random_obs(rng, n, len(columns), cuts, angle_columns(comp))
        idx = rng.integers(0, n, 9)
        forced = rng.integers(0, 3, 9) if t % 2 else None
        np.testing.assert_array_equal(
            compiled_step(comp, obs, idx, root_next=forced),
            numpy_step(nump, obs, idx, root_next=forced))
        same_runtime_state(comp, nump)


def test_rows_out_of_range_raise_and_change_nothing():
    hfa = LIBRARY["forage"]
    _, columns, actions = schema_for(hfa)
    rt = VectorRuntime(hfa, (columns, actions))
    rt.reset(agent_keys(0, 4))
    obs = np.zeros((4, len(columns)))
    compiled_step(rt, obs)
    before = [a.copy() for a in rt.state], rt.ticks.copy()
    for bad in ([0, 4], [-5]):
        with pytest.raises(IndexError):
            compiled_step(rt, obs, np.array(bad))
    assert all((a == b).all() for a, b in zip(rt.state, before[0], strict=True))
    np.testing.assert_array_equal(rt.ticks, before[1])


@pytest.mark.parametrize("dtype", [np.int64, np.int32, np.bool_, np.float16])
def test_integer_and_boolean_columns_compare_as_their_values(dtype):
    """Columns that are not float32/float64: the compiled tick reads them as
    float64 (exactly), the reference as Python numbers."""
    hfa = LIBRARY["forage"]
    _, columns, actions = schema_for(hfa)
    world = (columns, actions)
    n = 9
    comp = VectorRuntime(hfa, world)
    comp.reset(agent_keys(4, n))
    refs = [Runner(hfa, world) for _ in range(n)]
    for r, k in zip(refs, comp.keys, strict=True):
        r.reset(int(k))
    rng = np.random.default_rng(5)
    for t in range(60):
        obs = rng.integers(-3, 12, (n, len(columns))).astype(dtype)
        a = compiled_step(comp, obs)
        np.testing.assert_array_equal(a, [r.step(obs[i]) for i, r in enumerate(refs)],
                                      err_msg=f"t {t}")
    same_as_runners(comp, refs)


def test_state_lists_are_views_the_compiled_tick_reads_and_writes():
    """``rt.state[j]``/``rt.done[j]`` stay the per-node arrays other code reads and
    writes in place (a team restarts members through them): rows of the one
    table the compiled tick works on."""
    hfa = LIBRARY["forage"]
    _, columns, actions = schema_for(hfa)
    world = (columns, actions)
    n = 8
    rt = VectorRuntime(hfa, world)
    rt.reset(agent_keys(6, n))
    refs = [Runner(hfa, world) for _ in range(n)]
    for r, k in zip(refs, rt.keys, strict=True):
        r.reset(int(k))
    rng = np.random.default_rng(7)
    cuts = thresholds(rt)
    for t in range(80):
        obs = random_obs(rng, n, len(columns), cuts, angle_columns(rt))
        np.testing.assert_array_equal(compiled_step(rt, obs),
                                      [r.step(obs[i]) for i, r in enumerate(refs)])
        if t % 10 == 9:  # restart a few agents in place, as Team does
            who = rng.choice(n, 3, replace=False)
            new = agent_keys(t, 3)
            for st, dn in zip(rt.state, rt.done, strict=True):
                st[who] = 0
                dn[who] = False
            rt.ticks[who] = 0
            rt.keys[who] = new
            for i, k in zip(who, new, strict=True):
                refs[i].reset(int(k))
    same_as_runners(rt, refs)
    assert all(a.base is rt.state[0].base for a in rt.state)



@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_a_copied_runtime_keeps_its_state_lists_views_of_its_own_tables(how):
    """A copy (or unpickled runtime) made mid-run ticks on as the original does, and
    its ``state``/``done`` lists are rows of *its* tables: copied one by one they
    would be arrays of their own, stale after the copy's next compiled tick."""
    import copy
    import pickle

    hfa = LIBRARY["forage"]
    _, columns, actions = schema_for(hfa)
    world = (columns, actions)
    n = 12
    rt = VectorRuntime(hfa, world)
    rt.reset(agent_keys(3, n))
    rng = np.random.default_rng(5)
    cuts = thresholds(rt)
    obs = [random_obs(rng, n, len(columns), cuts, angle_columns(rt)) for _ in range(60)]
    for o in obs[:30]:
        compiled_step(rt, o)
    cp = copy.deepcopy(rt) if how == "deepcopy" else pickle.loads(pickle.dumps(rt))
    assert all(a.base is cp._state2d for a in cp.state)
    assert all(a.base is cp._done2d for a in cp.done)
    for o in obs[30:]:
        np.testing.assert_array_equal(compiled_step(cp, o), compiled_step(rt, o))
        for a, b in zip(cp.state + cp.done, rt.state + rt.done, strict=True):
            np.testing.assert_array_equal(a, b)
    assert [cp.paths(i) for i in range(n)] == [rt.paths(i) for i in range(n)]

def test_kernel_uniform_gives_rng_bits():
    k = pytest.importorskip("hfa_marl._walk_kernels")
    rng = np.random.default_rng(0)
    keys = np.concatenate([rng.integers(0, 2**64, 500, dtype=np.uint64,
                                        endpoint=False),
                           np.array([0, 2**64 - 1, 2**63], dtype=np.uint64)])
    counters = np.concatenate([rng.integers(0, 2**40, 500, dtype=np.uint64),
                               np.array([0, 2**64 - 2, 2**63], dtype=np.uint64)])
    want = uniforms(keys, counters)
    got = np.array([k.uniform(a, b) for a, b in zip(keys, counters, strict=True)])
    assert got.tobytes() == want.tobytes()


def test_retarget_rebuilds_the_compiled_tables():
    """A retargeted root (a training session's group) decides by its new
    transitions in the compiled tick too."""
    hfa = LIBRARY["forage"]
    _, columns, actions = schema_for(hfa)
    world = (columns, actions)
    a = VectorRuntime(hfa, world)
    b = VectorRuntime(hfa, world)
    a.reset(agent_keys(0, 5))
    b.reset(agent_keys(0, 5))
    obs = np.zeros((5, len(columns)))
    compiled_step(a, obs)
    numpy_step(b, obs)
    from hfa_marl.model import Constant

    other = HFA(hfa.name, hfa.states, hfa.features,
                [Constant(hfa.state_names[1])] * len(hfa.states), hfa.parameters)
    a.retarget(other)
    b.retarget(other)
    for _ in range(5):
        np.testing.assert_array_equal(compiled_step(a, obs), numpy_step(b, obs))
        same_runtime_state(a, b)
    assert (a.state[0] == 1).all()


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.parametrize("stochastic", [False, True])
@pytest.mark.parametrize("name", ["forage", "disperse", "go-to-crowd",
                                  "forage-search"])
def test_angles_that_are_not_finite_fail_every_test_as_in_numpy(name, stochastic):
    """NaN and infinite angles (the reference refuses them) wrap to NaN, which no
    test holds: the compiled tick as the numpy paths and the plain-Python walk."""
    comp, nump, scal = (runtime_for(name, stochastic=stochastic) for _ in range(3))
    n = 11
    for rt in (comp, nump, scal):
        rt.reset(agent_keys(2, n))
    cuts = thresholds(comp)
    angles = angle_columns(comp)
    assert angles
    rng = np.random.default_rng(4)
    width = len(comp.columns)
    for t in range(60):
        obs = random_obs(rng, n, width, cuts, angles, bad_angles=True)
        if t % 2:
            obs = obs.astype(np.float32)
        a = compiled_step(comp, obs)
        np.testing.assert_array_equal(a, numpy_step(nump, obs), err_msg=f"t {t}")
        np.testing.assert_array_equal(a, scalar_reference(scal, obs))
        same_runtime_state(comp, nump)
        same_runtime_state(comp, scal)


def test_numba_is_loaded_by_the_first_compiled_tick_not_by_the_import():
    import subprocess
    import sys

    code = (
        "import sys\n"
        "import numpy as np\n"
        "from hfa_marl import VectorRuntime\n"
        "from hfa_marl.library import load_library\n"
        "h = load_library()['explore']\n"
        "cols = [f.ground({}) for f in h.features]\n"
        "rt = VectorRuntime(h, (cols, ['idle', 'forward', 'rotate-left',"
        " 'rotate-right']))\n"
        "rt.reset(np.zeros(3, dtype=np.uint64))\n"
        "assert 'numba' not in sys.modules, 'imported numba'\n"
        "rt.step(np.zeros((3, len(cols))))\n"
        "assert 'numba' in sys.modules\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("name", ["forage", "forage-search"])
def test_blocks_of_agents_equal_numpy_and_the_reference(name):
    """Several blocks of agents (the last one partial), all rows and subsets,
    forced roots and extra columns, rows-first and column-major float32: the
    compiled tick as the numpy paths, and as the reference for every agent."""
    from hfa_marl._walk_kernels import BLOCK

    hfa = LIBRARY[name]
    bind, columns, actions = schema_for(hfa)
    world = (columns, actions)
    n = 2 * BLOCK + 277
    keys = agent_keys(11, n)
    comp, nump, refs = three_runtimes(hfa, world, bind, keys)
    cuts = thresholds(comp)
    angles = angle_columns(comp)
    rng = np.random.default_rng(12)
    for t in range(30):
        obs = random_obs(rng, n, len(columns), cuts, angles).astype(np.float32)
        if t % 2:
            obs = np.asfortranarray(obs)
        idx = None if t % 3 == 0 else np.sort(rng.choice(n, n // 2, replace=False))
        forced = None if t % 4 != 1 else rng.integers(
            0, len(hfa.states), n if idx is None else len(idx))
        split = len(columns) - 2
        kw = {"extra": obs[:, split:]} if t % 5 == 2 else {}
        rows = obs[:, :split] if kw else obs
        a = compiled_step(comp, rows, idx, root_next=forced, **kw)
        np.testing.assert_array_equal(
            a, numpy_step(nump, rows, idx, root_next=forced, **kw), err_msg=f"t {t}")
        same_runtime_state(comp, nump)
        who = range(n) if idx is None else idx
        want = []
        for j, i in enumerate(who):
            hook = None
            if forced is not None:
                def hook(node, row, done, s=int(forced[j])):
                    return s
            want.append(refs[i].step(obs[i], hook))
        np.testing.assert_array_equal(a, want, err_msg=f"t {t}")
    same_as_runners(comp, refs)


# -- the tick's wrap of angle columns -----------------------------------------------


def wrap_edges() -> np.ndarray:
    """Angles where the wrap's rounding matters: multiples of 2pi and 1-3 ulps
    either side, +-0.0, tiny and subnormal values of both signs, pi and its
    float32 rounding, +-4 (wrap_column's short cut bounds), huge values, NaN and
    the infinities."""
    out = [0.0, -0.0, 5e-324, -5e-324, 1e-310, -1e-310, 1e-300, -1e-300, 1e-16,
           -1e-16, -8.9e-16, -1e-15, np.pi, -np.pi, float(np.float32(np.pi)),
           -float(np.float32(np.pi)), 4.0, -4.0, np.nextafter(4.0, 5.0),
           np.nextafter(-4.0, -5.0), 1e15, -1e15, 2.0**52, -(2.0**53), 1e17,
           -1e17, 1e300, -1e300, np.finfo(np.float64).max,
           -np.finfo(np.float64).max, np.nan, -np.nan, np.inf, -np.inf]
    for k in [*range(-12, 13), 1000, -1000, 10**6, -(10**6), 2**40, -(2**40)]:
        x = k * TWO_PI
        up = down = x
        for _ in range(3):
            up, down = np.nextafter(up, np.inf), np.nextafter(down, -np.inf)
            out += [up, down]
        out.append(x)
    return np.array(out, dtype=np.float64)


def same_bits(got: np.ndarray, want: np.ndarray) -> None:
    assert got.dtype == want.dtype == np.float64
    np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))


def kernel_wrap(a: np.ndarray) -> np.ndarray:
    from hfa_marl import _walk_kernels as k

    a = np.ascontiguousarray(a, dtype=np.float64)
    out = np.empty_like(a)
    k.wrap_into(a, out)
    return out


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
def test_kernel_wrap_gives_wrap_angles_bits_on_edges_and_dense_random():
    """The tick's wrap, value by value, as ``wrap_angles`` (checked as integers:
    -0.0, NaN's bits included): the edge values, dense random angles over a few
    turns and over many magnitudes, and random bit patterns (every float64)."""
    rng = np.random.default_rng(21)
    cases = [wrap_edges(), rng.uniform(-np.pi, np.pi, 200_000),
             rng.uniform(-40, 40, 200_000),
             rng.standard_normal(200_000) * 10.0 ** rng.integers(-300, 300, 200_000),
             rng.integers(0, 2**64, 200_000, dtype=np.uint64).view(np.float64),
             (rng.integers(-10**6, 10**6, 100_000) * TWO_PI)
             + rng.integers(-3, 4, 100_000) * 4e-16 * TWO_PI]
    for a in cases:
        same_bits(kernel_wrap(a), wrap_angles(a))


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@settings(max_examples=500, deadline=None)
@given(hs.floats(allow_nan=True, allow_infinity=True, allow_subnormal=True))
def test_kernel_wrap_of_any_float_is_wrap_angles(x):
    from hfa_marl import _walk_kernels as k

    got = np.array([k.wrap(x)])
    same_bits(got, wrap_angles(np.array([x])))


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64, np.int32])
def test_kernel_wrap_of_any_column_is_wrap_column(dtype):
    """Every dtype a column may have, read as the tick reads it (converted to
    float64): ``wrap_column``'s bits (the numpy paths' wrap) over the world's
    range [-pi, pi), its short cut's [-4, 4] and beyond, and the edges."""
    from hfa_marl.vectorized import wrap_column

    rng = np.random.default_rng(22)
    cases = [rng.uniform(-np.pi, np.pi, 100_000), rng.uniform(-4, 4, 100_000),
             rng.uniform(-1e4, 1e4, 10_000), wrap_edges(),
             wrap_edges()[np.abs(wrap_edges()) <= 4]]
    for x in cases:
        if np.dtype(dtype).kind == "i":
            big = np.iinfo(dtype).max
            x = np.trunc(np.clip(x[np.isfinite(x)], -big, big)).astype(dtype)
        col = x.astype(dtype)
        same_bits(kernel_wrap(col.astype(np.float64)), wrap_column(col))


def probe_plan(tests: list[tuple[int, bool, float, float]]) -> tuple:
    """The compiled tick's tables for one node whose next state is the bits of its
    ``tests`` ((column, angle?, lo, hi) each, <= 4), and whose action is its state:
    the tick's actions are then each agent's test bits, the first test highest."""
    k = len(tests)
    states = 1 << k
    code = np.arange(states << k)
    read = [SimpleNamespace(read=SimpleNamespace(source=c, toroidal=a), lo=lo,
                            hi=hi) for c, a, lo, hi in tests]
    node = SimpleNamespace(
        id=0, depth=0, kind=[0] * states, action=list(range(states)), done_state=-1,
        child=[None] * states,
        bits=SimpleNamespace(tests=read, next_state=code & (states - 1),
                             impure=None, leaf=np.zeros(len(code), np.int64)),
        forest=SimpleNamespace(cdf=np.ones((1, 1)),
                               cls_state=np.zeros((1, 1), np.int64)))
    return v._walk_plan([node])


def probe(plan: tuple, obs: np.ndarray, extra: np.ndarray) -> np.ndarray:
    """Every agent's test bits (as an integer) through the compiled tick."""
    from hfa_marl import _walk_kernels as k

    n = len(obs)
    out = np.empty(n, dtype=np.int64)
    assert k.tick(obs, extra, v._NO_ROWS, v._NO_ROWS, np.zeros((1, n), np.int8),
                  np.zeros((1, n), bool), np.ones(n, np.uint64),
                  np.zeros(n, np.uint64), *plan, k.ALL_ROWS, out)
    return out


@pytest.mark.filterwarnings("ignore:invalid value:RuntimeWarning")
@pytest.mark.filterwarnings("ignore:overflow encountered:RuntimeWarning")
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
@pytest.mark.parametrize("layout", ["C", "F"])
def test_the_tick_reads_angles_wrapped_to_the_bit(dtype, layout):
    """Inside the tick: a test ``w <= x < next(w)`` holds only for the wrapped
    value ``w`` itself, so a tick whose actions are its tests' bits shows, agent by
    agent, whether its wrap gave exactly ``wrap_angles``' float (the world's
    column, the same column read as a number beside it, an angle column of
    ``extra``), for targets ``w`` at the shipped thresholds and the edges, on their
    preimages a few turns out (an ulp either side) and the edge values; several
    blocks of agents."""
    rng = np.random.default_rng(23)
    edges = wrap_edges()
    targets = {0.0, float(np.nextafter(TWO_PI, 0)), np.pi, 5e-324}
    for name in ("forage", "disperse", "forage-search"):
        for lo_hi in thresholds(runtime_for(name)).values():
            targets.update(lo_hi)
    with np.errstate(invalid="ignore"):
        targets.update(wrap_angles(edges[np.isfinite(edges)]).tolist())
    # a float32 column holds float32 values: the wraps of those are the targets
    targets = sorted({float(wrap_angles(np.array([t], dtype).astype(np.float64))[0])
                      for t in targets if 0 <= t < TWO_PI})
    turns = np.arange(-6, 7) * TWO_PI
    hits = 0
    for w in targets:
        pre = (w + turns).astype(dtype).astype(np.float64)
        near = np.concatenate([np.nextafter(pre, np.inf), np.nextafter(pre, -np.inf)])
        x = np.concatenate([pre, near, edges, rng.uniform(-20, 20, 200)])
        x = np.tile(x, 1 + 1200 // len(x)).astype(dtype)  # several blocks
        rng.shuffle(x)
        nxt = float(np.nextafter(w, np.inf))
        plan = probe_plan([(0, True, w, nxt), (0, True, -np.inf, w),
                           (0, False, -np.inf, 0.0), (1, True, w, nxt)])
        # the table's column 0 and, as column 1, extra's column 0: both x
        obs = np.array(np.stack([x, -x], axis=1), order=layout)[:, :1]
        extra = np.array(np.stack([-x, x], axis=1), order=layout)[:, 1:]
        x64 = x.astype(np.float64)
        with np.errstate(invalid="ignore"):
            ref = wrap_angles(x64)
        hit = (ref == w).astype(np.int64)
        want = (hit << 3) | ((ref < w).astype(np.int64) << 2) \
            | ((x64 < 0).astype(np.int64) << 1) | hit
        got = probe(plan, obs, extra)
        np.testing.assert_array_equal(got, want, err_msg=f"w {w!r}")
        hits += bool(hit.any())
    assert hits >= 0.8 * len(targets)  # most targets have angles wrapped onto them
