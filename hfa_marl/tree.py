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

Once fitted (or read back with :meth:`DecisionTree.from_dict`), a tree is a set of
flat arrays of interval tests ``lo <= x < hi`` (the compiled form), walked in batches
by :meth:`~DecisionTree.apply` and one row at a time by
:meth:`~DecisionTree.apply_one`. Leaves keep class counts; :meth:`~DecisionTree.draw`
turns a leaf and a uniform number into a class in proportion to them.

Choices beyond J48 (the C4.5 rules are in ``/work/shared/notes/c45.md``):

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
"""

from __future__ import annotations

import bisect
import math
import numbers
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from hfa_marl import _c45
from hfa_marl.errors import NotFittedError, ValidationError
from hfa_marl.features import KINDS, FeatureKind

FORMAT = "hfa-marl/decision-tree"
VERSION = 1
_CHUNK = 16384  # rows per batch of the level-by-level walk: stays in cache
_CODE = {"continuous": _c45.CONTINUOUS, "toroidal": _c45.TOROIDAL,
         "categorical": _c45.CATEGORICAL}
_TWO_PI = _c45.TWO_PI
_PARAMS = ("stochastic", "min_leaf", "confidence", "prune", "random_state")


class DecisionTree:
    """C4.5 decision tree with categorical, continuous and toroidal columns.

    Parameters (checked in :meth:`fit`):

    - ``kinds``: a feature kind per column (``"continuous"``, ``"categorical"``,
      ``"toroidal"``); None means all continuous.
    - ``stochastic``: :meth:`predict` draws each answer in proportion to the leaf's
      class counts (with ``rng_``, a Generator seeded by ``random_state``) instead of
      answering with the plurality class.
    - ``min_leaf``: J48's minimum number of cases per branch (MINOBJS).
    - ``confidence``: J48's pruning confidence CF, in (0, 0.5]; smaller prunes more.
    - ``prune``: collapse and prune (J48 defaults) after growing; False keeps the
      grown tree as it is.

    A categorical value not seen at a node during training goes to a default leaf
    holding that node's own class counts.

    A fixed tree is written by hand in the file form and read with
    :meth:`from_dict`. Toroidal tests there are on angles already in [0, 2pi)::

        DecisionTree.from_dict({
            "classes": ["go", "stop"],
            "kinds": ["continuous"],
            "nodes": [
                {"feature": 0, "lo": "-inf", "hi": 1.0, "inside": 1, "outside": 2},
                {"leaf": 0},
                {"leaf": 1},
            ],
            "leaves": [[1, 0], [0, 1]],
        })  # x0 < 1.0: "go", else "stop"

    :meth:`constant` builds the single-leaf tree that always answers one label.
    """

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

    def get_params(self) -> dict[str, Any]:
        return {"kinds": self.kinds, **{p: getattr(self, p) for p in _PARAMS}}

    def __repr__(self) -> str:
        defaults = DecisionTree().get_params()
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items()
                         if repr(v) != repr(defaults[k]))
        return f"DecisionTree({args})"

    # -- fitting ------------------------------------------------------------------

    def fit(self, X: Any, y: Any) -> DecisionTree:
        """Grow (and by default prune) a tree on rows ``X`` and labels ``y``."""
        for name in _PARAMS:
            problem = _param_problem(name, getattr(self, name))
            if problem:
                raise ValidationError(
                    f"The {name!r} parameter of DecisionTree must be {problem}. "
                    f"Got {getattr(self, name)!r} instead."
                )
        X = _as_matrix(X)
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
        self._install(classes, kinds, arrays)
        return self

    @classmethod
    def constant(
        cls,
        classes: Sequence[Any],
        label: Any,
        n_features: int,
        kinds: Sequence[str | FeatureKind] | None = None,
    ) -> DecisionTree:
        """A fitted single-leaf tree that always answers ``label`` (e.g. "stay put")."""
        if not isinstance(n_features, numbers.Integral) or n_features < 0:
            raise ValidationError(
                f"constant: n_features must be an int >= 0; got {n_features!r}"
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

    def _install(self, classes: np.ndarray, kinds: list[str],
                 arrays: Mapping[str, np.ndarray]) -> None:
        """Set the compiled form and everything derived from it."""
        self.classes_ = classes
        self.kinds_ = tuple(kinds)
        self.n_features_in_ = len(kinds)
        self.node_feature_ = arrays["feature"]
        self.node_lo_ = arrays["lo"]
        self.node_hi_ = arrays["hi"]
        self.node_inside_ = arrays["inside"]
        self.node_outside_ = arrays["outside"]
        self.node_leaf_ = arrays["leaf"]
        counts = arrays["counts"]
        self.leaf_counts_ = counts
        self.leaf_proba_ = counts / counts.sum(axis=1, keepdims=True)
        # clipped so rounding never makes the cdf decrease; last column exactly 1
        cdf = np.minimum(np.cumsum(self.leaf_proba_, axis=1), 1.0)
        cdf[:, -1] = 1.0
        self.leaf_cdf_ = cdf
        self.leaf_plurality_ = np.argmax(self.leaf_proba_, axis=1).astype(np.int64)
        self.rng_ = np.random.default_rng(self.random_state)

        # walk tables indexed by 2*node (+1 once a test sends the row outside);
        # a leaf tests nothing and loops to itself
        feat, n_nodes = self.node_feature_, len(self.node_feature_)
        is_leaf = feat < 0
        me = np.arange(n_nodes, dtype=np.int64)
        self._wf = np.repeat(np.where(is_leaf, 0, feat), 2)
        self._wlo = np.repeat(np.where(is_leaf, -np.inf, self.node_lo_), 2)
        self._whi = np.repeat(np.where(is_leaf, np.inf, self.node_hi_), 2)
        kids = np.empty(2 * n_nodes, dtype=np.int64)
        kids[0::2] = 2 * np.where(is_leaf, me, self.node_inside_)
        kids[1::2] = 2 * np.where(is_leaf, me, self.node_outside_)
        self._wkids = kids
        self._wleaf = np.repeat(self.node_leaf_, 2)
        self._use_lo = bool((self.node_lo_[~is_leaf] > -np.inf).any())
        self._tor = np.array([k == "toroidal" for k in kinds], dtype=bool)
        tor = self._tor.tolist()
        self._py_nodes = [
            (-1, 0.0, 0.0, lf, lf, False) if f < 0 else (f, a, b, i, o, tor[f])
            for f, a, b, i, o, lf in zip(
                feat.tolist(), self.node_lo_.tolist(), self.node_hi_.tolist(),
                self.node_inside_.tolist(), self.node_outside_.tolist(),
                self.node_leaf_.tolist(), strict=True)
        ]
        self._cdf_rows = cdf.tolist()
        self._K = len(classes)
        depth, level = 0, [0]
        leaf_depth = np.zeros(len(counts), dtype=np.int64)
        while level:
            leaf_depth[[self.node_leaf_[i] for i in level if feat[i] < 0]] = depth
            level = [c for i in level if feat[i] >= 0
                     for c in (self.node_inside_[i], self.node_outside_[i])]
            depth += 1 if level else 0
        self._depth = depth
        # drop finished rows from the batched walk once most training cases would
        # have reached their leaves, if enough levels remain to pay for it
        weight = counts.sum(axis=1)
        done = np.cumsum(np.bincount(leaf_depth, weights=weight, minlength=depth + 1))
        half = int(np.searchsorted(done, 0.5 * done[-1]))
        self._compact = half if 1 <= half <= depth - 4 else -1

    # -- shape --------------------------------------------------------------------

    @property
    def n_nodes_(self) -> int:
        self._check_fitted()
        return len(self.node_feature_)

    @property
    def n_leaves_(self) -> int:
        self._check_fitted()
        return len(self.leaf_counts_)

    @property
    def depth_(self) -> int:
        """Interval tests on the longest root-to-leaf path (levels of the walk)."""
        self._check_fitted()
        return self._depth

    # -- evaluation ---------------------------------------------------------------

    def _check_fitted(self) -> None:
        if not hasattr(self, "_py_nodes"):
            raise NotFittedError(
                "This DecisionTree is not fitted yet: call fit(X, y) first, or build "
                "one with DecisionTree.from_dict or DecisionTree.constant."
            )

    def _prepare(self, X: Any) -> np.ndarray:
        """Checked, C-contiguous float64 rows with angles normalised to [0, 2pi)."""
        self._check_fitted()
        X = _as_matrix(X)
        if X.shape[1] != self.n_features_in_:
            raise ValueError(
                f"X has {X.shape[1]} columns, but this DecisionTree expects "
                f"{self.n_features_in_} (kinds {list(self.kinds_)})"
            )
        if np.isnan(X).any():
            i, j = np.argwhere(np.isnan(X))[0]
            raise ValueError(f"X[{i}, {j}] is NaN: DecisionTree needs values")
        if self._tor.any():
            X = np.array(X, dtype=np.float64, order="C")
            cols = np.flatnonzero(self._tor)
            if np.isinf(X[:, cols]).any():
                raise ValueError("X has an infinite angle in a toroidal column")
            X[:, cols] = _c45.wrap_angles(X[:, cols])
            return X
        return np.ascontiguousarray(X)

    def apply(self, X: Any) -> np.ndarray:
        """Leaf id (int64) of each row.

        A level-by-level numpy walk over chunks of 16k rows (so they stay in
        cache), which drops the rows already at a leaf once about half of them are;
        for a handful of rows, :meth:`apply_one` on each is cheaper.
        """
        return self.apply_prepared(self._prepare(X))

    def apply_prepared(self, X: np.ndarray) -> np.ndarray:
        """:meth:`apply` without the checks, for a caller that already holds
        C-contiguous float64 rows of the right width with the toroidal columns in
        [0, 2pi) (see :attr:`used_features_`; other columns are not read). The
        vectorized runtime builds such rows every tick for many agents."""
        n = len(X)
        if n < 3 * self._depth + 8:  # few rows: one Python walk each is cheaper
            return np.array([self.apply_one(r) for r in X.tolist()], dtype=np.int64)
        out = np.empty(n, dtype=np.int64)
        for s in range(0, n, _CHUNK):
            out[s : s + _CHUNK] = self._walk(X[s : s + _CHUNK])
        return out

    @property
    def used_features_(self) -> tuple[int, ...]:
        """The columns some split reads (the others never affect a prediction)."""
        self._check_fitted()
        return tuple(sorted({int(f) for f in self.node_feature_ if f >= 0}))

    def _walk(self, X: np.ndarray) -> np.ndarray:
        # node is 2 * node index (+1 once the test sends the row outside): one
        # gather finds the child; fresh arrays measured faster than out= buffers
        nc, d = X.shape
        node = np.zeros(nc, dtype=np.int64)
        flat = X.reshape(-1)
        base = np.arange(nc, dtype=np.int64) * d
        wf, wlo, whi, kids = self._wf, self._wlo, self._whi, self._wkids
        out = pos = None
        for level in range(1, self._depth + 1):
            idx = wf.take(node)
            idx += base
            x = flat.take(idx)
            # written as "not inside" so that NaN goes outside, as in apply_one
            inside = x < whi.take(node)
            if self._use_lo:
                inside &= x >= wlo.take(node)
            node += ~inside
            node = kids.take(node)
            if level == self._compact:  # keep walking only the unfinished rows
                out = self._wleaf.take(node)
                pos = np.flatnonzero(out < 0)
                node, base = node[pos], base[pos]
        if out is None:
            return self._wleaf.take(node)
        out[pos] = self._wleaf.take(node)
        return out

    def apply_one(self, row: Sequence[float] | np.ndarray) -> int:
        """Leaf id of one row: a plain-Python walk, for one agent at a time.

        Checks only the row's length and that angles are finite (a NaN elsewhere
        goes to the ``outside`` branches).
        """
        try:
            nodes = self._py_nodes
        except AttributeError:
            self._check_fitted()
            raise
        if type(row) is np.ndarray:
            row = row.tolist()
        if len(row) != self.n_features_in_:
            raise ValueError(
                f"row has {len(row)} values, but this DecisionTree expects "
                f"{self.n_features_in_}"
            )
        i = 0
        while True:
            f, lo, hi, a, b, tor = nodes[i]
            if f < 0:
                return a
            x = row[f]
            if tor:
                try:
                    x = x - _TWO_PI * math.floor(x / _TWO_PI)
                except (ValueError, OverflowError):
                    raise ValueError(
                        f"row[{f}] = {x!r} is not a finite angle") from None
                if x >= _TWO_PI:
                    x = 0.0
            i = a if lo <= x < hi else b

    def draw(self, leaf: int, u: float) -> int:
        """Class index at ``leaf`` for a uniform ``u`` in [0, 1): the number of cdf
        entries <= u (``searchsorted(..., side="right")``), at most K-1."""
        k = bisect.bisect_right(self._cdf_rows[leaf], u)
        return k if k < self._K else self._K - 1

    def draw_many(self, leaves: Any, u: Any) -> np.ndarray:
        """:meth:`draw` for arrays of leaves and uniforms, element for element."""
        cdf = self.leaf_cdf_[np.asarray(leaves, dtype=np.int64)]
        k = (cdf <= np.asarray(u, dtype=np.float64)[:, None]).sum(axis=1)
        return np.minimum(k, self._K - 1).astype(np.int64)

    def predict(self, X: Any) -> np.ndarray:
        """Labels: plurality (ties to the lowest class), or drawn if ``stochastic``."""
        leaves = self.apply(X)
        if self.stochastic:
            cls = self.draw_many(leaves, self.rng_.random(len(leaves)))
        else:
            cls = self.leaf_plurality_[leaves]
        return self.classes_[cls]

    def predict_proba(self, X: Any) -> np.ndarray:
        """Leaf class proportions, one row per row of X, columns as ``classes_``."""
        leaves = self.apply(X)
        return self.leaf_proba_[leaves]

    # -- file form ----------------------------------------------------------------

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe form (infinite bounds as the strings "inf" / "-inf")."""
        self._check_fitted()
        nodes: list[dict[str, Any]] = []
        for f, a, b, i, o, lf in zip(
            self.node_feature_.tolist(), self.node_lo_.tolist(), self.node_hi_.tolist(),
            self.node_inside_.tolist(), self.node_outside_.tolist(),
            self.node_leaf_.tolist(), strict=True,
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
            "leaves": self.leaf_counts_.tolist(),
        }

    @classmethod
    def from_dict(cls, d: Any, where: str = "tree") -> DecisionTree:
        """A fitted tree from :meth:`to_dict`'s form, checked field by field.

        Every problem is a :class:`ValidationError` whose message starts with the
        JSON path under ``where``. ``format``, ``version`` and ``params`` may be
        left out; a bound may be ``null`` (meaning -inf for ``lo``, +inf for ``hi``).
        A Generator ``random_state`` is stored as null.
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


def _as_matrix(X: Any) -> np.ndarray:
    try:
        X = np.asarray(X, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"X must be a 2-D array of numbers: {err}") from None
    if X.ndim != 2:
        raise ValueError(
            f"X must be 2-D (rows, features); got shape {X.shape}"
            + (" (use apply_one for one row, or reshape(1, -1))" if X.ndim == 1 else "")
        )
    return X


def _is_int(v: Any) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool | np.bool_)


def _param_problem(name: str, v: Any) -> str | None:
    """What ``name`` must be, if ``v`` is not allowed; else None."""
    if name in ("stochastic", "prune"):
        return None if isinstance(v, bool | np.bool_) else "a bool"
    if name == "min_leaf":
        return None if _is_int(v) and v >= 1 else "an int >= 1"
    if name == "confidence":
        ok = (isinstance(v, numbers.Real) and not isinstance(v, bool | np.bool_)
              and 0 < v <= 0.5)
        return None if ok else "a float in (0, 0.5]"
    if name == "random_state":
        ok = v is None or (_is_int(v) and v >= 0) or isinstance(v, np.random.Generator)
        return None if ok else "None, an int >= 0 or a numpy Generator"
    raise AssertionError(name)  # pragma: no cover - internal names only


def _resolve_kinds(kinds: Any, d: int) -> list[str]:
    if kinds is None:
        return ["continuous"] * d
    if isinstance(kinds, str | bytes) or not isinstance(kinds, Sequence | np.ndarray):
        raise ValidationError(
            "The 'kinds' parameter of DecisionTree must be None or a sequence with a "
            f"kind per column, each one of {list(KINDS)}. Got {kinds!r} instead."
        )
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

    params = _keys(_field(d, "params", where, (dict,), "an object", {}),
                   f"{where}.params", set(_PARAMS))
    for name, v in params.items():
        problem = _param_problem(name, v)
        if problem or isinstance(v, np.random.Generator):
            raise ValidationError(
                f"{where}.params.{name}: must be {problem or 'None or an int >= 0'}; "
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
    tree._install(labels, kinds, {"feature": feat, "lo": lo, "hi": hi, "inside": ins,
                                  "outside": outs, "leaf": leaf, "counts": counts})
    return tree


def _bad_kind(k: Any, path: str) -> str:
    raise ValidationError(
        f"{path}: expected a kind name (one of {list(KINDS)}), got {k!r}")
