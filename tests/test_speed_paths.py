"""The fast paths give exactly what the general paths give: zero-copy dicts (the
env's observation dicts and a group's action dicts carry their arrays) and the
compiled runtime."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

from hfa_marl import Group, load_library
from hfa_marl.arraydict import ArrayDict
from hfa_marl.envs import foraging_v0

KW = {"n_agents": 12, "food_per_patch": 30, "max_cycles": 60}


@pytest.fixture(scope="module")
def forage():
    return load_library()["forage"]


def test_observation_dict_is_a_plain_dict_of_row_views():
    env = foraging_v0.parallel_env(**KW)
    obs, _ = env.reset(seed=3)
    assert isinstance(obs, dict) and type(obs) is ArrayDict
    assert list(obs) == env.agents
    assert obs.array.shape == (12, len(env.columns))
    for i, a in enumerate(env.agents):
        assert np.shares_memory(obs[a], obs.array)
        np.testing.assert_array_equal(obs[a], obs.array[i])
    plain = dict(obs)
    assert obs == plain
    for clone in (copy.copy(obs), copy.deepcopy(obs), pickle.loads(pickle.dumps(obs)),
                  obs.copy()):
        assert type(clone) is dict
        assert clone.keys() == plain.keys()
        assert all(np.array_equal(clone[a], plain[a]) for a in plain)


@pytest.mark.parametrize("mutate", ["setitem", "update", "pop", "setdefault", "ior",
                                    "clear", "delitem", "popitem"])
def test_any_mutation_drops_the_array(mutate):
    d = ArrayDict.of(["a", "b"], [1, 2], np.array([1, 2]), "src")
    assert d.array is not None
    {
        "setitem": lambda: d.__setitem__("a", 5),
        "update": lambda: d.update(a=5),
        "pop": lambda: d.pop("a"),
        "setdefault": lambda: d.setdefault("c", 3),
        "ior": lambda: d.__ior__({"a": 5}),
        "clear": d.clear,
        "delitem": lambda: d.__delitem__("a"),
        "popitem": d.popitem,
    }[mutate]()
    assert d.array is None and d.source is None


@pytest.mark.parametrize("stochastic", [False, True])
def test_fast_and_general_dict_paths_give_identical_actions(forage, stochastic):
    """Group.act on the env's own dicts (array taken directly, actions carried back)
    and on plain copies of them (row by row, both ways) drive two envs identically."""
    env_fast = foraging_v0.parallel_env(**KW)
    env_slow = foraging_v0.parallel_env(**KW)
    o_fast, _ = env_fast.reset(seed=5)
    o_slow, _ = env_slow.reset(seed=5)
    g_fast = Group(forage, env_fast, stochastic=stochastic)
    g_slow = Group(forage, env_slow, stochastic=stochastic)
    g_fast.reset(9)
    g_slow.reset(9)
    while env_fast.agents:
        a_fast = g_fast.act(o_fast)
        assert type(a_fast) is ArrayDict and a_fast.source is env_fast
        a_slow = g_slow.act(dict(o_slow))  # a plain dict: the general path
        assert type(a_slow) is dict
        assert a_fast == a_slow
        o_fast, r_fast, *_ = env_fast.step(a_fast)
        o_slow, r_slow, *_ = env_slow.step(dict(a_slow))
        assert r_fast == r_slow
        np.testing.assert_array_equal(o_fast.array, np.asarray(list(o_slow.values())))
    assert env_fast.food_ledger() == env_slow.food_ledger()


def test_a_mutated_observation_dict_is_read_by_its_values(forage):
    env = foraging_v0.parallel_env(**KW)
    obs, _ = env.reset(seed=1)
    g1, g2 = Group(forage, env), Group(forage, env)
    g1.reset(2)
    g2.reset(2)
    for _ in range(15):
        obs, *_ = env.step(g1.act(obs))
        g2.act(dict(obs))
    changed = obs["agent_3"].copy()
    changed[:] = 0.0  # at the station, nothing stored, touching a wall...
    obs["agent_3"] = changed  # a mutation: the array is dropped
    assert obs.array is None
    plain = dict(obs)
    a1, a2 = g1.act(obs), g2.act(plain)
    assert a1 == a2 and type(a1) is dict


def test_a_mutated_action_dict_is_read_by_its_values(forage):
    envs = [foraging_v0.parallel_env(**KW) for _ in range(2)]
    obs = [e.reset(seed=4)[0] for e in envs]
    g = Group(forage, envs[0])
    acts = g.act(obs[0])
    acts["agent_0"] = 1  # rotate left, whatever the group said
    assert acts.array is None
    o0 = envs[0].step(acts)[0]
    o1 = envs[1].step(dict(acts))[0]
    np.testing.assert_array_equal(o0.array, o1.array)
    # an action dict of another env is read by its values too
    g1 = Group(forage, envs[1])
    other = g1.act(o1)
    np.testing.assert_array_equal(envs[0].step(other)[0].array,
                                  envs[1].step(dict(other))[0].array)


def test_a_subset_group_reads_the_array_and_returns_plain_dicts(forage):
    env = foraging_v0.parallel_env(**KW)
    obs, _ = env.reset(seed=2)
    mine = env.agents[::3]
    g1, g2 = Group(forage, env, agents=mine), Group(forage, env, agents=mine)
    a1, a2 = g1.act(obs), g2.act(dict(obs))
    assert type(a1) is dict and a1 == a2 and list(a1) == mine


def test_invalid_values_in_a_plain_dict_still_name_the_agent(forage):
    env = foraging_v0.parallel_env(**KW)
    obs, _ = env.reset(seed=2)
    acts = Group(forage, env).act(obs)
    acts["agent_2"] = 9
    with pytest.raises(ValueError, match="agent_2"):
        env.step(acts)


# ------------------------------------------------------------- the compiled runtime


def _thresholds(vec):
    """Every (world column, threshold) some test of the hierarchy compares with."""
    from hfa_marl.vectorized import TreeStep

    out = {}
    for node in vec.nodes:
        for t in node.trans:
            if not isinstance(t, TreeStep):
                continue
            for r in t.reads:
                if r.source < 0:
                    continue
                tree = t.tree
                sel = tree.feature == r.slot
                vals = np.concatenate([tree.lo[sel], tree.hi[sel]])
                out.setdefault((r.source, r.toroidal), set()).update(
                    v for v in vals.tolist() if np.isfinite(v))
    return out


def _edge_obs(rng, n, world, thresholds):
    """Observations (float32, as the world gives them) with many values on and next
    to the float32 roundings of the trees' thresholds (angles also shifted by 2pi)."""
    obs = world.observe().copy()
    obs = obs[rng.integers(0, len(obs), n)]
    for (col, tor), vals in thresholds.items():
        cand = []
        for v in vals:
            for w in ((v, v - 2 * np.pi) if tor else (v,)):
                f = np.float32(w)
                cand += [f, np.nextafter(f, np.float32(np.inf)),
                         np.nextafter(f, np.float32(-np.inf))]
        pick = rng.random(n) < 0.7
        obs[pick, col] = rng.choice(np.array(cand, dtype=np.float32), pick.sum())
    angles = [c for c, kind in enumerate(world.column_kinds) if kind == "toroidal"]
    nan = rng.random(obs.shape) < 0.01
    nan[:, angles] = False  # the reference refuses a NaN angle
    obs[nan] = np.nan
    return np.asfortranarray(obs, dtype=np.float32)


