"""DecisionTree as a scikit-learn classifier (without inheriting from scikit-learn):
clone, set_params, the tags, cross-validation and grid search."""

from __future__ import annotations

import numpy as np
import pytest

from hfa_marl.tree import DecisionTree

sklearn = pytest.importorskip("sklearn")

from sklearn.base import clone, is_classifier, is_regressor  # noqa: E402
from sklearn.datasets import load_iris  # noqa: E402
from sklearn.exceptions import NotFittedError as SkNotFittedError  # noqa: E402
from sklearn.model_selection import (  # noqa: E402
    GridSearchCV,
    StratifiedKFold,
    cross_val_score,
)
from sklearn.utils.validation import check_is_fitted  # noqa: E402


@pytest.fixture(scope="module")
def iris() -> tuple[np.ndarray, np.ndarray]:
    return load_iris(return_X_y=True)


def test_clone_round_trip(iris):
    X, y = iris
    kinds = ["continuous"] * 4
    tree = DecisionTree(kinds=kinds, min_leaf=3, confidence=0.1, stochastic=True,
                        random_state=4)
    copy = clone(tree)
    assert type(copy) is DecisionTree and copy is not tree
    assert copy.get_params() == tree.get_params()
    assert copy.kinds == kinds and copy.kinds is not kinds  # parameters are copied
    assert repr(copy) == repr(tree)
    tree.fit(X, y)
    fresh = clone(tree)
    assert not hasattr(fresh, "tree_") and not hasattr(fresh, "classes_")
    assert fresh.fit(X, y).to_dict() == tree.to_dict()
    np.testing.assert_array_equal(fresh.predict(X), DecisionTree(
        **tree.get_params()).fit(X, y).predict(X))  # same seed, same draws


def test_set_params_as_scikit_learn_uses_it(iris):
    X, y = iris
    tree = clone(DecisionTree()).set_params(min_leaf=10, confidence=0.05)
    assert tree.get_params(deep=True)["min_leaf"] == 10
    assert tree.fit(X, y).n_leaves_ <= DecisionTree().fit(X, y).n_leaves_
    with pytest.raises(ValueError, match="Invalid parameter 'max_depth'.*'min_leaf'"):
        tree.set_params(max_depth=3)


def test_is_a_classifier():
    tree = DecisionTree()
    assert is_classifier(tree) and not is_regressor(tree)
    assert DecisionTree._estimator_type == "classifier"  # what scikit-learn < 1.6 reads
    import sklearn.utils

    get_tags = getattr(sklearn.utils, "get_tags", None)  # scikit-learn >= 1.6
    if get_tags is not None:
        tags = get_tags(tree)
        assert tags.estimator_type == "classifier" and tags.target_tags.required
        assert tags.classifier_tags is not None and not tags.input_tags.allow_nan


def test_check_is_fitted(iris):
    tree = DecisionTree()
    with pytest.raises(SkNotFittedError):
        check_is_fitted(tree)
    check_is_fitted(tree.fit(*iris))


def test_cross_val_score_on_iris(iris):
    X, y = iris
    scores = cross_val_score(DecisionTree(), X, y, cv=10)
    # a classifier gets stratified folds: the same scores as a hand-made loop
    by_hand = [DecisionTree().fit(X[tr], y[tr]).score(X[te], y[te])
               for tr, te in StratifiedKFold(10).split(X, y)]
    np.testing.assert_array_equal(scores, by_hand)
    assert 0.9 < scores.mean() <= 1.0
    # stochastic trees are scored by their expected accuracy: repeatable
    drawn = DecisionTree(stochastic=True)
    again = cross_val_score(drawn, X, y, cv=5)
    np.testing.assert_array_equal(again, cross_val_score(drawn, X, y, cv=5))
    assert 0.85 < again.mean() <= 1.0


def test_grid_search_over_min_leaf_and_confidence(iris):
    X, y = iris
    grid = {"min_leaf": [1, 2, 8], "confidence": [0.05, 0.25]}
    search = GridSearchCV(DecisionTree(), grid, cv=5).fit(X, y)
    assert len(search.cv_results_["params"]) == 6
    assert search.best_params_["min_leaf"] in grid["min_leaf"]
    assert search.best_params_["confidence"] in grid["confidence"]
    assert search.best_score_ == max(search.cv_results_["mean_test_score"])
    best = search.best_estimator_
    assert isinstance(best, DecisionTree)
    assert {k: best.get_params()[k] for k in grid} == search.best_params_
    refit = DecisionTree(**search.best_params_).fit(X, y)
    assert best.to_dict() == refit.to_dict()
    assert search.score(X, y) == refit.score(X, y)
    np.testing.assert_array_equal(search.predict(X), refit.predict(X))
