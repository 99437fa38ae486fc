"""The decision tree that learns HFA transitions: C4.5 with pie-slice splits.

:class:`DecisionTree` grows a C4.5 tree (Weka J48's rules: gain ratio behind an
average-gain filter, MDL-corrected thresholds, multiway categorical splits, collapse,
pessimistic pruning with subtree raising) over three kinds of column:

- ``"continuous"``: thresholds ``x <= t``;
- ``"categorical"``: one branch per value seen at the node (values are float codes);
- ``"toroidal"``: angles, split by an arc against its complement ("pie slice"),
  wrap-around included. Angles are normalised to [0, 2pi) first, so rotating every
  angle by a constant (in fit and predict data alike) gives the same tree shape and
  the same predictions.

Once fitted (or read back with :meth:`DecisionTree.from_dict`), the tree is one
:class:`~hfa_marl.compiled.CompiledTree` in ``tree_``: flat arrays of interval tests
``lo <= x < hi``, walked in batches (:meth:`~DecisionTree.apply`) and one row at a
time (:meth:`~DecisionTree.apply_one`). Leaves keep class counts;
:meth:`~DecisionTree.draw` turns a leaf and a uniform number into a class in
proportion to them.

Choices beyond J48 (whose rules are those of C4.5 Release 8 and Weka's ``J48``):

- Arcs: cuts are tried only in gaps between different classes; T in the MDL
  correction counts every pair of cuts leaving MinSplit cases a side. Gain ties go
  to the widest pair of gaps, then to a canonical reading of the circle, so only
  data that is itself rotation-symmetric can make the choice depend on position.
  A cut is placed by C4.5's rule (largest training angle up to the gap's midpoint).
  The arc's first branch is its side with fewer cases.
- Subtree raising is J48's; the largest branch is re-scored on the node's cases by
  routing only the other branches' cases through it. Cases reaching a categorical
  node with a value it has not seen get a branch of their own there (J48's empty
  branch), and a leaf left with no cases answers with its nearest non-empty
  ancestor's counts.
- ``prune=False`` skips collapsing as well as pruning.
- ``random_state`` may be a Generator; the file form then stores null.

The estimator follows scikit-learn's contract without importing it (scikit-learn is
not a dependency): keyword-only hyperparameters stored by ``__init__``,
``get_params`` / ``set_params``, ``score``, and the classifier tags. scikit-learn >=
1.6 reads ``__sklearn_tags__`` (``is_classifier`` asks ``get_tags``, which no longer
falls back to anything else); older releases read ``_estimator_type``. With both,
``clone``, ``is_classifier``, ``cross_val_score`` (stratified folds) and
``GridSearchCV`` work on 1.5.2, 1.6.1 and 1.9.1 (``tests/test_sklearn_compat.py``).
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from hfa_marl import _c45
from hfa_marl.compiled import CompiledTree, as_matrix
from hfa_marl.errors import NotFittedError, ValidationError
from hfa_marl.features import KINDS, FeatureKind

FORMAT = "hfa-marl/decision-tree"
VERSION = 1
_NOT_FITTED = ("This DecisionTree is not fitted yet: call fit(X, y) first, or build "
               "one with DecisionTree.from_dict or DecisionTree.constant.")
_CODE = {"continuous": _c45.CONTINUOUS, "toroidal": _c45.TOROIDAL,
         "categorical": _c45.CATEGORICAL}


# -- parameter rules ------------------------------------------------------------------


@dataclass(frozen=True)
class _Rule:
    """One accepted form of a parameter value, as the error message names it."""

    text: str
    test: Callable[[Any], bool]
    in_file: bool = True  # whether the file form can store it


@dataclass(frozen=True)
class _Constraint:
    """What one parameter may be: any of its rules."""

    rules: tuple[_Rule, ...]

    def describe(self, in_file: bool = False) -> str:
        """``"None, an int >= 0 or a numpy Generator"``."""
        texts = [r.text for r in self.rules if r.in_file or not in_file]
        return texts[0] if len(texts) == 1 else (
            ", ".join(texts[:-1]) + " or " + texts[-1])

    def allows(self, value: Any, in_file: bool = False) -> bool:
        return any(r.test(value) for r in self.rules if r.in_file or not in_file)

    def check(self, name: str, value: Any) -> None:
        """Raise scikit-learn's message unless ``value`` is allowed."""
        if not self.allows(value):
            raise ValidationError(
                f"The {name!r} parameter of DecisionTree must be {self.describe()}. "
                f"Got {value!r} instead."
            )


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool | np.bool_)


