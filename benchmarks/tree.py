"""DecisionTree beside scikit-learn's entropy tree: speed and accuracy.

Run ``python benchmarks/tree.py``. Timings are the best of several interleaved runs
(one core, same data for both); accuracy is 10-fold stratified cross-validation on
scikit-learn's bundled datasets and on one synthetic dataset with an angle column.
The single-row figures are taken through the estimator (``DecisionTree.apply_one``
and ``draw``, which delegate to ``tree_``) and on ``tree_`` itself, the path the
runtimes take.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np
from _common import machine_line
from sklearn.datasets import (
    load_breast_cancer,
    load_digits,
    load_iris,
    load_wine,
    make_classification,
)
from sklearn.model_selection import StratifiedKFold
from sklearn.tree import DecisionTreeClassifier

from hfa_marl.tree import DecisionTree


def best_of(fns: dict[str, Callable[[], object]], repeats: int) -> dict[str, float]:
    """Best wall time of each function, the functions run in turn ``repeats`` times."""
    best = dict.fromkeys(fns, math.inf)
    for _ in range(repeats):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            fn()
            best[name] = min(best[name], time.perf_counter() - t0)
    return best


def per_call(fn: Callable[[], object], calls: int, repeats: int = 5) -> float:
    """Best mean time of one call over ``repeats`` loops of ``calls`` calls."""
    best = math.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(calls):
            fn()
        best = min(best, (time.perf_counter() - t0) / calls)
    return best


def toroidal_data(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Two headings (angles) and a distance decide the label, through pie slices
    that sit across the wrap point at +-pi; 10% of the labels are noise."""
    rng = np.random.default_rng(seed)
    a1 = rng.uniform(-math.pi, math.pi, n)
    a2 = rng.uniform(-math.pi, math.pi, n)
    dist = rng.uniform(0, 4, n)

    def near(a: np.ndarray, centre: float, width: float) -> np.ndarray:
        return np.abs((a - centre + math.pi) % (2 * math.pi) - math.pi) < width

    slice2 = near(a2, -2.5, 1.2)
    y = np.where(slice2 & (dist < 2), 1, 2)
    y = np.where(near(a1, math.pi, 0.9) & slice2, 0, y)
    y = np.where(rng.random(n) < 0.1, rng.integers(0, 3, n), y)
    return np.column_stack([a1, a2, dist]), y


def cv_accuracy(make: Callable[[], object], X: np.ndarray, y: np.ndarray) -> float:
    folds = StratifiedKFold(n_splits=10, shuffle=True, random_state=0)
    right = 0
    for train, test in folds.split(X, y):
        model = make().fit(X[train], y[train])
        right += int((model.predict(X[test]) == y[test]).sum())
    return right / len(y)