@pytest.fixture(params=["scalar", "matrix", "bucket", "per-test", "gathered"])
def small_path(request, monkeypatch):
    """Every way the runtime runs a tick: the compiled bit-table tick ("scalar":
    the name of the plain-Python walk it replaced), and the numpy passes: each
    node's tests all at once (a few hundred agents), one search per column (a few
    thousand), one test at a time on every row, one test at a time on the rows at
    the node only (gathered: a node few agents are at, many agents)."""
    import hfa_marl.vectorized as v

    monkeypatch.setattr(v, "_GATHER_SHARE", 1.0 if request.param == "gathered"
                        else -1.0)
    path = request.param
    monkeypatch.setattr(v, "_SCALAR", 10**9 if path == "scalar" else 0)
    monkeypatch.setattr(v, "_SMALL", 10**9 if path == "matrix" else 0)
    monkeypatch.setattr(v, "_BUCKETS", 10**9 if path == "bucket" else 0)
    if path == "bucket":  # every node, however few its thresholds
        monkeypatch.setattr(v, "_BUCKET_MIN_EDGES", 0)
    return request.param


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("stochastic", [False, True])
def test_compiled_forage_equals_reference_on_the_world(forage, stochastic,
                                                        small_path, dtype):
    """The learned forage on the real world (float32 observations, the world's own
    trajectory), then on observations crowded at the trees' thresholds: every
    action and every path as the reference runtime's, tick for tick."""
    from hfa_marl import Runner, VectorRuntime
    from hfa_marl.envs import ForagingWorld
    from hfa_marl.rng import agent_keys

    n = 50
    world = ForagingWorld(n_agents=n, food_per_patch=40, max_cycles=10**6)
    obs = world.reset(11)
    keys = agent_keys(5, n)
    vec = VectorRuntime(forage, world, stochastic=stochastic)
    vec.reset(keys)
    refs = [Runner(forage, world, stochastic=stochastic) for _ in range(n)]
    for r, k in zip(refs, keys, strict=True):
        r.reset(int(k))
    thresholds = _thresholds(vec)
    rng = np.random.default_rng(0)
    for t in range(400):
        if t >= 250:  # adversarial rows near the thresholds
            obs = _edge_obs(rng, n, world, thresholds)
        x = obs.astype(dtype)
        if t % 2:  # rows first, as a dict env's array
            x = np.ascontiguousarray(x)
        a_vec = vec.step(x)
        a_ref = np.array([r.step(x[i]) for i, r in enumerate(refs)])
        np.testing.assert_array_equal(a_vec, a_ref, err_msg=f"tick {t}")
        assert [vec.paths(i) for i in range(n)] == [r.path() for r in refs]
        if t < 250:
            obs = world.step(a_vec)[0]


