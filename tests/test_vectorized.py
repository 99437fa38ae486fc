"""The vectorized runtime against the reference runtime (and the training session,
which runs the reference runtime): the same actions tick for tick, deterministic and
stochastic leaves, hand-written functions, NaN features."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl import (
    HFA,
    DecisionTree,
    Function,
    GroundingError,
    Runner,
    State,
    Tree,
    VectorRuntime,
    hand_written,
)
from hfa_marl.rng import agent_keys

KINDS = ["continuous", "toroidal", "categorical"]


def noisy_go_to(seed: int = 0) -> HFA:
    """A go-to(A) whose trees have impure leaves (label noise), so stochastic and
    deterministic runs differ."""
    rng = np.random.default_rng(seed)
    n = 300
    x = np.column_stack(
        [rng.uniform(0, 30, n), rng.uniform(-np.pi, np.pi, n), rng.integers(0, 2, n)]
    )
    y = np.where(
        x[:, 0] < 3,
        "done",
        np.where(
            np.abs(x[:, 1]) < 0.4, "forward", np.where(x[:, 1] > 0, "left", "right")
        ),
    ).astype(object)
    flip = rng.random(n) < 0.2
    y[flip] = rng.choice(["forward", "left", "right"], flip.sum())
    tree = DecisionTree(kinds=KINDS, min_leaf=2).fit(x, y.astype(str))
    return hand_written(
        "go-to",
        [
            ("forward", "forward"),
            ("left", "rotate-left"),
            ("right", "rotate-right"),
            ("done", "done"),
        ],
        [("distance-to(A)", "continuous"), ("angle-to(A)", "toroidal")],
        {
            "start": Tree(tree),
            "forward": Tree(tree),
            "left": Tree(tree),
            "right": Tree(tree),
        },
        parameters=["A"],
    )


def shuttle(g: HFA) -> HFA:
    """Back and forth between station and food: two nodes of the same HFA with
    different bindings, switching on the child's done flag."""
    x = np.array([[0.0, 0.0], [0.0, 1.0]] * 3)
    tree_a = DecisionTree(kinds=["continuous", "categorical"]).fit(
        x, np.array(["to-station", "to-food"] * 3)
    )
    tree_b = DecisionTree(kinds=["continuous", "categorical"]).fit(
        x, np.array(["to-food", "to-station"] * 3)
    )
    return hand_written(
        "shuttle",
        [State("to-station", g, {"A": "station"}), State("to-food", g, {"A": "food"})],
        [("x", "continuous")],
        {"start": "to-station", "to-station": Tree(tree_a), "to-food": Tree(tree_b)},
    )


def random_obs(rng: np.random.Generator, n: int) -> np.ndarray:
    obs = np.empty((n, 6))
    obs[:, 0] = rng.uniform(0, 1, n)
    obs[:, [1, 3]] = rng.uniform(0, 12, (n, 2))
    obs[:, [2, 4]] = rng.uniform(-np.pi, np.pi, (n, 2))
    obs[:, 5] = rng.integers(0, 2, n)
    return obs