def main() -> None:
    X, y = make_classification(n_samples=15000, n_features=10, n_informative=6,
                               n_redundant=2, n_classes=3, flip_y=0.05, random_state=0)
    Xtest = np.ascontiguousarray(X[5000:])
    print(machine_line())
    print("Data: make_classification, 10 continuous features, 3 classes, 5% flipped "
          "labels; one core.\n")

    print("Fit time (best of interleaved runs)")
    print(f"{'examples':>9} {'ours ms':>9} {'sklearn ms':>11} {'ratio':>6} "
          f"{'our leaves':>11} {'sk leaves':>10}")
    fit_ratio = {}
    for n in (50, 500, 5000):
        Xs, ys = X[:n], y[:n]
        t = best_of({
            "ours": lambda Xs=Xs, ys=ys: DecisionTree().fit(Xs, ys),
            "sk": lambda Xs=Xs, ys=ys: DecisionTreeClassifier(
                criterion="entropy", random_state=0).fit(Xs, ys),
        }, repeats=30 if n < 5000 else 7)
        ours = DecisionTree().fit(Xs, ys)
        sk = DecisionTreeClassifier(criterion="entropy", random_state=0).fit(Xs, ys)
        fit_ratio[n] = t["ours"] / t["sk"]
        print(f"{n:>9} {t['ours'] * 1e3:>9.2f} {t['sk'] * 1e3:>11.2f} "
              f"{fit_ratio[n]:>6.2f} {ours.n_leaves_:>11} {sk.get_n_leaves():>10}")

    ours = DecisionTree().fit(X[:5000], y[:5000])
    sk = DecisionTreeClassifier(criterion="entropy", random_state=0).fit(X[:5000],
                                                                          y[:5000])
    print(f"\nTrees fitted on 5000 examples: ours depth {ours.depth_} "
          f"({ours.n_nodes_} compiled nodes), sklearn depth {sk.get_depth()} "
          f"({sk.tree_.node_count} nodes)")
    t = best_of({
        "predict": lambda: ours.predict(Xtest),
        "proba": lambda: ours.predict_proba(Xtest),
        "apply": lambda: ours.apply(Xtest),
        "sk": lambda: sk.predict_proba(Xtest),
    }, repeats=60)
    rows = len(Xtest)
    print(f"\nBatched prediction, {rows} rows (M rows/s)")
    print(f"  ours predict        {rows / t['predict'] / 1e6:6.2f}")
    print(f"  ours predict_proba  {rows / t['proba'] / 1e6:6.2f}")
    print(f"  ours apply          {rows / t['apply'] / 1e6:6.2f}")
    print(f"  sklearn predict_proba {rows / t['sk'] / 1e6:4.2f}")
    batch_ratio = t["sk"] / t["predict"]

    row = Xtest[0].tolist()
    one = Xtest[:1]
    rng = np.random.default_rng(0)
    u = float(rng.random())
    single = per_call(lambda: ours.draw(ours.apply_one(row), u), 100_000)
    compiled = ours.tree_
    direct = per_call(lambda: compiled.draw(compiled.apply_one(row), u), 100_000)
    apply_only = per_call(lambda: ours.apply_one(row), 100_000)
    ours_one = per_call(lambda: ours.predict(one), 5_000)
    sk_one = per_call(lambda: sk.predict_proba(one), 2_000)
    print("\nSingle row (us per call)")
    print(f"  ours apply_one + draw   {single * 1e6:8.2f}")
    print(f"  same, on tree_          {direct * 1e6:8.2f}")
    print(f"  ours apply_one          {apply_only * 1e6:8.2f}")
    print(f"  ours predict (1 row)    {ours_one * 1e6:8.2f}")
    print(f"  sklearn predict_proba   {sk_one * 1e6:8.2f}")

    print("\n10-fold stratified CV accuracy")
    print(f"{'dataset':>22} {'ours':>7} {'sklearn':>8} {'diff':>7}")
    worst = math.inf
    sets = [("iris", *load_iris(return_X_y=True)),
            ("wine", *load_wine(return_X_y=True)),
            ("breast_cancer", *load_breast_cancer(return_X_y=True)),
            ("digits", *load_digits(return_X_y=True))]
    for name, Xd, yd in sets:
        a = cv_accuracy(DecisionTree, Xd, yd)
        b = cv_accuracy(lambda: DecisionTreeClassifier(criterion="entropy",
                                                       random_state=0), Xd, yd)
        worst = min(worst, a - b)
        print(f"{name:>22} {a:>7.3f} {b:>8.3f} {a - b:>+7.3f}")
    Xt, yt = toroidal_data(600, 0)
    kinds = ["toroidal", "toroidal", "continuous"]
    a = cv_accuracy(lambda: DecisionTree(kinds=kinds), Xt, yt)
    a_flat = cv_accuracy(DecisionTree, Xt, yt)
    b = cv_accuracy(lambda: DecisionTreeClassifier(criterion="entropy",
                                                   random_state=0), Xt, yt)
    enc = np.column_stack([np.sin(Xt[:, 0]), np.cos(Xt[:, 0]), np.sin(Xt[:, 1]),
                           np.cos(Xt[:, 1]), Xt[:, 2]])
    b_enc = cv_accuracy(lambda: DecisionTreeClassifier(criterion="entropy",
                                                       random_state=0), enc, yt)
    print(f"{'toroidal (synthetic)':>22} {a:>7.3f} {b:>8.3f} {a - b:>+7.3f}"
          "   ours: pie slices; sklearn: raw angles")
    print(f"{'  same, ours thresholds':>22} {a_flat:>7.3f}"
          "            angles as continuous columns")
    print(f"{'  same, sklearn sin/cos':>22} {'':>7} {b_enc:>8.3f}"
          "            each angle as (sin, cos)")
    t_fit = best_of({"arcs": lambda: DecisionTree(kinds=kinds).fit(Xt, yt),
                     "thresholds": lambda: DecisionTree().fit(Xt, yt)}, repeats=10)
    print(f"  fit on all {len(yt)}: with pie slices {t_fit['arcs'] * 1e3:.1f} ms, "
          f"with thresholds only {t_fit['thresholds'] * 1e3:.1f} ms")

    print("\nTargets")
    checks = [
        ("accuracy within 2 points of sklearn (worst bundled set)",
         f"{worst * 100:+.1f} points", worst >= -0.02),
        ("fit at 500 examples within 3x sklearn", f"{fit_ratio[500]:.2f}x",
         fit_ratio[500] <= 3),
        ("batched predict at 10k rows >= sklearn predict_proba",
         f"{batch_ratio:.2f}x sklearn's speed", batch_ratio >= 1),
        ("single row (apply_one + draw) under 5 us", f"{single * 1e6:.2f} us",
         single < 5e-6),
        ("toroidal data: ours beats sklearn (raw angle)", f"{a - b:+.3f}", a > b),
    ]
    for what, value, ok in checks:
        print(f"  [{'met' if ok else 'MISSED'}] {what}: {value}")


if __name__ == "__main__":
    main()