def test_compiled_subsets_and_forced_root_equal_reference(forage, small_path):
    """step(obs, idx) on changing subsets, and root_next, as the reference."""
    from hfa_marl import Runner, VectorRuntime
    from hfa_marl.envs import ForagingWorld
    from hfa_marl.rng import agent_keys

    n = 30
    world = ForagingWorld(n_agents=n, food_per_patch=40, max_cycles=10**6)
    obs = world.reset(3)
    keys = agent_keys(8, n)
    vec = VectorRuntime(forage, world)
    vec.reset(keys)
    refs = [Runner(forage, world) for _ in range(n)]
    for r, k in zip(refs, keys, strict=True):
        r.reset(int(k))
    rng = np.random.default_rng(1)
    actions = np.full(n, 5)
    for t in range(200):
        idx = np.flatnonzero(rng.random(n) < 0.6)
        forced = None
        if t % 7 == 3:
            forced = rng.integers(0, 3, len(idx))
        a_vec = vec.step(obs, idx, root_next=forced)
        a_ref = []
        for j, i in enumerate(idx):
            hook = None
            if forced is not None:
                def hook(node, row, done, s=int(forced[j])):
                    return s
            a_ref.append(refs[i].step(obs[i], hook))
        np.testing.assert_array_equal(a_vec, a_ref, err_msg=f"tick {t}")
        actions[idx] = a_vec
        obs = world.step(actions)[0]
    assert [vec.paths(i) for i in range(n)] == [r.path() for r in refs]


@pytest.mark.parametrize("fresh_up_to", [0, 10**9])
def test_action_dicts_made_from_the_last_one_stay_exact(forage, fresh_up_to,
                                                         monkeypatch):
    """The action dict is built from the previous one (only changed agents set),
    or afresh for a few agents: each must equal a fresh dict of its actions, also
    after the user mutated one."""
    import hfa_marl.groups as groups

    monkeypatch.setattr(groups, "_FRESH_DICT", fresh_up_to)
    env = foraging_v0.parallel_env(**KW)
    obs, _ = env.reset(seed=6)
    g = Group(forage, env)
    for t in range(59):
        acts = g.act(obs)
        assert acts == dict(zip(env.agents, acts.array.tolist(), strict=True))
        assert not acts.array.flags.writeable
        if t == 20:
            acts["agent_1"] = 2  # the next dict must not start from this one
        obs, *_ = env.step(acts)
        assert type(obs) is ArrayDict