@pytest.mark.parametrize("stochastic", [False, True])
def test_vectorized_equals_reference_tick_for_tick(world, stochastic):
    h = shuttle(noisy_go_to())
    n, ticks = 40, 120
    keys = agent_keys(7, n)
    vec = VectorRuntime(h, world, stochastic=stochastic)
    vec.reset(keys)
    refs = [Runner(h, world, stochastic=stochastic) for _ in range(n)]
    for r, k in zip(refs, keys, strict=True):
        r.reset(int(k))
    rng = np.random.default_rng(3)
    for t in range(ticks):
        obs = random_obs(rng, n)
        a_vec = vec.step(obs)
        a_ref = np.array([r.step(obs[i]) for i, r in enumerate(refs)])
        np.testing.assert_array_equal(a_vec, a_ref, err_msg=f"tick {t}")
        for i in (0, n // 2, n - 1):
            assert vec.paths(i) == refs[i].path()


def test_stochastic_frequencies_match_leaf_proportions(world):
    """Independent streams (different keys per runtime) still give the same action
    frequencies, and those are the leaf proportions."""
    g = noisy_go_to(1)
    top = hand_written("top", [State("go", g, {"A": "food"})], [], {"start": "go"})
    n = 4000
    obs = np.zeros((n, 6))
    obs[:, 3] = 20.0  # far from food
    obs[:, 4] = 1.5  # food to the left
    counts = []
    for runtime_keys in (agent_keys(1, n), agent_keys(2, n)):
        vec = VectorRuntime(top, world, stochastic=True)
        vec.reset(runtime_keys)
        for _ in range(3):  # top start; go-to start; its first decision
            vec.step(obs)
        counts.append(np.bincount(vec.state[1], minlength=5) / n)
    tree = g.transitions[0].tree
    leaf = tree.apply_one([20.0, 1.5, 0.0])
    expect = np.zeros(5)
    for cls, p in zip(tree.classes_, tree.tree_.proba[leaf], strict=True):
        expect[g.state_index(str(cls))] = p
    for c in counts:
        np.testing.assert_allclose(c, expect, atol=0.03)
    # and the reference runtime gives the same distribution with its own keys
    ref_states = []
    for k in agent_keys(3, 1500):
        r = Runner(top, world, stochastic=True)
        r.reset(int(k))
        for _ in range(3):
            r.step(obs[0])
        ref_states.append(r.root.children[1].state)
    np.testing.assert_allclose(
        np.bincount(ref_states, minlength=5) / 1500, expect, atol=0.04
    )


def test_deterministic_ignores_keys(world):
    h = shuttle(noisy_go_to())
    obs = random_obs(np.random.default_rng(0), 10)
    outs = []
    for seed in (1, 2):
        vec = VectorRuntime(h, world, stochastic=False)
        vec.reset(agent_keys(seed, 10))
        outs.append([vec.step(obs).copy() for _ in range(20)])
    np.testing.assert_array_equal(np.array(outs[0]), np.array(outs[1]))


def test_compiles_each_distinct_node_once(world):
    h = shuttle(noisy_go_to())
    vec = VectorRuntime(h, world)
    names = [(n.hfa.name, tuple(sorted(n.binding.items()))) for n in vec.nodes]
    assert names == [
        ("shuttle", ()),
        ("go-to", (("A", "station"),)),
        ("go-to", (("A", "food"),)),
    ]


def test_step_checks_shapes(world):
    vec = VectorRuntime(shuttle(noisy_go_to()), world)
    vec.reset(agent_keys(0, 3))
    with pytest.raises(ValueError, match=r"shape \(3, 6\)"):
        vec.step(np.zeros((2, 6)))


def test_a_vectorized_function_runs_in_the_reference_runtime_too(world):
    def fn(f, done):  # array in, list out: only works on arrays
        return ["left" if v > 0 else "fwd" for v in f["x"]]

    h = hand_written(
        "v", [("fwd", "forward"), ("left", "rotate-left")], [("x", "continuous")],
        {"start": "fwd", "fwd": Function(fn, ("fwd", "left"), vectorized=True)},
    )
    obs = random_obs(np.random.default_rng(1), 6) - 0.5
    vec = VectorRuntime(h, world)
    vec.reset(agent_keys(0, 6))
    refs = [Runner(h, world) for _ in range(6)]
    for r in refs:
        r.reset(0)
    for _ in range(4):
        np.testing.assert_array_equal(
            vec.step(obs), [r.step(obs[i]) for i, r in enumerate(refs)])


@pytest.mark.parametrize("n", [2, 60])
def test_nan_features_go_the_same_way_in_both_runtimes(world, n):
    h = shuttle(noisy_go_to())
    obs = random_obs(np.random.default_rng(2), n)
    obs[:, 3] = np.nan  # distance-to(food) unknown
    vec = VectorRuntime(h, world, stochastic=False)
    vec.reset(agent_keys(0, n))
    refs = [Runner(h, world, stochastic=False) for _ in range(n)]
    for r in refs:
        r.reset(0)
    for _ in range(30):
        np.testing.assert_array_equal(
            vec.step(obs), [r.step(obs[i]) for i, r in enumerate(refs)])


def test_bind_must_be_a_mapping_of_names(world):
    g = noisy_go_to()
    with pytest.raises(GroundingError, match="mapping"):
        Runner(g, world, bind="station")
    with pytest.raises(GroundingError, match="names"):
        VectorRuntime(g, world, bind={"A": 3})


def test_the_session_the_reference_and_the_vectorized_runtime_agree(world):
    """One tick implementation: a session running a learned HFA autonomously (the
    reference runtime on the session's own HFA), a Runner and the vectorized runtime
    give the same actions and paths, tick for tick, on stochastic leaves (a session
    always draws, as the paper's experiments did)."""
    from hfa_marl import TrainingSession
    from hfa_marl.rng import agent_keys as keys_of

    h = noisy_go_to(4)
    s = TrainingSession(
        "go-to",
        [State("forward", "forward"), State("left", "rotate-left"),
         State("right", "rotate-right")],
        [("distance-to(A)", "continuous"), ("angle-to(A)", "toroidal")],
        parameters=["A"], seed=11)
    s.autonomous(h)
    rng = np.random.default_rng(5)
    for episode in range(3):
        s.start(world, 0, bind={"A": "food"})
        key = int(keys_of([11, episode], 1)[0])
        ref = Runner(h, world, bind={"A": "food"}, stochastic=True)
        ref.reset(key)
        vec = VectorRuntime(h, world, bind={"A": "food"}, stochastic=True)
        vec.reset(np.array([key], dtype=np.uint64))
        for t in range(80):
            row = random_obs(rng, 1)
            a = s.act(row[0])
            assert a == ref.step(row[0]) == int(vec.step(row)[0]), (episode, t)
            assert s.path() == ref.path() == vec.paths(0)
    assert not s.examples  # running what was learned records nothing


def _wrap_edge_values() -> list[float]:
    """Angles where a wrap can round differently: zeros, the tiniest negatives
    (whose ``x + 2pi`` rounds to 2pi), the ends of [-pi, pi) in float32 and
    float64, the short cut's own bounds and just past them, non-finite values."""
    f32 = np.float32
    tiny = [float(np.nextafter(f32(0), f32(-1))), -1e-300, -5e-324, -1e-17, -4.4e-16,
            -8.9e-16, -1e-15]
    ends = [np.pi, -np.pi, float(f32(np.pi)), -float(f32(np.pi)),
            float(np.nextafter(f32(np.pi), f32(0))), np.nextafter(np.pi, 0.0),
            np.nextafter(-np.pi, 0.0), 2 * np.pi, -2 * np.pi]
    bounds = [4.0, -4.0, np.nextafter(4.0, 5.0), np.nextafter(-4.0, -5.0), 7.0, -7.0]
    return [0.0, -0.0, *tiny, *ends, *bounds, np.nan, np.inf, -np.inf]


@pytest.mark.parametrize("dtype", [np.float32, np.float64, np.int64])
def test_wrap_column_gives_wrap_angles_bits(dtype):
    """The cheap wrap of the many-agent path: the reference wrap's bits (checked
    as integers: -0.0 and NaN included) on random angles in and out of its
    range and on the edge values, for each dtype a column may have."""
    from hfa_marl.angles import wrap_angles
    from hfa_marl.vectorized import wrap_column

    rng = np.random.default_rng(4)
    cases = [rng.uniform(-np.pi, np.pi, 10_000), rng.uniform(-4, 4, 10_000),
             rng.uniform(-20, 20, 1_000), np.zeros(0)]
    with np.errstate(invalid="ignore"):
        edge = np.array(_wrap_edge_values())
        cases += [edge, edge[np.isfinite(edge)], edge[np.abs(edge) <= 4]]
        for x in cases:
            if dtype is np.int64:
                x = np.trunc(x[np.isfinite(x)]).astype(np.int64)
            col = np.asarray(x).astype(dtype)
            want = wrap_angles(col.astype(np.float64))
            got = wrap_column(col)
            assert got.dtype == np.float64
            np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))
