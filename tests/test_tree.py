"""DecisionTree: C4.5 rules, pie-slice splits, the compiled form (CompiledTree), the
angle wrap and the file form."""

from __future__ import annotations

import copy
import itertools
import json
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hfa_marl import _c45
from hfa_marl.angles import wrap_angle, wrap_angles
from hfa_marl.compiled import CompiledTree
from hfa_marl.errors import NotFittedError, ValidationError
from hfa_marl.tree import DecisionTree

TWO_PI = 2 * math.pi
MIXED = ["continuous", "toroidal", "categorical"]
quick = settings(max_examples=30, deadline=None,
                 suppress_health_check=[HealthCheck.too_slow])


def mixed_data(seed: int, n: int, k: int = 3, noise: float = 0.2,
               grid: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Rows (continuous, angle, category) whose labels depend on all three."""
    rng = np.random.default_rng(seed)
    if grid:
        angle = rng.integers(0, 24, n) * (TWO_PI / 24) - math.pi
    else:
        angle = rng.uniform(-math.pi, math.pi, n)
    X = np.column_stack([rng.normal(size=n), angle, rng.integers(0, 3, n)])
    centre = rng.uniform(-math.pi, math.pi)
    y = (np.cos(angle - centre) > 0.4).astype(int) + (X[:, 0] > 0.5) * (X[:, 2] == 1)
    y = np.where(rng.random(n) < noise, rng.integers(0, k, n), y % k)
    return X, y


def leaf_of(tree: DecisionTree, row: np.ndarray) -> int:
    """A reference walk, written from the documented compiled form."""
    x = np.array(row, dtype=float)
    for j, kind in enumerate(tree.kinds_):
        if kind == "toroidal":
            x[j] = x[j] - TWO_PI * np.floor(x[j] / TWO_PI)
            if x[j] >= TWO_PI:
                x[j] = 0.0
    t = tree.tree_
    i = 0
    while t.feature[i] >= 0:
        v = x[t.feature[i]]
        inside = t.lo[i] <= v < t.hi[i]
        i = t.inside[i] if inside else t.outside[i]
    return int(t.leaf[i])


# -- C4.5 rules ------------------------------------------------------------------------


def test_threshold_gain_ratio_by_hand():
    # y = 0 0 1 0 1 1 on x = 1..6; cuts with >= 2 a side: nl = 2, 3, 4 (T = 3).
    # nl=2: 1 - 4/6 H(1/4) = 0.459148; nl=3: 1 - H(1/3) = 0.081704; nl=4 ties nl=2,
    # and the first wins: x <= 2 (the midpoint 2.5 moves down to the value 2).
    X = np.arange(1.0, 7.0)[:, None]
    g = _c45.Grower(X, np.array([0, 0, 1, 0, 1, 1]), [_c45.CONTINUOUS], 2, 2)
    [cand] = g.root_candidates()
    gain, split, feature, payload = cand.gain, cand.split_info, cand.feature, cand.split
    h = lambda p: -(p * math.log2(p) + (1 - p) * math.log2(1 - p))  # noqa: E731
    assert gain == pytest.approx(1 - 4 / 6 * h(1 / 4) - math.log2(3) / 6)
    assert gain == pytest.approx(0.194988, abs=1e-6)
    assert split == pytest.approx(h(1 / 3))
    assert feature == 0 and payload == _c45.ThresholdSplit(0, 2.0, 3.0)
    tree = DecisionTree(prune=False).fit(X, [0, 0, 1, 0, 1, 1])
    assert tree.tree_.lo[0] == -np.inf and tree.tree_.hi[0] == np.nextafter(2.0, 3.0)


def test_threshold_is_largest_training_value_below_midpoint():
    # x1 splits off class 2 first; below it x0 = 0..3 vs 10..13 has midpoint 6.5, and
    # the stored cut is 6: the largest value <= 6.5 in the whole column (C4.5's rule)
    X = np.array([[0.0, 0], [1, 0], [2, 0], [3, 0], [10, 0], [11, 0], [12, 0],
                  [13, 0], [4, 1], [5, 1], [6, 1], [7, 1]])
    y = np.array([0, 0, 0, 0, 1, 1, 1, 1, 2, 2, 2, 2])
    tree = DecisionTree(prune=False).fit(X, y)
    assert tree.tree_.feature[0] == 1 and tree.tree_.hi[0] == np.nextafter(0.0, 1.0)
    i = tree.tree_.inside[0]
    assert tree.tree_.feature[i] == 0 and tree.tree_.hi[i] == np.nextafter(6.0, 7.0)


def test_gain_ratio_choice_among_attributes():
    # a pure 2-way split on x0 vs a pure 4-way split on the category: both gain 1 bit,
    # the category's split information is 2 bits, so its gain ratio loses
    X = np.array([[0.0, 0], [0, 1], [1, 2], [1, 3]] * 4)
    y = np.array([0, 0, 1, 1] * 4)
    tree = DecisionTree(kinds=["continuous", "categorical"]).fit(X, y)
    assert tree.tree_.feature[0] == 0 and tree.n_leaves_ == 2


def test_iris_matches_j48():
    # Weka J48 -C 0.25 -M 2 on iris: petalwidth <= 0.6 (50), <= 1.7 & petallength
    # <= 4.9 (48/1), > 4.9 & petalwidth <= 1.5 (3), > 1.5 (3/1), > 1.7 (46/1)
    from sklearn.datasets import load_iris

    X, y = load_iris(return_X_y=True)
    tree = DecisionTree().fit(X, y)
    assert tree.n_nodes_ == 9 and tree.n_leaves_ == 5
    assert tree.tree_.feature[0] == 3 and tree.tree_.hi[0] == np.nextafter(0.6, 1)
    sizes = sorted(tree.tree_.counts.sum(axis=1).tolist())
    assert sizes == [3.0, 3.0, 46.0, 48.0, 50.0]
    assert (tree.predict(X) == y).mean() == pytest.approx(0.98)


WEATHER = """sunny 85 85 no no
sunny 80 90 yes no
overcast 83 86 no yes
rainy 70 96 no yes
rainy 68 80 no yes
rainy 65 70 yes no
overcast 64 65 yes yes
sunny 72 95 no no
sunny 69 70 no yes
rainy 75 80 no yes
sunny 75 70 yes yes
overcast 72 90 yes yes
overcast 81 75 no yes
rainy 71 91 yes no"""


def test_weather_matches_j48():
    # J48 on weather.numeric: outlook = sunny: humidity <= 75: yes (2), > 75: no (3);
    # overcast: yes (4); rainy: windy = TRUE: no (2), FALSE: yes (3)
    rows = [r.split() for r in WEATHER.splitlines()]
    outlook = {"sunny": 0, "overcast": 1, "rainy": 2}
    X = np.array([[outlook[r[0]], float(r[1]), float(r[2]), r[3] == "yes"]
                  for r in rows])
    y = [r[4] for r in rows]
    kinds = ["categorical", "continuous", "continuous", "categorical"]
    tree = DecisionTree(kinds=kinds).fit(X, y)
    assert tree.tree_.feature[0] == 0
    sunny = tree.tree_.inside[0]
    assert tree.tree_.feature[sunny] == 2
    assert tree.tree_.hi[sunny] == np.nextafter(75.0, 76.0)
    # counts are (no, yes); the last two are the default leaves of the outlook and
    # windy tests, holding those nodes' own counts
    leaves = sorted(map(tuple, tree.tree_.counts.tolist()))
    assert leaves == sorted([(0, 2), (3, 0), (0, 4), (2, 0), (0, 3), (2, 3), (5, 9)])
    assert (tree.predict(X) == np.array(y)).all()


def test_categorical_multiway_split_and_unseen_value():
    X = np.array([[0.0], [0], [0], [1], [1], [1], [2], [2], [2]])
    y = np.array(["a", "a", "a", "b", "b", "b", "c", "c", "c"])
    tree = DecisionTree(kinds=["categorical"]).fit(X, y)
    # a chain of equality tests, one per value, then the default leaf
    assert tree.n_leaves_ == 4
    assert list(tree.predict([[0], [1], [2]])) == ["a", "b", "c"]
    np.testing.assert_allclose(tree.predict_proba([[7.0]]), [[1 / 3, 1 / 3, 1 / 3]])
    for i in np.flatnonzero(tree.tree_.feature >= 0):
        assert tree.tree_.hi[i] == np.nextafter(tree.tree_.lo[i], np.inf)


def test_categorical_needs_two_branches_of_min_leaf():
    X = np.array([[0.0]] * 6 + [[1.0]])
    y = [0] * 6 + [1]
    assert DecisionTree(kinds=["categorical"]).fit(X, y).n_leaves_ == 1


def test_min_leaf_is_respected_by_thresholds():
    X, y = mixed_data(3, 300)
    tree = DecisionTree(min_leaf=7, prune=False).fit(X[:, :1], y)
    assert tree.tree_.counts.sum(axis=1).min() >= 7


# -- pie slices ------------------------------------------------------------------------


def test_arc_split_finds_wrapping_arc():
    rng = np.random.default_rng(0)
    a = rng.uniform(-math.pi, math.pi, 400)
    y = np.where(np.abs(a) < 0.5, "A", "B")  # A around 0 wraps in [0, 2pi)
    tree = DecisionTree(kinds=["toroidal"]).fit(a[:, None], y)
    assert tree.n_nodes_ == 3 and tree.depth_ == 1
    # stored as the non-wrapping complement with the children swapped
    assert 0.4 < tree.tree_.lo[0] < 0.6 and TWO_PI - 0.6 < tree.tree_.hi[0] < TWO_PI
    inside = tree.tree_.leaf[tree.tree_.inside[0]]
    assert tree.tree_.plurality[inside] == 1  # B
    q = np.array([[0.1], [-0.1], [TWO_PI - 0.1], [3.0], [-3.0], [0.45]])
    assert list(tree.predict(q)) == ["A", "A", "A", "B", "B", "A"]
    assert (tree.predict(a[:, None]) == y).all()
    # a threshold tree needs two cuts for the same partition
    assert DecisionTree().fit(a[:, None], y).n_nodes_ == 5


def test_arc_split_near_pi():
    rng = np.random.default_rng(1)
    a = rng.uniform(-math.pi, math.pi, 300)
    y = np.abs(a) > 2.5
    tree = DecisionTree(kinds=["toroidal"]).fit(a[:, None], y)
    assert tree.n_nodes_ == 3
    assert (tree.predict(a[:, None]) == y).all()


def test_angles_out_of_range_are_normalised():
    rng = np.random.default_rng(2)
    a = rng.uniform(-math.pi, math.pi, 200)
    y = (np.sin(a) > 0).astype(int)
    tree = DecisionTree(kinds=["toroidal"]).fit(a[:, None], y)
    for k in (-3, 1, 5):
        np.testing.assert_array_equal(tree.predict((a + k * TWO_PI)[:, None]),
                                      tree.predict(a[:, None]))
    assert tree.apply_one([-1e-300]) == tree.apply_one([0.0])  # 2pi clamps to 0


def bits(a) -> list[int]:
    return np.asarray(a, dtype=np.float64).view(np.int64).tolist()


@settings(max_examples=500, deadline=None)
@given(x=st.one_of(
    st.floats(allow_nan=False, allow_infinity=False),
    st.floats(-1e4, 1e4),
    st.integers(-10**6, 10**6).flatmap(lambda k: st.sampled_from(
        [np.nextafter(TWO_PI * k, -np.inf), TWO_PI * k,
         np.nextafter(TWO_PI * k, np.inf)])),
))
def test_wrap_angle_scalar_and_array_agree_bit_for_bit(x):
    x = float(x)
    one = wrap_angle(x)
    many = wrap_angles(np.array([x, x]))
    assert bits(many) == bits([one, one])
    assert 0.0 <= one < TWO_PI and not math.copysign(1.0, one) < 0
    # where the old expression stayed in range, nothing changed
    old = x - TWO_PI * math.floor(x / TWO_PI)
    old = 0.0 if old >= TWO_PI else old
    if 0.0 <= old:
        assert one == old


def test_wrap_angle_edges():
    below = [float(np.nextafter(TWO_PI * k, -np.inf)) for k in (17, 33, -19)]
    xs = [-0.0, 0.0, -5e-324, -1e-300, TWO_PI, -TWO_PI, 2 * TWO_PI, 5e-324, math.pi,
          -math.pi, 1.7976931348623157e308, -1.7976931348623157e308, *below]
    out = wrap_angles(np.array(xs))
    assert bits(out) == bits([wrap_angle(x) for x in xs])
    assert (out >= 0).all() and (out < TWO_PI).all() and not np.signbit(out).any()
    assert out[:7].tolist() == [0.0] * 7  # 2pi rounds onto 0, and so do tiny negatives
    assert out[7] == 5e-324 and out[8] == math.pi == out[9]
    assert all(TWO_PI - 1e-9 < v < TWO_PI for v in out[-3:])  # just below a turn
    assert wrap_angles(np.array([[np.nan, 1.0]])).shape == (1, 2)  # 2-D, NaN stays
    with np.errstate(invalid="ignore"):  # inf - inf
        assert np.isnan(wrap_angles(np.array([np.nan, np.inf]))).all()
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(ValueError, match="is not a finite angle"):
            wrap_angle(bad)


def assert_same_tree(t1: DecisionTree, t2: DecisionTree) -> None:
    np.testing.assert_array_equal(t1.tree_.feature, t2.tree_.feature)
    np.testing.assert_array_equal(t1.tree_.leaf, t2.tree_.leaf)
    np.testing.assert_array_equal(t1.tree_.counts, t2.tree_.counts)
    pairs1 = {frozenset(p) for p in zip(t1.tree_.inside, t1.tree_.outside, strict=True)}
    pairs2 = {frozenset(p) for p in zip(t2.tree_.inside, t2.tree_.outside, strict=True)}
    assert pairs1 == pairs2


@quick
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 250),
       c=st.floats(-50, 50, allow_nan=False), grid=st.booleans(),
       prune=st.booleans())
def test_rotation_invariance(seed, n, c, grid, prune):
    X, y = mixed_data(seed, n, grid=grid)
    rotated = X.copy()
    rotated[:, 1] += c
    t1 = DecisionTree(kinds=MIXED, prune=prune).fit(X, y)
    t2 = DecisionTree(kinds=MIXED, prune=prune).fit(rotated, y)
    assert_same_tree(t1, t2)
    Q, _ = mixed_data(seed + 1, 300, grid=grid)
    Q2 = Q.copy()
    Q2[:, 1] += c
    np.testing.assert_array_equal(t1.predict(Q), t2.predict(Q2))
    np.testing.assert_array_equal(t1.predict(X), t2.predict(rotated))


# -- prediction ------------------------------------------------------------------------


@quick
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 200), k=st.integers(1, 4))
def test_proba_rows_sum_to_one_and_argmax_is_predict(seed, n, k):
    X, y = mixed_data(seed, n, k=k, noise=0.4)
    tree = DecisionTree(kinds=MIXED).fit(X, y)
    Q, _ = mixed_data(seed + 7, 100)
    proba = tree.predict_proba(Q)
    assert proba.shape == (100, len(tree.classes_))
    np.testing.assert_allclose(proba.sum(axis=1), 1.0)
    np.testing.assert_array_equal(tree.classes_[proba.argmax(axis=1)], tree.predict(Q))


def test_plurality_ties_go_to_lowest_class():
    tree = DecisionTree().fit([[0.0]] * 4, ["b", "a", "b", "a"])
    assert tree.predict([[0.0]])[0] == "a"


@quick
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 300))
def test_all_compiled_paths_agree(seed, n):
    X, y = mixed_data(seed, n, noise=0.3)
    tree = DecisionTree(kinds=MIXED, prune=seed % 2 == 0).fit(X, y)
    Q, _ = mixed_data(seed + 3, 200)
    Q[:5, 2] = 9.0  # unseen categories
    Q[5:10, 1] += TWO_PI * 3  # angles far out of range
    leaves = tree.apply(Q)
    assert leaves.dtype == np.int64
    assert tree.apply(Q[:3]).tolist() == leaves[:3].tolist()  # the few-rows path
    assert [tree.apply_one(r) for r in Q] == leaves.tolist()
    assert [tree.apply_one(r.tolist()) for r in Q[:20]] == leaves[:20].tolist()
    assert [leaf_of(tree, r) for r in Q[:50]] == leaves[:50].tolist()
    t = tree.tree_
    for r, leaf in zip(Q[:50], leaves[:50].tolist(), strict=True):
        path = tree.decision_path(r)
        assert path[0] == 0 and t.is_leaf(path[-1]) and t.leaf[path[-1]] == leaf
        assert all(b in t.children(a) for a, b in itertools.pairwise(path))
        assert t.path_features(r) == (leaf, {int(t.feature[i]) for i in path[:-1]})
    np.testing.assert_array_equal(tree.predict(Q),
                                  tree.classes_[tree.tree_.plurality[leaves]])
    np.testing.assert_array_equal(tree.predict_proba(Q), tree.tree_.proba[leaves])


@pytest.mark.parametrize("prune", [True, False])
def test_batched_walk_is_chunked_consistently(prune):
    X, y = mixed_data(5, 400, noise=0.3)
    tree = DecisionTree(kinds=MIXED, prune=prune).fit(X, y)
    assert prune or tree.tree_._compact > 0  # the walk drops finished rows midway
    Q, _ = mixed_data(6, 40000)
    leaves = tree.apply(Q)
    sample = np.random.default_rng(0).choice(len(Q), 300, replace=False)
    assert [tree.apply_one(Q[i]) for i in sample] == leaves[sample].tolist()
    assert [tree.apply_one(q) for q in Q[:2000]] == leaves[:2000].tolist()


def test_compiled_tables():
    X, y = mixed_data(8, 300, noise=0.3)
    tree = DecisionTree(kinds=MIXED).fit(X, y)
    for name in ("feature", "inside", "outside", "leaf", "plurality"):
        assert getattr(tree.tree_, name).dtype == np.int64
    for name in ("lo", "hi", "counts", "proba", "cdf"):
        assert getattr(tree.tree_, name).dtype == np.float64
    leafy = tree.tree_.feature < 0
    assert (tree.tree_.leaf[leafy] >= 0).all() and (tree.tree_.leaf[~leafy] == -1).all()
    assert sorted(tree.tree_.leaf[leafy]) == list(range(tree.n_leaves_))
    assert (tree.tree_.cdf[:, -1] == 1.0).all()
    assert (np.diff(tree.tree_.cdf, axis=1) >= 0).all()
    np.testing.assert_allclose(tree.tree_.proba,
                               tree.tree_.counts / tree.tree_.counts.sum(1)[:, None])
    assert tree.kinds_ == tuple(MIXED) and tree.n_features_in_ == 3


def test_compiled_tree_holds_everything_derived():
    X, y = mixed_data(8, 300, noise=0.3)
    tree = DecisionTree(kinds=MIXED).fit(X, y)
    t = tree.tree_
    assert isinstance(t, CompiledTree) and t.kinds == tree.kinds_ == tuple(MIXED)
    assert (t.n_features, t.n_classes) == (3, len(tree.classes_))
    assert (t.n_nodes, t.n_leaves, t.depth) == (tree.n_nodes_, tree.n_leaves_,
                                                tree.depth_)
    assert t.n_nodes == len(t.feature) and t.counts.shape == (t.n_leaves, t.n_classes)
    assert t.toroidal.tolist() == [False, True, False]
    assert t.used_features == tree.used_features_ == tuple(
        sorted({int(f) for f in t.feature if f >= 0}))
    np.testing.assert_array_equal(t.pure, (t.counts > 0).sum(axis=1) == 1)
    assert t.pure.dtype == bool and t.pure.any() and not t.pure.all()
    for name in ("feature", "lo", "hi", "inside", "outside", "leaf", "counts", "proba",
                 "cdf", "plurality", "pure"):
        with pytest.raises(ValueError, match="read-only"):
            getattr(t, name)[0] = 0
    for i in range(t.n_nodes):
        if t.is_leaf(i):
            with pytest.raises(ValueError, match="is a leaf"):
                t.children(i)
        else:
            assert t.children(i) == (t.inside[i], t.outside[i])
    np.testing.assert_array_equal(t.prepare(X)[:, 1], wrap_angles(X[:, 1]))
    np.testing.assert_array_equal(t.apply(X), tree.apply(X))
    assert t.decision_path(X[0]) == tree.decision_path(X[0])
    # the estimator keeps no copies of the arrays
    for old in ("node_feature_", "node_lo_", "node_hi_", "node_inside_",
                "node_outside_", "node_leaf_", "leaf_counts_", "leaf_proba_",
                "leaf_cdf_", "leaf_plurality_"):
        assert not hasattr(tree, old)
    assert tree.decision_path([0.0, 0.0, 0.0])[0] == 0


def test_pickle_and_deepcopy_rebuild_the_compiled_tree():
    import pickle

    X, y = mixed_data(9, 300, noise=0.3)
    tree = DecisionTree(kinds=MIXED, stochastic=True, random_state=2).fit(X, y)
    Q, _ = mixed_data(10, 500)
    for other in (pickle.loads(pickle.dumps(tree)), copy.deepcopy(tree)):
        assert other.to_dict() == tree.to_dict()
        np.testing.assert_array_equal(other.apply(Q), tree.apply(Q))
        assert other.tree_._py_nodes == tree.tree_._py_nodes
        assert other.tree_._compact == tree.tree_._compact
        assert not other.tree_.counts.flags.writeable
    assert not hasattr(pickle.loads(pickle.dumps(DecisionTree())), "tree_")


def test_compiled_tree_by_hand_and_its_checks():
    t = CompiledTree(["continuous"], [0, -1, -1], [-np.inf] * 3, [1.0, np.inf, np.inf],
                     [1, -1, -1], [2, -1, -1], [-1, 0, 1], [[3.0, 1.0], [0.0, 2.0]])
    assert t.apply([[0.5], [1.5]]).tolist() == [0, 1]
    assert t.decision_path([1.5]) == (0, 2) and t.path_features([0.5]) == (0, {0})
    assert t.pure.tolist() == [False, True] and t.depth == 1
    assert t.draw(0, 0.8) == 1 and t.draw_many([0, 1], [0.1, 0.0]).tolist() == [0, 1]
    single = CompiledTree(["toroidal"], [-1], [-np.inf], [np.inf], [-1], [-1], [0],
                          [[1.0]])
    assert single.decision_path([123.0]) == (0,) and single.path_features([1.0]) == (
        0, set())
    good = dict(kinds=["continuous"], feature=[0, -1, -1], lo=[-np.inf] * 3,
                hi=[1.0, np.inf, np.inf], inside=[1, -1, -1], outside=[2, -1, -1],
                leaf=[-1, 0, 1], counts=[[1.0], [1.0]])
    for change, message in [
        ({"kinds": ["angle"]}, "angle"),
        ({"hi": [1.0, np.inf]}, "hi has 2 nodes"),
        ({"counts": [1.0, 1.0]}, "counts must be 2-D"),
        ({"feature": [1, -1, -1]}, "tests column 1"),
        ({"leaf": [-1, 0, 2]}, "valid leaf id"),
        ({"inside": [0, -1, -1]}, "child out of"),
        ({"inside": [2, -1, -1]}, "do not form a tree"),
    ]:
        with pytest.raises(ValueError, match=message):
            CompiledTree(**{**good, **change})
    angle_first = DecisionTree.from_dict({**HAND, "kinds": ["toroidal", "continuous"]})
    for walk in (angle_first.tree_.decision_path, angle_first.tree_.path_features,
                 angle_first.apply_one):
        with pytest.raises(ValueError, match=r"row\[0\] = inf is not a finite angle"):
            walk([math.inf, 0.0])
    assert single.apply_one([math.inf]) == 0  # an angle no test reads is not checked


def test_draw_matches_searchsorted_and_draw_many():
    tree = DecisionTree.from_dict({
        "classes": ["a", "b", "c", "d"], "kinds": ["continuous"],
        "nodes": [{"feature": 0, "lo": "-inf", "hi": 0.0, "inside": 1, "outside": 2},
                  {"leaf": 0}, {"leaf": 1}],
        "leaves": [[1, 0, 2, 1], [0.1, 0.2, 0.7, 0]],
    })
    rng = np.random.default_rng(0)
    u = np.concatenate([rng.random(2000), tree.tree_.cdf.ravel(),
                        [0.0, np.nextafter(1.0, 0.0)]])
    u = u[u < 1.0]
    leaves = rng.integers(0, 2, len(u))
    many = tree.draw_many(leaves, u)
    one = [tree.draw(int(lf), float(x)) for lf, x in zip(leaves, u, strict=True)]
    ref = [min(int(np.searchsorted(tree.tree_.cdf[lf], x, side="right")), 3)
           for lf, x in zip(leaves, u, strict=True)]
    assert many.tolist() == one == ref
    # zero-probability classes are never drawn
    assert 3 not in [c for c, lf in zip(one, leaves, strict=True) if lf == 1]
    assert 1 not in [c for c, lf in zip(one, leaves, strict=True) if lf == 0]


def test_stochastic_draws_follow_leaf_proportions():
    y = ["a"] * 20 + ["b"] * 50 + ["c"] * 30
    tree = DecisionTree(stochastic=True, random_state=0).fit(np.zeros((100, 1)), y)
    assert tree.n_leaves_ == 1
    draws = tree.predict(np.zeros((30000, 1)))
    observed = np.array([(draws == c).sum() for c in "abc"])
    expected = np.array([0.2, 0.5, 0.3]) * len(draws)
    chi2 = ((observed - expected) ** 2 / expected).sum()
    assert chi2 < 13.8  # 99.9% quantile with 2 degrees of freedom
    assert (tree.predict_proba(np.zeros((1, 1))) == [[0.2, 0.5, 0.3]]).all()


def test_stochastic_predict_is_repeatable_with_a_seed():
    X, y = mixed_data(11, 300, noise=0.5)
    fit = lambda seed: DecisionTree(  # noqa: E731
        kinds=MIXED, stochastic=True, random_state=seed).fit(X, y)
    a, b, c = fit(42).predict(X), fit(42).predict(X), fit(43).predict(X)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, c)
    gen = np.random.default_rng(5)
    assert DecisionTree(stochastic=True, random_state=gen).fit(X, y).rng_ is gen


def test_tiny_data_gives_a_leaf():
    tree = DecisionTree(kinds=MIXED).fit([[0.5, 1.0, 2.0]], ["search"])
    assert tree.n_leaves_ == 1 and tree.depth_ == 0
    assert list(tree.predict([[9.0, -4.0, 1.0]])) == ["search"]
    assert tree.apply_one([0.0, 0.0, 0.0]) == 0
    one_class = DecisionTree().fit(np.arange(10.0)[:, None], [3] * 10)
    assert one_class.n_leaves_ == 1 and one_class.predict([[1.0]])[0] == 3


def test_pruning_shrinks_noisy_trees_without_hurting_accuracy():
    X, y = mixed_data(21, 3000, noise=0.3)
    Q, yq = mixed_data(22, 3000, noise=0.0)
    grown = DecisionTree(kinds=MIXED, prune=False).fit(X, y)
    pruned = DecisionTree(kinds=MIXED).fit(X, y)
    harsh = DecisionTree(kinds=MIXED, confidence=0.01).fit(X, y)
    assert pruned.n_leaves_ < grown.n_leaves_ / 2
    assert harsh.n_leaves_ <= pruned.n_leaves_
    acc = lambda t: (t.predict(Q) == yq).mean()  # noqa: E731
    assert acc(pruned) >= acc(grown) - 0.02


@quick
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(20, 300))
def test_pruned_tree_keeps_its_cases_consistent(seed, n):
    # after collapse, pruning and subtree raising every node's cases are its
    # children's cases, routed by its test, and its counts are theirs
    X, y = mixed_data(seed, n, noise=0.4)
    codes = [_c45.CONTINUOUS, _c45.TOROIDAL, _c45.CATEGORICAL]
    g = _c45.Grower(X, y, codes, 3, 2)
    root = g.grow()
    p = _c45.Pruner(g.X, g.y, 3, 0.25)
    p.collapse(root)
    p.prune(root)
    stack = [root]
    while stack:
        node = stack.pop()
        np.testing.assert_array_equal(node.counts,
                                      np.bincount(g.y[node.rows], minlength=3))
        if node.feature < 0:
            continue
        parts = _c45.route(node, node.rows, g.X)
        assert len(parts) == len(node.children)
        for ch, part in zip(node.children, parts, strict=True):
            assert sorted(ch.rows.tolist()) == sorted(part.tolist())
        stack.extend(node.children)


def test_raising_over_a_categorical_test_adds_branches_for_new_values():
    # J48 has a branch per value of the attribute; ours has one per value seen, so
    # cases with another value get a new branch (in sorted place) when raised in
    X = np.array([[0.0], [0], [2], [2], [1], [1]])
    y = np.array([0, 0, 1, 1, 1, 0])
    node = _c45.GrowNode(np.arange(4), np.array([2, 2]))
    node.feature, node.values = 0, np.array([0.0, 2.0])
    node.children = [_c45.GrowNode(np.arange(2), np.array([2, 0])),
                     _c45.GrowNode(np.arange(2, 4), np.array([0, 2]))]
    p = _c45.Pruner(X, y, 2, 0.25)
    node.est = sum(p.prune(ch) for ch in node.children)
    assert node.est == pytest.approx(p.est_dist([2, 0]) + p.est_dist([0, 2]))
    # the two value-1 cases, scored as an empty branch of their own
    extra = p.est_branch(node, np.array([4, 5]))
    assert extra == pytest.approx(node.est + p.est_dist([1, 1]))
    p.redistribute(node, np.arange(6))
    assert node.values.tolist() == [0.0, 1.0, 2.0]
    assert [ch.rows.tolist() for ch in node.children] == [[0, 1], [4, 5], [2, 3]]
    assert node.counts.tolist() == [3, 3]


def test_pessimistic_error_bound():
    p = _c45.Pruner(np.zeros((1, 1)), np.zeros(1, dtype=np.int64), 2, 0.25)
    # no errors: the exact binomial bound (C4.5 book: U25%(6, 0) = 0.206)
    assert p.add_errs(6, 0) / 6 == pytest.approx(0.206, abs=1e-3)
    assert p.add_errs(1, 0) == pytest.approx(0.75)
    assert p.add_errs(6, 6) == 0.0
    halfway = (p.add_errs(6, 0) + p.add_errs(6, 1)) / 2
    assert p.add_errs(6, 0.5) == pytest.approx(halfway)
    # otherwise the normal approximation with z = 0.6745 (as J48 and C4.5's code)
    n, e, z = 16, 3, 0.6745
    f = e + 0.5
    u = n * (f + z * z / 2 + z * math.sqrt(f * (1 - f / n) + z * z / 4)) / (n + z * z)
    assert p.add_errs(n, e) == pytest.approx(u - e, abs=1e-4)
    assert (e + p.add_errs(n, e)) / n == pytest.approx(0.2957, abs=1e-4)


# -- fixed trees and the file form -----------------------------------------------------

HAND = {
    "classes": ["go", "stop"],
    "kinds": ["continuous", "toroidal"],
    "nodes": [
        {"feature": 0, "lo": "-inf", "hi": 1.0, "inside": 1, "outside": 2},
        {"leaf": 0},
        {"feature": 1, "lo": 1.0, "hi": 2.0, "inside": 3, "outside": 4},
        {"leaf": 1},
        {"leaf": 2},
    ],
    "leaves": [[1, 0], [0, 1], [3, 1]],
}


def test_hand_written_tree():
    tree = DecisionTree.from_dict(HAND)
    got = tree.predict([[0.5, 0.0], [2.0, 1.5], [2.0, 1.5 + TWO_PI], [2.0, 0.5]])
    assert list(got) == ["go", "stop", "stop", "go"]
    again = DecisionTree.from_dict(json.loads(json.dumps(tree.to_dict())))
    assert again.to_dict() == tree.to_dict()


def test_constant_tree():
    tree = DecisionTree.constant(["wander", "home"], "wander", 2)
    assert list(tree.classes_) == ["home", "wander"]
    assert list(tree.predict(np.zeros((3, 2)))) == ["wander"] * 3
    assert tree.apply_one([1.0, 2.0]) == 0 and tree.draw(0, 0.999) == 1
    no_features = DecisionTree.constant([1, 2], 2, 0)
    assert no_features.predict(np.zeros((2, 0))).tolist() == [2, 2]
    with pytest.raises(ValidationError, match="label 'x' is not one of"):
        DecisionTree.constant(["a"], "x", 1)
    with pytest.raises(ValidationError, match="kinds"):
        DecisionTree.constant(["a"], "a", 2, kinds=["toroidal"])


@quick
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 200), labels=st.booleans(),
       stochastic=st.booleans())
def test_json_round_trip(seed, n, labels, stochastic):
    X, y = mixed_data(seed, n, noise=0.3)
    if labels:
        y = np.array(["idle", "seek", "flee"])[y]
    tree = DecisionTree(kinds=MIXED, stochastic=stochastic, random_state=seed % 1000,
                        min_leaf=1 + seed % 3, confidence=0.1 + (seed % 4) / 10,
                        prune=seed % 5 != 0).fit(X, y)
    d = tree.to_dict()
    text = json.dumps(d, allow_nan=False)
    back = DecisionTree.from_dict(json.loads(text))
    assert back.to_dict() == d
    assert back.get_params() | {"kinds": None} == tree.get_params() | {"kinds": None}
    Q, _ = mixed_data(seed + 1, 100)
    np.testing.assert_array_equal(back.predict(Q), tree.predict(Q))
    np.testing.assert_array_equal(back.predict_proba(Q), tree.predict_proba(Q))
    np.testing.assert_array_equal(back.tree_.cdf, tree.tree_.cdf)
    assert back.classes_.tolist() == tree.classes_.tolist()


def broken(change):
    d = copy.deepcopy(HAND)
    change(d)
    return d


def _set(path, value):
    def change(d):
        *head, last = path
        for key in head:
            d = d[key]
        d[last] = value
    return change


def _delete(path):
    def change(d):
        *head, last = path
        for key in head:
            d = d[key]
        del d[last]
    return change


BAD = [
    ([], "tree: expected an object"),
    ({**HAND, "extra": 1}, "tree: unknown field 'extra'"),
    (broken(_delete(["classes"])), "tree.classes: missing field"),
    (broken(_set(["classes"], "go")), "tree.classes: expected a list"),
    (broken(_set(["classes"], [])), "tree.classes: needs at least one class"),
    (broken(_set(["classes"], ["stop", "go"])),
     "tree.classes[1]: classes must be sorted"),
    (broken(_set(["classes"], ["go", 3])), "tree.classes[1]: 3 is not a label"),
    (broken(_set(["kinds", 1], "angular")), "tree.kinds[1]: unknown feature kind"),
    (broken(_set(["kinds", 1], 7)), "tree.kinds[1]: expected a kind name"),
    (broken(_set(["kinds"], ["continuous"])),
     "tree.nodes[2].feature: feature index 1 out of range [0, 1)"),
    (broken(_set(["format"], "other")), "tree.format: expected"),
    (broken(_set(["version"], 2)), "tree.version: unknown version 2"),
    (broken(_set(["params"], {"min_leaf": 0})), "tree.params.min_leaf: must be an int"),
    (broken(_set(["params"], {"depth": 3})), "tree.params: unknown field 'depth'"),
    (broken(_set(["params"], {"confidence": 0.9})), "tree.params.confidence: must be"),
    (broken(_set(["nodes"], [])), "tree.nodes: needs at least one node"),
    (broken(_set(["nodes", 3], "leaf")), "tree.nodes[3]: expected an object"),
    (broken(_set(["nodes", 2, "inside"], 9)),
     "tree.nodes[2].inside: node index 9 out of range [0, 5)"),
    (broken(_set(["nodes", 2, "inside"], -1)), "tree.nodes[2].inside: node index -1"),
    (broken(_set(["nodes", 2, "inside"], 1.5)),
     "tree.nodes[2].inside: expected an int"),
    (broken(_set(["nodes", 2, "inside"], True)),
     "tree.nodes[2].inside: expected an int"),
    (broken(_set(["nodes", 2, "inside"], 0)),
     "tree.nodes[2].inside: node 0 is the root"),
    (broken(_set(["nodes", 2, "inside"], 1)),
     "tree.nodes[2].inside: node 1 already has a parent"),
    (broken(_set(["nodes", 2, "inside"], 2)),
     "tree.nodes[2].inside: node 2 already has a parent"),
    (broken(_set(["nodes", 2, "outside"], 3)),
     "tree.nodes[2].outside: node 3 already has a parent"),
    (broken(_delete(["nodes", 2, "hi"])), "tree.nodes[2].hi: missing field"),
    (broken(_set(["nodes", 2, "hi"], float("nan"))), "tree.nodes[2].hi: bound is NaN"),
    (broken(_set(["nodes", 2, "hi"], "NaN")), "tree.nodes[2].hi: expected a number"),
    (broken(_set(["nodes", 2, "hi"], 0.5)), "tree.nodes[2]: lo 1.0 > hi 0.5"),
    (broken(_set(["nodes", 2, "feature"], 2)),
     "tree.nodes[2].feature: feature index 2 out of range [0, 2)"),
    (broken(_set(["nodes", 2, "feature"], "x")), "tree.nodes[2].feature: expected an"),
    (broken(_set(["nodes", 2, "typo"], 1)), "tree.nodes[2]: unknown field 'typo'"),
    (broken(_set(["nodes", 3], {"leaf": 5})),
     "tree.nodes[3].leaf: leaf index 5 out of range [0, 3)"),
    (broken(_set(["nodes", 3], {"leaf": 0})),
     "tree.nodes[3].leaf: leaf 0 is already used by nodes[1]"),
    (broken(_set(["nodes", 3], {"leaf": 1, "hi": 2})), "tree.nodes[3]: unknown field"),
    (broken(lambda d: d["leaves"].append([1, 1])), "tree.leaves[3]: no node uses"),
    (broken(_set(["leaves", 1], [0, 0])), "tree.leaves[1]: all counts are zero"),
    (broken(_set(["leaves", 1], [0, -1])), "tree.leaves[1][1]: a count must be"),
    (broken(_set(["leaves", 1], [0, float("inf")])), "tree.leaves[1][1]: a count"),
    (broken(_set(["leaves", 1], [1])), "tree.leaves[1]: expected a list of 2"),
    (broken(_set(["leaves", 1], "1")), "tree.leaves[1]: expected a list of 2"),
    (broken(_set(["leaves"], [])), "tree.leaves: needs at least one leaf"),
]


@pytest.mark.parametrize(("data", "message"), BAD, ids=[m for _, m in BAD])
def test_from_dict_rejects(data, message):
    with pytest.raises(ValidationError) as err:
        DecisionTree.from_dict(data)
    assert str(err.value).startswith(message), str(err.value)


def test_from_dict_rejects_cycles_and_unreachable_nodes():
    d = {"classes": [0, 1], "kinds": ["continuous"], "leaves": [[1, 0], [0, 1]],
         "nodes": [{"feature": 0, "lo": None, "hi": 0, "inside": 1, "outside": 2},
                   {"leaf": 0}, {"leaf": 1},
                   {"feature": 0, "lo": None, "hi": 0, "inside": 4, "outside": 5},
                   {"feature": 0, "lo": None, "hi": 0, "inside": 3, "outside": 6},
                   {"leaf": 2}, {"leaf": 3}]}
    d["leaves"] += [[1, 1], [2, 1]]
    with pytest.raises(ValidationError, match=r"^tree\.nodes\[3\]: not reachable"):
        DecisionTree.from_dict(d)
    with pytest.raises(ValidationError, match=r"^hfa\.states\[0\]\.tree\.nodes\[3\]"):
        DecisionTree.from_dict(d, where="hfa.states[0].tree")


def test_from_dict_never_leaks_builtin_errors():
    rng = np.random.default_rng(0)
    good = DecisionTree(kinds=MIXED).fit(*mixed_data(0, 200)).to_dict()
    junk = [None, 0, -1, 10**30, 1.5, "x", [], {}, [0], {"leaf": 0}, float("nan")]
    for _ in range(400):
        d = copy.deepcopy(good)
        target = d
        key = rng.choice(list(d))
        value = d[key]
        while isinstance(value, list | dict) and value and rng.random() < 0.7:
            target = value
            key = (rng.integers(len(value)) if isinstance(value, list)
                   else rng.choice(list(value)))
            value = target[key]
        target[key] = junk[rng.integers(len(junk))]
        try:
            DecisionTree.from_dict(d)
        except ValidationError as err:
            assert str(err).startswith("tree")
    DecisionTree.from_dict(good)


def test_from_dict_accepts_null_bounds():
    d = copy.deepcopy(HAND)
    d["nodes"][0]["lo"] = None
    d["nodes"][0]["hi"] = 1
    assert DecisionTree.from_dict(d).tree_.lo[0] == -np.inf


# -- parameters and errors -------------------------------------------------------------


@pytest.mark.parametrize(("params", "message"), [
    ({"min_leaf": 0}, "The 'min_leaf' parameter of DecisionTree must be an int >= 1. "
                      "Got 0 instead."),
    ({"min_leaf": 2.0}, "The 'min_leaf' parameter of DecisionTree must be an int"),
    ({"min_leaf": True}, "The 'min_leaf' parameter"),
    ({"confidence": 0.7}, "The 'confidence' parameter of DecisionTree must be a float "
                          "in (0, 0.5]. Got 0.7 instead."),
    ({"confidence": 0}, "The 'confidence' parameter"),
    ({"stochastic": "yes"}, "The 'stochastic' parameter of DecisionTree must be a "
                            "bool. Got 'yes' instead."),
    ({"prune": 1}, "The 'prune' parameter of DecisionTree must be a bool."),
    ({"random_state": -1}, "The 'random_state' parameter of DecisionTree must be None"),
    ({"random_state": "seed"}, "The 'random_state' parameter"),
    ({"kinds": ["continuous"]}, "The 'kinds' parameter of DecisionTree names 1 kinds "
                                "but X has 3 columns."),
    ({"kinds": ["continuous", "angle", "categorical"]},
     "The 'kinds' parameter of DecisionTree must name a kind per column"),
    ({"kinds": "continuous"}, "The 'kinds' parameter of DecisionTree must be None or"),
])
def test_parameter_errors(params, message):
    X, y = mixed_data(0, 20)
    tree = DecisionTree(**params)  # __init__ only stores
    with pytest.raises(ValidationError) as err:
        tree.fit(X, y)
    assert str(err.value).startswith(message), str(err.value)


def test_data_errors():
    X, y = mixed_data(0, 20)
    with pytest.raises(ValueError, match="at least one example"):
        DecisionTree().fit(np.zeros((0, 2)), [])
    with pytest.raises(ValueError, match=r"X\[3, 1\] is nan"):
        bad = X.copy()
        bad[3, 1] = np.nan
        DecisionTree().fit(bad, y)
    with pytest.raises(ValueError, match="one label per row"):
        DecisionTree().fit(X, y[:-1])
    with pytest.raises(ValueError, match="must be 2-D"):
        DecisionTree().fit(X[:, 0], y)
    with pytest.raises(ValueError, match="cannot be sorted"):
        DecisionTree().fit(X[:2], np.array(["a", 1], dtype=object))
    tree = DecisionTree(kinds=MIXED).fit(X, y)
    with pytest.raises(ValueError, match="X has 2 columns, but this DecisionTree "
                                         "expects 3"):
        tree.predict(X[:, :2])
    with pytest.raises(ValueError, match="row has 2 values, but this DecisionTree "
                                         "expects 3"):
        tree.apply_one([1.0, 2.0])
    with pytest.raises(ValueError, match="NaN"):
        tree.predict([[0.0, np.nan, 0.0]])
    with pytest.raises(ValueError, match="infinite angle"):
        tree.predict([[0.0, np.inf, 0.0]])
    angle_first = DecisionTree.from_dict({**HAND, "kinds": ["toroidal", "continuous"]})
    with pytest.raises(ValueError, match=r"row\[0\] = nan is not a finite angle"):
        angle_first.apply_one([np.nan, 0.0])
    assert tree.predict(np.zeros((0, 3))).shape == (0,)


def test_not_fitted():
    tree = DecisionTree()
    for call in (lambda: tree.predict([[0.0]]), lambda: tree.predict_proba([[0.0]]),
                 lambda: tree.apply([[0.0]]), lambda: tree.apply_one([0.0]),
                 tree.to_dict, lambda: tree.n_leaves_):
        with pytest.raises(NotFittedError, match="not fitted yet"):
            call()
    for call in (lambda: tree.draw(0, 0.5), lambda: tree.draw_many([0], [0.5]),
                 lambda: tree.decision_path([0.0]), lambda: tree.score([[0.0]], [1]),
                 lambda: tree.apply_prepared(np.zeros((1, 1))),
                 lambda: tree.n_nodes_, lambda: tree.depth_,
                 lambda: tree.used_features_):
        with pytest.raises(NotFittedError, match="not fitted yet"):
            call()
    assert not hasattr(tree, "tree_") and not hasattr(tree, "n_leaves_")


def test_estimator_contract():
    tree = DecisionTree(kinds=MIXED, min_leaf=3)
    assert tree.get_params()["min_leaf"] == 3 and not hasattr(tree, "classes_")
    assert repr(tree) == ("DecisionTree(kinds=['continuous', 'toroidal', "
                          "'categorical'], min_leaf=3)")
    X, y = mixed_data(0, 50)
    assert tree.fit(X, y) is tree
    assert tree.classes_.tolist() == sorted(set(y.tolist()))
    first = tree.to_dict()
    assert tree.fit(X, y).to_dict() == first  # refitting gives the same tree


def test_apply_prepared_reads_only_the_used_columns():
    """The runtime's fast path: rows already wrapped, unused columns left unset."""
    rng = np.random.default_rng(5)
    x = np.column_stack([rng.uniform(0, 10, 300), rng.uniform(-np.pi, np.pi, 300),
                         rng.uniform(0, 1, 300)])
    y = np.where(x[:, 0] < 5, "a", np.where(np.abs(x[:, 1]) < 1, "b", "c"))
    t = DecisionTree(kinds=["continuous", "toroidal", "continuous"]).fit(x, y)
    assert 2 not in t.used_features_
    prepared = x.copy()
    prepared[:, 1] = x[:, 1] - 2 * np.pi * np.floor(x[:, 1] / (2 * np.pi))
    prepared[:, 2] = np.nan  # never read
    np.testing.assert_array_equal(t.apply_prepared(prepared), t.apply(x))


# -- scikit-learn's protocol (without scikit-learn) ------------------------------------


def test_get_and_set_params():
    tree = DecisionTree()
    assert list(tree.get_params()) == list(DecisionTree._parameter_constraints) == [
        "kinds", "stochastic", "min_leaf", "confidence", "prune", "random_state"]
    assert tree.get_params(deep=False) == tree.get_params(deep=True)
    assert tree.set_params(min_leaf=5, kinds=MIXED) is tree
    assert tree.min_leaf == 5 and tree.kinds is MIXED
    with pytest.raises(ValidationError, match=r"Invalid parameter 'depth' for "
                       r"DecisionTree. Valid parameters are: \['kinds', "):
        tree.set_params(depth=3)
    assert tree.min_leaf == 5  # nothing set
    tree.set_params(min_leaf=0)  # checked by fit, as scikit-learn does
    with pytest.raises(ValidationError, match="'min_leaf' parameter"):
        tree.fit(*mixed_data(0, 20))


def test_score_is_the_accuracy_predict_has():
    X, y = mixed_data(4, 400, noise=0.3)
    Q, yq = mixed_data(5, 400, noise=0.3)
    tree = DecisionTree(kinds=MIXED).fit(X, y)
    assert tree.score(Q, yq) == (tree.predict(Q) == yq).mean()
    w = np.arange(len(yq), dtype=float)
    assert tree.score(Q, yq, sample_weight=w) == pytest.approx(
        np.average(tree.predict(Q) == yq, weights=w))
    drawn = DecisionTree(kinds=MIXED, stochastic=True, random_state=0).fit(X, y)
    state = drawn.rng_.bit_generator.state
    expected = drawn.predict_proba(Q)[np.arange(len(yq)),
                                      np.searchsorted(drawn.classes_, yq)].mean()
    assert drawn.score(Q, yq) == pytest.approx(expected)
    assert drawn.rng_.bit_generator.state == state  # no draws spent
    assert drawn.score(X, y) <= tree.score(X, y)  # sum n_k^2 / n <= max n_k a leaf
    hits = np.mean([(drawn.predict(Q) == yq).mean() for _ in range(40)])
    assert hits == pytest.approx(expected, abs=0.02)
    assert tree.score(Q, np.full(len(yq), 7)) == 0.0  # an unseen label is a miss
    with pytest.raises(ValueError, match="one label per row"):
        tree.score(Q, yq[:-1])


def test_parameter_rules_are_shared_by_the_file_form_and_constant():
    with pytest.raises(ValidationError, match=r"^tree.params.random_state: must be "
                       r"None or an int >= 0; got Generator"):
        DecisionTree.from_dict({**HAND, "params": {
            "random_state": np.random.default_rng(0)}})
    with pytest.raises(ValidationError, match=r"^tree.params.prune: must be a bool; "
                       "got 1"):
        DecisionTree.from_dict({**HAND, "params": {"prune": 1}})
    with pytest.raises(ValidationError, match=r"^constant: n_features must be an int "
                       ">= 0; got -1"):
        DecisionTree.constant(["a"], "a", -1)
    with pytest.raises(ValidationError, match="The 'kinds' parameter of DecisionTree "
                       "must be None or a sequence"):
        DecisionTree.constant(["a"], "a", 1, kinds="continuous")
    gen = DecisionTree(random_state=np.random.default_rng(1)).fit(*mixed_data(0, 30))
    assert gen.to_dict()["params"]["random_state"] is None