def test_group_reset_with_seeds_gives_each_block_its_own_keys(forage):
    from hfa_marl.envs import ForagingWorld
    from hfa_marl.rng import agent_keys

    g = Group(forage, ForagingWorld(n_agents=12))
    g.reset(seeds=[4, 9, 2])
    np.testing.assert_array_equal(
        g.keys, np.concatenate([agent_keys(s, 4) for s in (4, 9, 2)]))
    with pytest.raises(ValueError, match="equal blocks"):
        g.reset(seeds=[1, 2, 3, 4, 5])
    with pytest.raises(ValueError, match="not both"):
        g.reset(1, seeds=[1, 2])


# ------------------------------------------------------------- batched episodes


@pytest.mark.parametrize("stochastic", [False, True])
def test_evaluate_batches_equal_episodes_and_gives_the_same_records(stochastic):
    """evaluate runs episodes that differ only by seed as one batch; the records
    are those of the episodes run one by one (all but wall_time)."""
    import importlib

    ev = importlib.import_module("hfa_marl.analysis.evaluate")

    kw = {"n_agents": (3, 4), "seeds": range(5), "ticks": 80,
          "env_kwargs": [{}, {"food_per_patch": 6}, {"n_obstacles": 1}],
          "stochastic": stochastic}
    batched = ev.evaluate(["forage", "hand-coded"], **kw, max_workers=0,
                          progress=False)
    one = [ev.run_episode(e) for e in ev.episodes(["forage", "hand-coded"], **kw)]

    def strip(rs):
        return [{k: v for k, v in r.items() if k != "wall_time"} for r in rs]

    assert strip(batched) == strip(one)
    assert len({r["yield"] for r in batched if r["behavior"] == "forage"}) > 1
    batches = ev._batches(ev.episodes(["forage", "hand-coded"], **kw), 64)
    assert sorted(len(b) for b in batches) == [1] * 30 + [5] * 6


# ---------------------------------------------------------------- many arenas

ARENA_CASES = [
    {},
    # small patches, crowded: contested loading in the first ticks, then empty arenas
    {"n_agents": 40, "food_per_patch": 2, "arena_size": 30.0, "n_food_patches": 2,
     "patch_radius": 6.0, "station_radius": 3.0},
    {"sight_range": 20.0, "n_waypoints": 2, "regrowth": 0.3, "food_per_patch": 2},
]


@pytest.mark.parametrize("kw", ARENA_CASES)
def test_arenas_step_as_single_worlds_bit_for_bit(kw):
    from hfa_marl.envs.arenas import ArenaWorld
    from hfa_marl.envs.config import ForagingConfig
    from hfa_marl.envs.world import ForagingWorld

    cfg = ForagingConfig.from_kwargs(**{"n_agents": 8, "max_cycles": 150, **kw})
    seeds = [3, 7, 11, 5]
    k, n = len(seeds), cfg.n_agents
    aw = ArenaWorld(cfg, n_arenas=k)
    singles = [ForagingWorld(cfg) for _ in seeds]
    obs = aw.reset(seeds=seeds)
    np.testing.assert_array_equal(obs, np.concatenate(
        [w.reset(s) for w, s in zip(singles, seeds, strict=True)]))
    assert aw.ledgers() == [w.food_ledger() for w in singles]
    rng = np.random.default_rng(0)
    for t in range(150):
        loaders = rng.random() < 0.3  # whole ticks of loading: contests
        a = np.full(k * n, 3) if loaders else rng.choice(
            6, size=k * n, p=[0.4, 0.15, 0.15, 0.2, 0.05, 0.05])
        got = aw.step(a)
        outs = [w.step(a[j * n:(j + 1) * n]) for j, w in enumerate(singles)]
        for g, part in zip(got, zip(*outs, strict=True), strict=True):
            np.testing.assert_array_equal(g, np.concatenate(part), err_msg=f"{t}")
        assert aw.ledgers() == [w.food_ledger() for w in singles], t
    total = aw.food_ledger()
    assert total["in_patches"] == sum(w.food_ledger()["in_patches"] for w in singles)


