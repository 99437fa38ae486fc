"""The compiled form of a decision tree, and every walk over it.

A fitted :class:`~hfa_marl.tree.DecisionTree` holds one :class:`CompiledTree` in
``tree_`` (as a scikit-learn tree holds its ``tree_``): flat node arrays of interval
tests ``lo <= x < hi`` and per-leaf class counts, with everything derived from them
(probabilities, cdfs, the walk tables). The estimator, the runtimes, the trainer and
the display all call it; nobody else walks the raw arrays, so the batched walk, the
one-row walk and the paths agree by construction.

Node ``i`` is a leaf when ``feature[i] < 0`` (then ``leaf[i]`` is its leaf id);
otherwise a row goes to ``inside[i]`` when ``lo[i] <= x[feature[i]] < hi[i]`` and to
``outside[i]`` else (so NaN goes outside). Node 0 is the root. Toroidal columns are
compared after :func:`~hfa_marl.angles.wrap_angles` puts them in [0, 2pi).
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from typing import Any

import numpy as np

from hfa_marl.angles import wrap_angle, wrap_angles
from hfa_marl.features import FeatureKind

__all__ = ["CompiledTree"]

_CHUNK = 16384  # rows per batch of the level-by-level walk: stays in cache


def as_matrix(X: Any) -> np.ndarray:
    """``X`` as a 2-D float64 array, or a ValueError saying what it is instead."""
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


def _frozen(a: Any, dtype: type, name: str, ndim: int) -> np.ndarray:
    out = np.array(a, dtype=dtype)  # a copy: the tree owns its arrays
    if out.ndim != ndim:
        raise ValueError(
            f"CompiledTree: {name} must be {ndim}-D; got shape {out.shape}")
    out.flags.writeable = False
    return out


class CompiledTree:
    """Flat interval-test arrays of a decision tree, and the walks over them.

    Built once (by :meth:`DecisionTree.fit <hfa_marl.tree.DecisionTree.fit>` or
    :meth:`~hfa_marl.tree.DecisionTree.from_dict`) and never changed: the arrays are
    read-only, and the walk tables derived from them stay in step.

    Parameters
    ----------
    kinds : sequence of str
        The kind of each column: ``"continuous"``, ``"categorical"`` or
        ``"toroidal"``.
    feature : array-like of int, shape (n_nodes,)
        The column node ``i`` tests, or -1 at a leaf.
    lo, hi : array-like of float, shape (n_nodes,)
        The test ``lo[i] <= x < hi[i]`` (``lo`` -inf for a threshold).
    inside, outside : array-like of int, shape (n_nodes,)
        The child a row goes to when the test holds, and when it does not (-1 at a
        leaf).
    leaf : array-like of int, shape (n_nodes,)
        The leaf id of a leaf node, -1 elsewhere.
    counts : array-like of float, shape (n_leaves, n_classes)
        The training cases of each class at each leaf (row sums > 0).

    The caller promises that the nodes form a tree rooted at node 0 whose leaves use
    each leaf id once (:meth:`~hfa_marl.tree.DecisionTree.from_dict` checks a file
    against that, naming the JSON path of a problem).

    Attributes
    ----------
    feature, lo, hi, inside, outside, leaf : ndarray of shape (n_nodes,)
        The node arrays (int64, float64 for ``lo`` and ``hi``).
    counts : ndarray of shape (n_leaves, n_classes)
        Class counts per leaf.
    proba : ndarray of shape (n_leaves, n_classes)
        ``counts`` divided by their row sums.
    cdf : ndarray of shape (n_leaves, n_classes)
        Running sums of ``proba``, never decreasing, last column exactly 1.
    plurality : ndarray of int64, shape (n_leaves,)
        The most frequent class of each leaf (ties to the lowest index).
    pure : ndarray of bool, shape (n_leaves,)
        Whether a leaf has a single class with a nonzero count (its draw always
        gives ``plurality``, so a runtime may skip it).
    kinds : tuple of str
        The kind of each column.
    toroidal : ndarray of bool, shape (n_features,)
        Which columns are angles.
    n_features, n_classes, n_nodes, n_leaves : int
        Sizes.
    depth : int
        Interval tests on the longest root-to-leaf path (levels of the batched
        walk; 0 for a single leaf).
    used_features : tuple of int
        The columns some test reads, sorted; the others never affect a decision.

    Examples
    --------
    >>> from hfa_marl.compiled import CompiledTree
    >>> t = CompiledTree(("continuous",), feature=[0, -1, -1], lo=[-np.inf] * 3,
    ...                  hi=[1.0, np.inf, np.inf], inside=[1, -1, -1],
    ...                  outside=[2, -1, -1], leaf=[-1, 0, 1],
    ...                  counts=[[3.0, 1.0], [0.0, 2.0]])
    >>> t.apply([[0.5], [1.5]]).tolist(), t.apply_one([0.5]), t.decision_path([1.5])
    ([0, 1], 0, (0, 2))
    >>> t.proba[0].tolist(), t.draw(0, 0.8), t.pure.tolist()
    ([0.75, 0.25], 1, [False, True])
    """

    def __init__(
        self,
        kinds: Sequence[str],
        feature: Any,
        lo: Any,
        hi: Any,
        inside: Any,
        outside: Any,
        leaf: Any,
        counts: Any,
    ) -> None:
        self.kinds: tuple[str, ...] = tuple(FeatureKind(k).value for k in kinds)
        self.feature = _frozen(feature, np.int64, "feature", 1)
        self.lo = _frozen(lo, np.float64, "lo", 1)
        self.hi = _frozen(hi, np.float64, "hi", 1)
        self.inside = _frozen(inside, np.int64, "inside", 1)
        self.outside = _frozen(outside, np.int64, "outside", 1)
        self.leaf = _frozen(leaf, np.int64, "leaf", 1)
        self.counts = _frozen(counts, np.float64, "counts", 2)
        n = len(self.feature)
        for name in ("lo", "hi", "inside", "outside", "leaf"):
            if len(getattr(self, name)) != n:
                raise ValueError(
                    f"CompiledTree: {name} has {len(getattr(self, name))} nodes, "
                    f"feature has {n}")
        if n == 0 or len(self.counts) == 0 or self.counts.shape[1] == 0:
            raise ValueError("CompiledTree: needs at least one node, leaf and class")
        is_leaf = self.feature < 0
        if (self.feature >= len(self.kinds)).any():
            raise ValueError(
                f"CompiledTree: a node tests column {int(self.feature.max())}, but "
                f"there are {len(self.kinds)} kinds")
        if ((self.leaf[is_leaf] < 0) | (self.leaf[is_leaf] >= len(self.counts))).any():
            raise ValueError("CompiledTree: a leaf node has no valid leaf id")
        kids = np.concatenate([self.inside[~is_leaf], self.outside[~is_leaf]])
        if ((kids < 1) | (kids >= n)).any():
            raise ValueError(
                "CompiledTree: a test node has a child out of [1, n_nodes)")

        self.n_features = len(self.kinds)
        self.n_nodes = n
        self.n_leaves, self.n_classes = self.counts.shape
        counts = self.counts
        proba = counts / counts.sum(axis=1, keepdims=True)
        # clipped so rounding never makes the cdf decrease; last column exactly 1
        cdf = np.minimum(np.cumsum(proba, axis=1), 1.0)
        cdf[:, -1] = 1.0
        self.proba = _frozen(proba, np.float64, "proba", 2)
        self.cdf = _frozen(cdf, np.float64, "cdf", 2)
        self.plurality = _frozen(np.argmax(proba, axis=1), np.int64, "plurality", 1)
        self.pure = _frozen((counts > 0).sum(axis=1) == 1, bool, "pure", 1)
        self.toroidal = _frozen([k == "toroidal" for k in self.kinds], bool,
                                "toroidal", 1)
        self.used_features: tuple[int, ...] = tuple(
            sorted({int(f) for f in self.feature.tolist() if f >= 0}))

        # walk tables indexed by 2*node (+1 once a test sends the row outside);
        # a leaf tests nothing and loops to itself
        feat = self.feature
        me = np.arange(n, dtype=np.int64)
        self._wf = np.repeat(np.where(is_leaf, 0, feat), 2)
        self._wlo = np.repeat(np.where(is_leaf, -np.inf, self.lo), 2)
        self._whi = np.repeat(np.where(is_leaf, np.inf, self.hi), 2)
        kids = np.empty(2 * n, dtype=np.int64)
        kids[0::2] = 2 * np.where(is_leaf, me, self.inside)
        kids[1::2] = 2 * np.where(is_leaf, me, self.outside)
        self._wkids = kids
        self._wleaf = np.repeat(self.leaf, 2)
        self._use_lo = bool((self.lo[~is_leaf] > -np.inf).any())
        tor = self.toroidal.tolist()
        self._py_nodes = [
            (-1, 0.0, 0.0, lf, lf, False) if f < 0 else (f, a, b, i, o, tor[f])
            for f, a, b, i, o, lf in zip(
                feat.tolist(), self.lo.tolist(), self.hi.tolist(),
                self.inside.tolist(), self.outside.tolist(), self.leaf.tolist(),
                strict=True)
        ]
        self._cdf_rows = cdf.tolist()
        self._K = self.n_classes

        depth, level = 0, [0]
        leaf_depth = np.zeros(self.n_leaves, dtype=np.int64)
        nodes = self._py_nodes
        seen = [False] * n
        while level:
            leaf_depth[[nodes[i][3] for i in level if nodes[i][0] < 0]] = depth
            level = [c for i in level if nodes[i][0] >= 0
                     for c in (nodes[i][3], nodes[i][4])]
            depth += 1 if level else 0
            for c in level:
                if seen[c]:  # reached twice: a cycle or a shared child
                    raise ValueError("CompiledTree: the nodes do not form a tree")
                seen[c] = True
        self.depth = depth
        # drop finished rows from the batched walk once most training cases would
        # have reached their leaves, if enough levels remain to pay for it
        weight = counts.sum(axis=1)
        done = np.cumsum(np.bincount(leaf_depth, weights=weight, minlength=depth + 1))
        half = int(np.searchsorted(done, 0.5 * done[-1]))
        self._compact = half if 1 <= half <= depth - 4 else -1

    def __reduce__(self) -> tuple[type, tuple]:
        # pickle (process pools) and deepcopy keep only the compiled arrays: the
        # rest is rebuilt the same way, read-only again
        return CompiledTree, (self.kinds, self.feature, self.lo, self.hi, self.inside,
                              self.outside, self.leaf, self.counts)

    def __repr__(self) -> str:
        return (f"CompiledTree(n_nodes={self.n_nodes}, n_leaves={self.n_leaves}, "
                f"depth={self.depth}, kinds={self.kinds})")

    # -- structure ----------------------------------------------------------------

    def is_leaf(self, i: int) -> bool:
        """Whether node ``i`` is a leaf."""
        return self._py_nodes[i][0] < 0

    def children(self, i: int) -> tuple[int, int]:
        """The ``(inside, outside)`` children of test node ``i``.

        Raises
        ------
        ValueError
            If node ``i`` is a leaf.
        """
        f, _, _, a, b, _ = self._py_nodes[i]
        if f < 0:
            raise ValueError(f"node {i} is a leaf (leaf {a}): it has no children")
        return a, b

    # -- rows ---------------------------------------------------------------------

    def prepare(self, X: Any) -> np.ndarray:
        """Checked rows for :meth:`apply_prepared`.

        Parameters
        ----------
        X : array-like of shape (n_rows, n_features)
            Rows of numbers, angles in any range. NaN is refused (the batched walk
            would send it outside without a word), as are infinite angles.

        Returns
        -------
        ndarray of float64, shape (n_rows, n_features)
            C-contiguous rows, toroidal columns wrapped into [0, 2pi) (a copy then;
            otherwise ``X`` itself when it already is such an array).
        """
        X = as_matrix(X)
        if X.shape[1] != self.n_features:
            raise ValueError(
                f"X has {X.shape[1]} columns, but this DecisionTree expects "
                f"{self.n_features} (kinds {list(self.kinds)})"
            )
        if np.isnan(X).any():
            i, j = np.argwhere(np.isnan(X))[0]
            raise ValueError(f"X[{i}, {j}] is NaN: DecisionTree needs values")
        if self.toroidal.any():
            X = np.array(X, dtype=np.float64, order="C")
            cols = np.flatnonzero(self.toroidal)
            if np.isinf(X[:, cols]).any():
                raise ValueError("X has an infinite angle in a toroidal column")
            X[:, cols] = wrap_angles(X[:, cols])
            return X
        return np.ascontiguousarray(X)

    def apply(self, X: Any) -> np.ndarray:
        """Leaf id of each row: :meth:`apply_prepared` of :meth:`prepare`.

        Parameters
        ----------
        X : array-like of shape (n_rows, n_features)

        Returns
        -------
        ndarray of int64, shape (n_rows,)
        """
        return self.apply_prepared(self.prepare(X))

    def apply_prepared(self, X: np.ndarray) -> np.ndarray:
        """Leaf id of each row of rows already checked, without checking them.

        A level-by-level numpy walk over chunks of 16k rows (so they stay in cache),
        which drops the rows already at a leaf once about half of the training cases
        would be; for a handful of rows, one :meth:`apply_one` each is cheaper.

        Parameters
        ----------
        X : ndarray of float64, shape (n_rows, n_features), C-contiguous
            Angles already in [0, 2pi) in the columns of :attr:`used_features`;
            other columns are never read (the vectorized runtime fills only those).
            A NaN in a read column goes to the ``outside`` branches.

        Returns
        -------
        ndarray of int64, shape (n_rows,)
        """
        n = len(X)
        if n < 3 * self.depth + 8:  # few rows: one Python walk each is cheaper
            return np.array([self.apply_one(r) for r in X.tolist()], dtype=np.int64)
        out = np.empty(n, dtype=np.int64)
        for s in range(0, n, _CHUNK):
            out[s : s + _CHUNK] = self._walk(X[s : s + _CHUNK])
        return out

    def _walk(self, X: np.ndarray) -> np.ndarray:
        # node is 2 * node index (+1 once the test sends the row outside): one
        # gather finds the child; fresh arrays measured faster than out= buffers
        nc, d = X.shape
        node = np.zeros(nc, dtype=np.int64)
        flat = X.reshape(-1)
        base = np.arange(nc, dtype=np.int64) * d
        wf, wlo, whi, kids = self._wf, self._wlo, self._whi, self._wkids
        out = pos = None
        for level in range(1, self.depth + 1):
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

        Bit for bit the batched walk's answer (same wraps, same comparisons).

        Parameters
        ----------
        row : sequence of float or ndarray, length n_features
            Angles in any range. Only the length is checked and that the angles a
            test reads are finite; a NaN elsewhere goes to the ``outside`` branches.

        Returns
        -------
        int
        """
        nodes = self._py_nodes
        if type(row) is np.ndarray:
            row = row.tolist()
        if len(row) != self.n_features:
            raise ValueError(
                f"row has {len(row)} values, but this DecisionTree expects "
                f"{self.n_features}"
            )
        i = 0
        while True:
            f, lo, hi, a, b, tor = nodes[i]
            if f < 0:
                return a
            x = row[f]
            if tor:
                try:
                    x = wrap_angle(x)
                except ValueError:
                    raise ValueError(
                        f"row[{f}] = {x!r} is not a finite angle") from None
            i = a if lo <= x < hi else b

    def decision_path(self, row: Sequence[float] | np.ndarray) -> tuple[int, ...]:
        """The nodes one row visits, root first, its leaf node last.

        The same checks and comparisons as :meth:`apply_one`, so
        ``leaf[decision_path(row)[-1]] == apply_one(row)``.

        Parameters
        ----------
        row : sequence of float or ndarray, length n_features

        Returns
        -------
        tuple of int
            Node ids (``(0,)`` for a single-leaf tree).
        """
        nodes = self._py_nodes
        if type(row) is np.ndarray:
            row = row.tolist()
        if len(row) != self.n_features:
            raise ValueError(
                f"row has {len(row)} values, but this DecisionTree expects "
                f"{self.n_features}"
            )
        path = [0]
        i = 0
        while True:
            f, lo, hi, a, b, tor = nodes[i]
            if f < 0:
                return tuple(path)
            x = row[f]
            if tor:
                try:
                    x = wrap_angle(x)
                except ValueError:
                    raise ValueError(
                        f"row[{f}] = {x!r} is not a finite angle") from None
            i = a if lo <= x < hi else b
            path.append(i)

    def path_features(self, row: Sequence[float] | np.ndarray) -> tuple[int, set[int]]:
        """The leaf one row reaches and the columns tested on the way there.

        What unlearning needs: the examples that share the leaf and are close on the
        features that made the decision.

        Parameters
        ----------
        row : sequence of float or ndarray, length n_features

        Returns
        -------
        leaf : int
            As :meth:`apply_one`.
        features : set of int
            Column indices of the tests on the path (empty for a single leaf).
        """
        path = self.decision_path(row)
        nodes = self._py_nodes
        return nodes[path[-1]][3], {nodes[i][0] for i in path[:-1]}

    # -- leaves -------------------------------------------------------------------

    def draw(self, leaf: int, u: float) -> int:
        """The class a uniform number picks at one leaf, in proportion to its counts.

        Parameters
        ----------
        leaf : int
        u : float in [0, 1)

        Returns
        -------
        int
            The number of ``cdf[leaf]`` entries <= ``u``
            (``searchsorted(..., side="right")``), at most ``n_classes - 1``; a class
            with a zero count is never drawn.
        """
        k = bisect.bisect_right(self._cdf_rows[leaf], u)
        return k if k < self._K else self._K - 1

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
        cdf = self.cdf[np.asarray(leaves, dtype=np.int64)]
        k = (cdf <= np.asarray(u, dtype=np.float64)[:, None]).sum(axis=1)
        return np.minimum(k, self._K - 1).astype(np.int64)