def _int_at_least(low: int) -> _Rule:
    return _Rule(f"an int >= {low}", lambda v: _is_int(v) and v >= low)


def _is_kinds(v: Any) -> bool:
    return not isinstance(v, str | bytes) and isinstance(v, Sequence | np.ndarray)


_NONE = _Rule("None", lambda v: v is None)
_BOOL = _Rule("a bool", lambda v: isinstance(v, bool | np.bool_))
_COUNT = _Constraint((_int_at_least(0),))  # constant's n_features


# -- the estimator --------------------------------------------------------------------


class DecisionTree:
    """C4.5 decision tree with categorical, continuous and toroidal columns.

    Parameters
    ----------
    kinds : sequence of {"continuous", "categorical", "toroidal"}, default=None
        The kind of each column; None means all continuous.
    stochastic : bool, default=False
        :meth:`predict` draws each answer in proportion to the leaf's class counts
        (with ``rng_``, a Generator seeded by ``random_state``) instead of answering
        with the plurality class. A behavior demonstrated with hesitations keeps
        them this way.
    min_leaf : int, default=2
        J48's minimum number of cases per branch (MINOBJS).
    confidence : float in (0, 0.5], default=0.25
        J48's pruning confidence CF; smaller prunes more.
    prune : bool, default=True
        Collapse and prune (J48's defaults) after growing; False keeps the grown
        tree as it is.
    random_state : None, int >= 0 or numpy Generator, default=None
        Seeds ``rng_`` for stochastic predictions. The file form stores an int and
        null otherwise.

    Parameters are only stored here; :meth:`fit` checks them (the rules are
    declared once, in ``_parameter_constraints``). A categorical value not seen at
    a node during training goes to a default leaf holding that node's own class
    counts.

    Attributes
    ----------
    classes_ : ndarray of shape (n_classes,)
        The sorted labels; class indices (leaf counts, :meth:`draw`) refer to it.
    kinds_ : tuple of str
        The kind of each column.
    n_features_in_ : int
        The number of columns.
    tree_ : CompiledTree
        The compiled tree (node and leaf arrays, the walks, the draws).
    rng_ : numpy.random.Generator
        The generator of stochastic :meth:`predict`.
    n_nodes_, n_leaves_, depth_ : int
        ``tree_.n_nodes``, ``tree_.n_leaves``, ``tree_.depth``.
    used_features_ : tuple of int
        ``tree_.used_features``: the columns some test reads.

    See Also
    --------
    hfa_marl.compiled.CompiledTree : The compiled form and its walks.

    Examples
    --------
    >>> from hfa_marl.tree import DecisionTree
    >>> X = [[0.1, 0.0], [0.2, 1.0], [0.3, 0.0], [0.9, 1.0], [0.8, 0.0], [0.7, 1.0]]
    >>> tree = DecisionTree(kinds=["continuous", "categorical"], min_leaf=1)
    >>> tree.fit(X, ["a", "a", "a", "b", "b", "b"]).predict([[0.25, 1.0]]).tolist()
    ['a']
    >>> tree.n_leaves_, tree.tree_.used_features
    (2, (0,))

    A fixed tree is written by hand in the file form and read with
    :meth:`from_dict`. Toroidal tests there are on angles already in [0, 2pi):

    >>> stop = DecisionTree.from_dict({
    ...     "classes": ["go", "stop"],
    ...     "kinds": ["continuous"],
    ...     "nodes": [
    ...         {"feature": 0, "lo": "-inf", "hi": 1.0, "inside": 1, "outside": 2},
    ...         {"leaf": 0},
    ...         {"leaf": 1},
    ...     ],
    ...     "leaves": [[1, 0], [0, 1]],
    ... })  # x0 < 1.0: "go", else "stop"
    >>> stop.predict([[0.5], [2.0]]).tolist()
    ['go', 'stop']

    :meth:`constant` builds the single-leaf tree that always answers one label.
    """

    #: Each parameter's rule, used by :meth:`fit`, :meth:`from_dict` and
    #: :meth:`constant`; its keys are the parameters, in ``__init__``'s order.
    _parameter_constraints: ClassVar[dict[str, _Constraint]] = {
        "kinds": _Constraint((_NONE, _Rule(
            f"a sequence with a kind per column, each one of {list(KINDS)}",
            _is_kinds))),
        "stochastic": _Constraint((_BOOL,)),
        "min_leaf": _Constraint((_int_at_least(1),)),
        "confidence": _Constraint((_Rule(
            "a float in (0, 0.5]",
            lambda v: isinstance(v, numbers.Real)
            and not isinstance(v, bool | np.bool_) and 0 < v <= 0.5),)),
        "prune": _Constraint((_BOOL,)),
        "random_state": _Constraint((_NONE, _int_at_least(0), _Rule(
            "a numpy Generator", lambda v: isinstance(v, np.random.Generator),
            in_file=False))),
    }
    #: scikit-learn < 1.6 recognises a classifier by this (later ones by the tags)
    _estimator_type = "classifier"

    def __init__(
        self,
        *,
        kinds: Sequence[str | FeatureKind] | None = None,
        stochastic: bool = False,
        min_leaf: int = 2,
        confidence: float = 0.25,
        prune: bool = True,
        random_state: int | np.random.Generator | None = None,
    ) -> None:
        self.kinds = kinds
        self.stochastic = stochastic
        self.min_leaf = min_leaf
        self.confidence = confidence
        self.prune = prune
        self.random_state = random_state

    def _fitted(self) -> CompiledTree:
        """``tree_``, or a NotFittedError (an AttributeError, so ``hasattr`` works)."""
        try:
            return self.tree_
        except AttributeError:
            raise NotFittedError(_NOT_FITTED) from None

    # -- parameters (scikit-learn's protocol) -------------------------------------

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The hyperparameters, as passed to ``__init__``.

        Parameters
        ----------
        deep : bool, default=True
            Ignored (the tree holds no sub-estimators); there for scikit-learn.

        Returns
        -------
        dict
            Parameter name to value.
        """
        return {name: getattr(self, name) for name in self._parameter_constraints}

    def set_params(self, **params: Any) -> DecisionTree:
        """Set hyperparameters by name (checked by the next :meth:`fit`).

        Parameters
        ----------
        **params
            Parameter names and values.

        Returns
        -------
        DecisionTree
            ``self``.

        Raises
        ------
        ValidationError
            (a ValueError) naming the valid parameters, for an unknown name.
        """
        valid = list(self._parameter_constraints)
        for name in params:
            if name not in self._parameter_constraints:
                raise ValidationError(
                    f"Invalid parameter {name!r} for DecisionTree. Valid parameters "
                    f"are: {valid}."
                )
        for name, value in params.items():
            setattr(self, name, value)
        return self

    def __repr__(self) -> str:
        defaults = DecisionTree().get_params()
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items()
                         if repr(v) != repr(defaults[k]))
        return f"DecisionTree({args})"

    def __sklearn_tags__(self) -> Any:
        """scikit-learn's (>= 1.6) description: a classifier that needs ``y``.

        Only scikit-learn calls this, so importing it here costs nothing otherwise.
        """
        from sklearn.utils import ClassifierTags, Tags, TargetTags

        return Tags(estimator_type="classifier",
                    target_tags=TargetTags(required=True),
                    classifier_tags=ClassifierTags())

    # -- fitting ------------------------------------------------------------------

    def fit(self, X: Any, y: Any) -> DecisionTree:
        """Grow (and by default prune) a tree on rows ``X`` and labels ``y``.

        Parameters
        ----------
        X : array-like of shape (n_rows, n_features)
            Finite numbers (no missing values); categorical columns hold codes,
            toroidal columns angles in radians, any range.
        y : array-like of shape (n_rows,)
            Labels that sort (all strings, or all numbers, ...).

        Returns
        -------
        DecisionTree
            ``self``, fitted. Refitting on the same data gives the same tree.
        """
        for name, rule in self._parameter_constraints.items():
            rule.check(name, getattr(self, name))
        X = as_matrix(X)
        n, d = X.shape
        if n == 0:
            raise ValueError("DecisionTree.fit needs at least one example; X has 0 "
                             "rows")
        bad = ~np.isfinite(X)
        if bad.any():
            i, j = np.argwhere(bad)[0]
            raise ValueError(
                f"X[{i}, {j}] is {X[i, j]}: DecisionTree needs finite values "
                "(missing values are not supported)"
            )
        kinds = _resolve_kinds(self.kinds, d)
        y = np.asarray(y)
        if y.ndim != 1 or len(y) != n:
            raise ValueError(
                f"y must be 1-D with one label per row of X ({n}); got shape {y.shape}"
            )
        try:
            classes, codes = np.unique(y, return_inverse=True)
        except TypeError as err:
            raise ValueError(
                f"the labels in y cannot be sorted (mix of types?): {err}"
            ) from None
        if classes.dtype.kind == "f" and np.isnan(classes).any():
            raise ValueError("y contains NaN labels")
        if classes.dtype == object and all(isinstance(c, str) for c in classes):
            classes = classes.astype(str)
        arrays = _c45.learn(X, codes.reshape(-1), [_CODE[k] for k in kinds],
                            len(classes), self.min_leaf, float(self.confidence),
                            bool(self.prune))
        self._install(classes, CompiledTree(kinds, **arrays))
        return self

    @classmethod
    def constant(
        cls,
        classes: Sequence[Any],
        label: Any,
        n_features: int,
        kinds: Sequence[str | FeatureKind] | None = None,
    ) -> DecisionTree:
        """A fitted single-leaf tree that always answers ``label`` (e.g. "stay put").

        Parameters
        ----------
        classes : sequence
            The labels (sorted and made unique here).
        label : object
            One of ``classes``: the answer.
        n_features : int >= 0
            The number of columns it takes (and ignores).
        kinds : sequence of str, default=None
            As in the constructor; None means all continuous.

        Returns
        -------
        DecisionTree
        """
        if not _COUNT.allows(n_features):
            raise ValidationError(
                f"constant: n_features must be {_COUNT.describe()}; got "
                f"{n_features!r}"
            )
        try:
            values = np.unique(np.asarray(list(classes))).tolist()
        except TypeError as err:
            raise ValidationError(
                f"constant: classes cannot be sorted: {err}") from None
        if label not in values:
            raise ValidationError(
                f"constant: label {label!r} is not one of the classes {values}"
            )
        kinds = _resolve_kinds(kinds, int(n_features))
        return cls.from_dict({
            "classes": values,
            "kinds": kinds,
            "nodes": [{"leaf": 0}],
            "leaves": [[1.0 if v == label else 0.0 for v in values]],
        }, where="constant")

    def _install(self, classes: np.ndarray, tree: CompiledTree) -> None:
        """Set the fitted state: the labels, the compiled tree, the generator."""
        self.classes_ = classes
        self.kinds_ = tree.kinds
        self.n_features_in_ = tree.n_features
        self.tree_ = tree
        self.rng_ = np.random.default_rng(self.random_state)

    # -- shape --------------------------------------------------------------------

    @property
    def n_nodes_(self) -> int:
        """Compiled nodes (``tree_.n_nodes``)."""
        return self._fitted().n_nodes

    @property
    def n_leaves_(self) -> int:
        """Leaves (``tree_.n_leaves``)."""
        return self._fitted().n_leaves

    @property
    def depth_(self) -> int:
        """Interval tests on the longest root-to-leaf path (``tree_.depth``)."""
        return self._fitted().depth

    @property
    def used_features_(self) -> tuple[int, ...]:
        """The columns some split reads (``tree_.used_features``); the others
        never affect a prediction."""
        return self._fitted().used_features

    # -- evaluation ---------------------------------------------------------------

    def apply(self, X: Any) -> np.ndarray:
        """Leaf id of each row (:meth:`CompiledTree.apply
        <hfa_marl.compiled.CompiledTree.apply>`).

        Parameters
        ----------
        X : array-like of shape (n_rows, n_features)

        Returns
        -------
        ndarray of int64, shape (n_rows,)
        """
        return self._fitted().apply(X)

    def apply_prepared(self, X: np.ndarray) -> np.ndarray:
        """Leaf ids of rows already checked and wrapped, without checks: the
        vectorized runtime's fast path (see :meth:`CompiledTree.apply_prepared
        <hfa_marl.compiled.CompiledTree.apply_prepared>`).

        Parameters
        ----------
        X : ndarray of float64, shape (n_rows, n_features), C-contiguous
            Angles in [0, 2pi) in the columns some test reads.

        Returns
        -------
        ndarray of int64, shape (n_rows,)
        """
        return self._fitted().apply_prepared(X)

    def apply_one(self, row: Sequence[float] | np.ndarray) -> int:
        """Leaf id of one row, for one agent at a time (see
        :meth:`CompiledTree.apply_one <hfa_marl.compiled.CompiledTree.apply_one>`;
        a hot loop calls ``tree_.apply_one`` directly and saves this call).

        Parameters
        ----------
        row : sequence of float or ndarray, length n_features_in_

        Returns
        -------
        int
        """
        try:  # inline (not _fitted): this runs once per agent and tick
            tree = self.tree_
        except AttributeError:
            raise NotFittedError(_NOT_FITTED) from None
        return tree.apply_one(row)

    def decision_path(self, row: Sequence[float] | np.ndarray) -> tuple[int, ...]:
        """The node ids one row visits, root first, its leaf node last (see
        :meth:`CompiledTree.decision_path
        <hfa_marl.compiled.CompiledTree.decision_path>`).

        Parameters
        ----------
        row : sequence of float or ndarray, length n_features_in_

        Returns
        -------
        tuple of int
        """
        return self._fitted().decision_path(row)

    def draw(self, leaf: int, u: float) -> int:
        """The class a uniform number picks at one leaf (see :meth:`CompiledTree.draw
        <hfa_marl.compiled.CompiledTree.draw>`).

        Parameters
        ----------
        leaf : int
        u : float in [0, 1)

        Returns
        -------
        int
            A class index into ``classes_``: the number of cdf entries <= ``u``, at
            most K-1.
        """
        try:  # inline (not _fitted): this runs once per agent and tick
            tree = self.tree_
        except AttributeError:
            raise NotFittedError(_NOT_FITTED) from None
        return tree.draw(leaf, u)

    def draw_many(self, leaves: Any, u: Any) -> np.ndarray:
        """:meth:`draw` for arrays of leaves and uniforms, element for element.

        Parameters
        ----------
        leaves : array-like of int, shape (n,)
        u : array-like of float, shape (n,)

        Returns
        -------
        ndarray of int64, shape (n,)
        """
        return self._fitted().draw_many(leaves, u)

    def predict(self, X: Any) -> np.ndarray:
        """Labels: the plurality class of each row's leaf, or drawn if ``stochastic``.

        Parameters
        ----------
        X : array-like of shape (n_rows, n_features)

        Returns
        -------
        ndarray of shape (n_rows,)
            Labels from ``classes_``. Plurality ties go to the lowest class; draws
            use ``rng_`` (one uniform a row), so a seeded tree repeats itself.
        """
        tree = self._fitted()
        leaves = tree.apply(X)
        if self.stochastic:
            cls = tree.draw_many(leaves, self.rng_.random(len(leaves)))
        else:
            cls = tree.plurality[leaves]
        return self.classes_[cls]

    def predict_proba(self, X: Any) -> np.ndarray:
        """Leaf class proportions.

        Parameters
        ----------
        X : array-like of shape (n_rows, n_features)

        Returns
        -------
        ndarray of float64, shape (n_rows, n_classes)
            Rows sum to 1; columns as ``classes_``; the argmax of a row is the
            plurality :meth:`predict` answers.
        """
        tree = self._fitted()
        return tree.proba[tree.apply(X)]

    def score(self, X: Any, y: Any, sample_weight: Any = None) -> float:
        """Mean accuracy on ``X`` and ``y``: what scikit-learn's model selection
        maximises.

        With ``stochastic=False`` this is the accuracy of :meth:`predict` (the
        plurality answer). With ``stochastic=True`` it is the accuracy
        :meth:`predict` has in expectation: the mean probability its draw gives the
        true label (``predict_proba`` at that label). Scoring the draws themselves
        would be noisy and would advance ``rng_``; the expectation is exact and
        repeatable, so model selection compares like with like. On the training
        data it is never above the plurality accuracy: the price of keeping the
        demonstrator's hesitations.

        Parameters
        ----------
        X : array-like of shape (n_rows, n_features)
        y : array-like of shape (n_rows,)
            True labels; a label the tree never saw counts as a miss.
        sample_weight : array-like of shape (n_rows,), default=None
            Weights of the rows' hits in the mean.

        Returns
        -------
        float
        """
        tree = self._fitted()
        leaves = tree.apply(X)
        y = np.asarray(y)
        if y.shape != leaves.shape:
            raise ValueError(
                f"y must be 1-D with one label per row of X ({len(leaves)}); got "
                f"shape {y.shape}"
            )
        if self.stochastic:
            hit = np.zeros(len(leaves))
            for k, label in enumerate(self.classes_.tolist()):
                hit += np.where(y == label, tree.proba[leaves, k], 0.0)
        else:
            hit = (self.classes_[tree.plurality[leaves]] == y).astype(np.float64)
        return float(np.average(hit, weights=sample_weight))

    # -- file form ----------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """The JSON-safe file form (infinite bounds as the strings "inf" / "-inf").

        Returns
        -------
        dict
            ``format``, ``version``, ``classes``, ``kinds``, ``params``, ``nodes``
            (``{"leaf": i}`` or ``{"feature", "lo", "hi", "inside", "outside"}``)
            and ``leaves`` (class counts per leaf).
        """
        t = self._fitted()
        nodes: list[dict[str, Any]] = []
        for f, a, b, i, o, lf in zip(
            t.feature.tolist(), t.lo.tolist(), t.hi.tolist(), t.inside.tolist(),
            t.outside.tolist(), t.leaf.tolist(), strict=True,
        ):
            if f < 0:
                nodes.append({"leaf": lf})
            else:
                nodes.append({"feature": f, "lo": _enc(a), "hi": _enc(b), "inside": i,
                              "outside": o})
        rs = self.random_state
        params = {
            "stochastic": bool(self.stochastic),
            "min_leaf": int(self.min_leaf),
            "confidence": float(self.confidence),
            "prune": bool(self.prune),
            "random_state": int(rs) if isinstance(rs, numbers.Integral) else None,
        }
        return {
            "format": FORMAT,
            "version": VERSION,
            "classes": self.classes_.tolist(),
            "kinds": list(self.kinds_),
            "params": params,
            "nodes": nodes,
            "leaves": t.counts.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Any, where: str = "tree") -> DecisionTree:
        """A fitted tree from :meth:`to_dict`'s form, checked field by field.

        Parameters
        ----------
        d : dict
            The file form. ``format``, ``version`` and ``params`` may be left out; a
            bound may be ``null`` (meaning -inf for ``lo``, +inf for ``hi``).
        where : str, default="tree"
            The JSON path of ``d``, for messages.

        Returns
        -------
        DecisionTree

        Raises
        ------
        ValidationError
            Whose message starts with the JSON path of the problem under ``where``.
        """
        try:
            return _read(cls, d, where)
        except ValidationError:
            raise
        except (KeyError, TypeError, IndexError, ValueError, AttributeError,
                OverflowError) as err:
            raise ValidationError(
                f"{where}: malformed tree ({type(err).__name__}: {err})"
            ) from err


# -- helpers ------------------------------------------------------------------------


def _resolve_kinds(kinds: Any, d: int) -> list[str]:
    DecisionTree._parameter_constraints["kinds"].check("kinds", kinds)
    if kinds is None:
        return ["continuous"] * d
    out = []
    for i, k in enumerate(kinds):
        try:
            out.append(FeatureKind(k).value)
        except ValueError:
            raise ValidationError(
                f"The 'kinds' parameter of DecisionTree must name a kind per column, "
                f"each one of {list(KINDS)}. Got {k!r} at kinds[{i}] instead."
            ) from None
    if len(out) != d:
        raise ValidationError(
            f"The 'kinds' parameter of DecisionTree names {len(out)} kinds but X has "
            f"{d} columns."
        )
    return out


def _enc(v: float) -> float | str:
    return v if math.isfinite(v) else ("inf" if v > 0 else "-inf")


def _field(d: dict, key: str, path: str, types: tuple[type, ...], what: str,
           default: Any = ...) -> Any:
    if key not in d:
        if default is not ...:
            return default
        raise ValidationError(f"{path}.{key}: missing field")
    v = d[key]
    if (isinstance(v, bool) and bool not in types) or not isinstance(v, types):
        raise ValidationError(f"{path}.{key}: expected {what}, got {v!r:.60}")
    return v


def _keys(d: Any, path: str, allowed: set[str]) -> dict:
    if not isinstance(d, dict):
        raise ValidationError(f"{path}: expected an object, got {type(d).__name__}")
    extra = sorted(set(d) - allowed, key=str)
    if extra:
        raise ValidationError(
            f"{path}: unknown field {extra[0]!r}; known: {sorted(allowed)}"
        )
    return d


def _bound(v: Any, path: str, default: float) -> float:
    if v is None:
        return default
    if isinstance(v, str) and v in ("inf", "-inf"):
        return math.inf if v == "inf" else -math.inf
    if isinstance(v, bool) or not isinstance(v, int | float):
        raise ValidationError(
            f"{path}: expected a number, \"inf\" or \"-inf\", got {v!r}")
    f = float(v)
    if math.isnan(f):
        raise ValidationError(f"{path}: bound is NaN")
    return f


def _read(cls: type[DecisionTree], d: Any, where: str) -> DecisionTree:
    _keys(d, where, {"format", "version", "classes", "kinds", "params", "nodes",
                     "leaves"})
    fmt = _field(d, "format", where, (str,), "a string", FORMAT)
    if fmt != FORMAT:
        raise ValidationError(f"{where}.format: expected {FORMAT!r}, got {fmt!r}")
    ver = _field(d, "version", where, (int,), "an integer", VERSION)
    if ver != VERSION:
        raise ValidationError(
            f"{where}.version: unknown version {ver}; this hfa-marl reads {VERSION}"
        )

    classes = _field(d, "classes", where, (list,), "a list")
    if not classes:
        raise ValidationError(f"{where}.classes: needs at least one class")
    fam = None
    for i, c in enumerate(classes):
        kind = ("str" if isinstance(c, str) else "bool" if isinstance(c, bool)
                else "num" if isinstance(c, int | float) and math.isfinite(c) else None)
        if kind is None or (fam is not None and kind != fam):
            raise ValidationError(
                f"{where}.classes[{i}]: {c!r} is not a label like the others "
                "(all strings, all booleans or all finite numbers)"
            )
        fam = kind
        if i and not classes[i - 1] < c:
            raise ValidationError(
                f"{where}.classes[{i}]: classes must be sorted and unique; "
                f"{classes[i - 1]!r} comes before {c!r}"
            )
    K = len(classes)

    kinds_raw = _field(d, "kinds", where, (list,), "a list")
    kinds = [FeatureKind.parse(k, f"{where}.kinds[{i}]").value
             if isinstance(k, str) else _bad_kind(k, f"{where}.kinds[{i}]")
             for i, k in enumerate(kinds_raw)]

    rules = {name: rule for name, rule in cls._parameter_constraints.items()
             if name != "kinds"}  # the kinds are the file's own field
    params = _keys(_field(d, "params", where, (dict,), "an object", {}),
                   f"{where}.params", set(rules))
    for name, v in params.items():
        if not rules[name].allows(v, in_file=True):
            raise ValidationError(
                f"{where}.params.{name}: must be {rules[name].describe(in_file=True)}; "
                f"got {v!r}"
            )

    leaves_raw = _field(d, "leaves", where, (list,), "a list")
    if not leaves_raw:
        raise ValidationError(f"{where}.leaves: needs at least one leaf")
    counts = np.zeros((len(leaves_raw), K))
    for i, row in enumerate(leaves_raw):
        p = f"{where}.leaves[{i}]"
        if not isinstance(row, list) or len(row) != K:
            raise ValidationError(
                f"{p}: expected a list of {K} class counts (one per class), "
                f"got {row!r:.60}"
            )
        for k, c in enumerate(row):
            if isinstance(c, bool) or not isinstance(c, int | float) or not (
                    math.isfinite(c) and c >= 0):
                raise ValidationError(
                    f"{p}[{k}]: a count must be a finite number >= 0, got {c!r}"
                )
            counts[i, k] = c
        if not counts[i].sum() > 0:
            raise ValidationError(f"{p}: all counts are zero")

    nodes = _field(d, "nodes", where, (list,), "a list")
    if not nodes:
        raise ValidationError(f"{where}.nodes: needs at least one node")
    n, L = len(nodes), len(leaves_raw)
    feat = np.full(n, -1, dtype=np.int64)
    lo = np.full(n, -np.inf)
    hi = np.full(n, np.inf)
    ins = np.full(n, -1, dtype=np.int64)
    outs = np.full(n, -1, dtype=np.int64)
    leaf = np.full(n, -1, dtype=np.int64)
    parent = [-1] * n
    leaf_user: dict[int, int] = {}
    for i, nd in enumerate(nodes):
        p = f"{where}.nodes[{i}]"
        if isinstance(nd, dict) and "leaf" in nd:
            _keys(nd, p, {"leaf"})
            lf = _field(nd, "leaf", p, (int,), "an integer")
            if not 0 <= lf < L:
                raise ValidationError(
                    f"{p}.leaf: leaf index {lf} out of range [0, {L})")
            if lf in leaf_user:
                raise ValidationError(
                    f"{p}.leaf: leaf {lf} is already used by nodes[{leaf_user[lf]}]"
                )
            leaf_user[lf] = i
            leaf[i] = lf
            continue
        _keys(nd, p, {"feature", "lo", "hi", "inside", "outside"})
        for key in ("feature", "lo", "hi", "inside", "outside"):
            if key not in nd:
                raise ValidationError(
                    f"{p}.{key}: missing field (a node is {{'leaf': i}} or a test "
                    "with feature, lo, hi, inside, outside)"
                )
        f = _field(nd, "feature", p, (int,), "an integer")
        if not 0 <= f < len(kinds):
            raise ValidationError(
                f"{p}.feature: feature index {f} out of range [0, {len(kinds)})"
            )
        a = _bound(nd["lo"], f"{p}.lo", -math.inf)
        b = _bound(nd["hi"], f"{p}.hi", math.inf)
        if a > b:
            raise ValidationError(f"{p}: lo {a} > hi {b}")
        feat[i], lo[i], hi[i] = f, a, b
        for key, arr in (("inside", ins), ("outside", outs)):
            c = _field(nd, key, p, (int,), "an integer")
            if not 0 <= c < n:
                raise ValidationError(
                    f"{p}.{key}: node index {c} out of range [0, {n})")
            if c == 0:
                raise ValidationError(
                    f"{p}.{key}: node 0 is the root and cannot be a child"
                )
            if parent[c] >= 0:
                raise ValidationError(
                    f"{p}.{key}: node {c} already has a parent (nodes[{parent[c]}]); "
                    "the nodes must form a tree"
                )
            parent[c] = i
            arr[i] = c
    for lf in range(L):
        if lf not in leaf_user:
            raise ValidationError(f"{where}.leaves[{lf}]: no node uses this leaf")
    seen = np.zeros(n, dtype=bool)
    stack = [0]
    while stack:
        i = stack.pop()
        seen[i] = True
        if feat[i] >= 0:
            stack += [int(ins[i]), int(outs[i])]
    if not seen.all():
        j = int(np.flatnonzero(~seen)[0])
        raise ValidationError(
            f"{where}.nodes[{j}]: not reachable from the root (node 0)")

    tree = cls(kinds=list(kinds), **params)
    labels = np.array(classes, dtype=object if fam == "str" else None)
    if fam == "str":
        labels = labels.astype(str)
    tree._install(labels, CompiledTree(kinds, feat, lo, hi, ins, outs, leaf, counts))
    return tree


def _bad_kind(k: Any, path: str) -> str:
    raise ValidationError(
        f"{path}: expected a kind name (one of {list(KINDS)}), got {k!r}")