def test_arenas_refuse_what_they_cannot_keep_apart():
    from hfa_marl.envs.arenas import ArenaWorld

    for kw, what in (({"n_obstacles": 1}, "obstacles"),
                     ({"agent_radius": 0.3}, "bodies"),
                     ({"sense_agents": True}, "senses")):
        with pytest.raises(ValueError, match=what):
            ArenaWorld(n_arenas=2, **kw)
    with pytest.raises(ValueError, match="n_arenas"):
        ArenaWorld(n_arenas=0)


def test_a_group_runs_on_arenas_as_on_single_worlds(forage):
    """Group on an ArenaWorld, reset(seeds=...), against one group per world."""
    from hfa_marl.envs.arenas import ArenaWorld
    from hfa_marl.envs.world import ForagingWorld

    seeds, n = [2, 9, 4], 6
    aw = ArenaWorld(n_arenas=3, n_agents=n, food_per_patch=5, max_cycles=10**6)
    g = Group(forage, aw)
    g.reset(seeds=seeds)
    obs = aw.reset(seeds=seeds)
    singles = [ForagingWorld(n_agents=n, food_per_patch=5) for _ in seeds]
    groups = [Group(forage, w) for w in singles]
    sobs = []
    for w, gr, s in zip(singles, groups, seeds, strict=True):
        gr.reset(s)
        sobs.append(w.reset(s))
    for _ in range(300):
        a = g.act_array(obs)
        sa = [gr.act_array(o) for gr, o in zip(groups, sobs, strict=True)]
        np.testing.assert_array_equal(a, np.concatenate(sa))
        obs = aw.step(a)[0]
        sobs = [w.step(x)[0] for w, x in zip(singles, sa, strict=True)]
    assert aw.ledgers() == [w.food_ledger() for w in singles]
    assert sum(led["deposited"] for led in aw.ledgers()) > 0


def test_leaf_tables_equal_the_code_by_code_walk():
    """Compiling a node walks every (state, test bits) code at once; the same leaves
    as walking each code alone, for every node of every shipped behavior."""
    from hfa_marl.envs import ForagingWorld
    from hfa_marl.vectorized import (
        TreeStep,
        VectorRuntime,
        _leaf_table,
        _leaf_table_reference,
    )

    lib = load_library()
    world = ForagingWorld(n_agents=3)
    checked = 0
    for name in lib:
        try:
            vec = VectorRuntime(lib[name], world)
        except Exception:  # a controller, or a behavior this world cannot ground
            continue
        for nd in vec.nodes:
            if nd.bits is None:
                continue
            keys = {(t.read.slot, t.lo, t.hi): j for j, t in enumerate(nd.bits.tests)}
            trees, off = [], 0
            for t in nd.trans:
                tree = t.tree if isinstance(t, TreeStep) else None
                trees.append((tree, off))
                off += tree.n_leaves if tree is not None else 1
            n_t = len(nd.bits.tests)
            got = _leaf_table(trees, keys, n_t)
            np.testing.assert_array_equal(got, _leaf_table_reference(trees, keys, n_t))
            np.testing.assert_array_equal(got, nd.bits.leaf)
            checked += 1
    assert checked > 10


def test_world_clip_gives_np_clip_bits():
    """The step's clip (two ufunc calls) against np.clip, bit for bit: signed
    zeros, NaN, infinities, at every SIMD tail length."""
    from hfa_marl.envs.world import PI32, _clip

    rng = np.random.default_rng(0)
    special = np.array([-0.0, 0.0, np.nan, -1, 1, 100, 101, -np.inf, np.inf, 50.5,
                        3.5, -3.5], dtype=np.float32)
    for lo, hi in ((np.float32(0), np.float32(100)), (-PI32, np.float32(3.1))):
        for n in (1, 3, 7, 8, 15, 16, 17, 31, 64, 100, 1000):
            a = rng.choice(special, n)
            want = np.clip(a, lo, hi)
            got = a.copy()
            _clip(got, lo, hi)
            np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))
