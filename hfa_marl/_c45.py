"""C4.5 (as in Weka's J48) growing and pruning, with pie-slice splits on angles.

Private to :mod:`hfa_marl.tree`, which owns the estimator and the file form (the
compiled form is :class:`hfa_marl.compiled.CompiledTree`). The grown tree is a plain
graph of :class:`GrowNode`; :func:`compile_tree` flattens it into the arrays of
interval tests ``lo <= x < hi`` that the compiled form takes.

A node's possible splits are :class:`Candidate` values, each holding one of
:class:`ThresholdSplit`, :class:`ArcSplit` or :class:`CategoricalSplit`;
:func:`_choose` picks among them by J48's rule.

The tree grows breadth first and scores a whole level at once: each ordered column
is sorted once at the root, and the level's nodes sit side by side in that order
(a stable sort by child keeps each node's part sorted), so every threshold of every
continuous column of every node is scored with one cumulative class-count array and
a ``c log2 c`` lookup table (counts are integers: no weights, no missing values).
Arcs are scored per node over pairs of cut gaps, in blocks; categorical splits per
node with one ``bincount``.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from statistics import NormalDist

import numpy as np

from hfa_marl.angles import TWO_PI, wrap_angles

CONTINUOUS, TOROIDAL, CATEGORICAL = 0, 1, 2
_SMALL = 1e-6  # J48's Utils.SMALL: gains and errors compared with this slack
_TIE = 1e-12  # gains this close are ties (only rounding can separate them)
_BLOCK = 1 << 18  # elements per block of the arc pair search


@dataclass(frozen=True, slots=True)
class ThresholdSplit:
    """``x <= t`` on an ordered column, t between the sorted neighbours
    ``below < above`` (placed by :meth:`Grower._threshold`)."""

    row: int  # the column's row in Grower.XT (an index among the ordered columns)
    below: float
    above: float


@dataclass(frozen=True, slots=True)
class ArcSplit:
    """The interval test ``lo <= x < hi`` of an arc on an angle in [0, 2pi); the
    first branch is the interval side when ``swap`` is False, else the other."""

    lo: float
    hi: float
    swap: bool


@dataclass(frozen=True, slots=True)
class CategoricalSplit:
    """One branch per value seen at the node, in sorted order."""

    values: tuple[float, ...]


Split = ThresholdSplit | ArcSplit | CategoricalSplit


@dataclass(frozen=True, slots=True)
class Candidate:
    """An attribute's best split at a node, with the scores J48 chooses by."""

    gain: float  # MDL-corrected for thresholds and arcs
    split_info: float
    feature: int
    split: Split


class GrowNode:
    """A node of the grown tree.

    A binary node tests ``lo <= x < hi`` on ``feature``; the interval side is
    ``children[1]`` when ``swap`` else ``children[0]``. ``children[0]`` is the
    canonical first branch (``x <= t``, or the smaller side of an arc), so the tree
    shape does not depend on where zero is. A categorical node (``values`` set) has
    one child per value seen at the node.
    """

    __slots__ = ("children", "counts", "est", "feature", "hi", "lo", "rows", "swap",
                 "values")

    def __init__(self, rows: np.ndarray, counts: np.ndarray) -> None:
        self.rows = rows
        self.counts = counts
        self.feature = -1
        self.lo = -math.inf
        self.hi = math.inf
        self.swap = False
        self.values: np.ndarray | None = None
        self.children: list[GrowNode] = []
        self.est = 0.0  # estimated errors, set by Pruner.prune

    def make_leaf(self) -> None:
        self.feature, self.values, self.children = -1, None, []


class Grower:
    """Grows an unpruned C4.5 tree on integer class codes ``y`` (0..K-1)."""

    def __init__(self, X: np.ndarray, y: np.ndarray, kinds: list[int], K: int,
                 min_leaf: int) -> None:
        self.X = X.copy()
        for j, k in enumerate(kinds):
            if k == TOROIDAL:
                self.X[:, j] = wrap_angles(self.X[:, j])
        self.y = y.astype(np.int64)
        self.kinds, self.K, self.ms = kinds, K, min_leaf
        n = len(y)
        self.N = n
        self.ord_cols = np.array([j for j, k in enumerate(kinds) if k != CATEGORICAL],
                                 dtype=np.int64)
        self.cat_cols = [j for j, k in enumerate(kinds) if k == CATEGORICAL]
        self.is_tor = np.array([kinds[j] == TOROIDAL for j in self.ord_cols], bool)
        self.cont_rows = np.flatnonzero(~self.is_tor)
        self.tor_rows = np.flatnonzero(self.is_tor)
        self.XT = np.ascontiguousarray(self.X[:, self.ord_cols].T)
        self.XT_flat = self.XT.reshape(-1)
        self.all_cont = len(self.cont_rows) == len(self.ord_cols)
        self.cont_off = (self.cont_rows * n)[:, None]
        self.full = [np.unique(col) for col in self.XT]
        t = np.arange(n + 1, dtype=np.float64)
        t[0] = 1.0
        self.xl = t * np.log2(t)  # c log2 c, with 0 log 0 = 0
        self.eye = np.eye(K, dtype=np.int32)

    # -- growing ------------------------------------------------------------------

    def grow(self) -> GrowNode:
        """Breadth first: the nodes of a level are scored together.

        ``order`` holds, for every ordered column, the rows of the level's nodes,
        node after node (same segments in every column), each segment sorted by
        value; the next level's order is a stable sort of it by child.
        """
        root = GrowNode(np.arange(self.N), np.bincount(self.y, minlength=self.K))
        level = [(root, frozenset())] if self._splittable(root) else []
        order = np.argsort(self.XT, axis=1, kind="stable")
        while level:
            nxt = []
            for (node, used), found in zip(level, self._score(level, order),
                                           strict=True):
                best = _choose(found)
                if best is None:
                    continue
                parts = self._apply_split(node, best)
                below = used | {node.feature} if node.values is not None else used
                for part in parts:
                    child = GrowNode(part, np.bincount(self.y[part],
                                                       minlength=self.K))
                    node.children.append(child)
                    if self._splittable(child):
                        nxt.append((child, below))
            if nxt:
                which = np.full(self.N, -1, dtype=np.int64)
                for i, (child, _) in enumerate(nxt):
                    which[child.rows] = i
                perm = np.argsort(which[order], axis=1, kind="stable")
                gone = order.shape[1] - sum(len(ch.rows) for ch, _ in nxt)
                order = np.take_along_axis(order, perm[:, gone:], axis=1)
            level = nxt
        return root

    def root_candidates(self) -> list[Candidate]:
        """Every attribute's best split at the root: what :func:`_choose` picks
        from (for tests and inspection)."""
        root = GrowNode(np.arange(self.N), np.bincount(self.y, minlength=self.K))
        if not self._splittable(root):
            return []
        order = np.argsort(self.XT, axis=1, kind="stable")
        return self._score([(root, frozenset())], order)[0]

    def _score(self, level: list[tuple[GrowNode, frozenset]], order: np.ndarray
               ) -> list[list[Candidate]]:
        """Candidate splits of each node of a level (segments of ``order``)."""
        sizes = np.array([len(nd.rows) for nd, _ in level])
        starts = np.zeros(len(level), dtype=np.int64)
        np.cumsum(sizes[:-1], out=starts[1:])
        counts = np.array([nd.counts for nd, _ in level])
        e_tot = self.xl[sizes] - self.xl[counts].sum(axis=1)
        msplit = np.minimum(25.0, np.maximum(float(self.ms), 0.1 * sizes / self.K))
        cmin = np.maximum(1, np.ceil(msplit - _SMALL)).astype(np.int64)
        cands = self._thresholds(order, sizes, starts, counts, e_tot, cmin)
        for j, (node, used) in enumerate(level):
            n, s0 = int(sizes[j]), int(starts[j])
            for r in self.tor_rows.tolist():
                arc = self._arc(r, order[r, s0 : s0 + n], counts[j], n,
                                float(e_tot[j]), int(cmin[j]))
                if arc is not None:
                    cands[j].append(arc)
            for f in self.cat_cols:
                if f not in used:
                    cat = self._categorical(f, node.rows, n, float(e_tot[j]))
                    if cat is not None:
                        cands[j].append(cat)
        return cands

    def _splittable(self, node: GrowNode) -> bool:
        n = len(node.rows)
        return n >= 2 * self.ms and int(node.counts.max()) < n

    def _thresholds(self, order: np.ndarray, sizes: np.ndarray, starts: np.ndarray,
                    counts: np.ndarray, e_tot: np.ndarray, cmin: np.ndarray
                    ) -> list[list[Candidate]]:
        """Best MDL-corrected cut of every continuous column at every node of a level.

        A cut after position i of a node's segment leaves nl = i + 1 cases on the
        left; J48 tries every cut between distinct values with both sides >= MinSplit
        (their number is T) and keeps the first best by gain.
        """
        S = len(sizes)
        out: list[list[Candidate]] = [[] for _ in range(S)]
        if not len(self.cont_rows):
            return out
        o = order if self.all_cont else order[self.cont_rows]
        M = o.shape[1]
        seg = np.repeat(np.arange(S), sizes)
        nl = np.arange(1, M + 1) - starts[seg]
        nseg = sizes[seg]
        cseg = cmin[seg]
        V = self.XT_flat.take(o + self.cont_off)
        valid = np.zeros(V.shape, dtype=bool)
        np.greater(V[:, 1:], V[:, :-1], out=valid[:, :-1])
        valid &= (nl >= cseg) & (nl <= nseg - cseg)
        tries = np.add.reduceat(valid, starts, axis=1, dtype=np.int64)
        if not tries.any():
            return out
        Y = self.y.take(o)
        xl = self.xl
        e_split = np.broadcast_to(xl.take(nl) + xl.take(nseg - nl), V.shape)
        if self.K == 2:
            cum = np.cumsum(Y, axis=1)
            left = cum - _before(cum, starts)[:, seg]  # class 1 on the left
            e_split = e_split - (xl.take(left) + xl.take(counts[seg, 1] - left))
            left = nl - left
            e_split -= xl.take(left) + xl.take(counts[seg, 0] - left)
        else:
            cum = np.cumsum(self.eye.take(Y, axis=0), axis=1)
            cum -= _before(cum, starts)[:, seg]
            for k in range(self.K):
                left = cum[:, :, k]
                e_split = e_split - (xl.take(left) + xl.take(counts[seg, k] - left))
        gain = np.where(valid, (e_tot[seg] - e_split) / nseg, -np.inf)
        gmax = np.maximum.reduceat(gain, starts, axis=1)
        pos = np.where(gain >= gmax[:, seg] - _TIE, np.arange(M), M)
        first = np.minimum.reduceat(pos, starts, axis=1)
        corrected = gmax - np.log2(np.maximum(tries, 1)) / sizes  # -inf without cuts
        q, j = np.nonzero(corrected >= _SMALL)
        if not len(q):
            return out
        i = first[q, j]
        p = (i - starts[j] + 1) / sizes[j]
        split = -(p * np.log2(p) + (1 - p) * np.log2(1 - p))
        rows = self.cont_rows[q]
        for jj, g, sp, f, r, a, b in zip(
            j.tolist(), corrected[q, j].tolist(), split.tolist(),
            self.ord_cols[rows].tolist(), rows.tolist(), V[q, i].tolist(),
            V[q, i + 1].tolist(), strict=True,
        ):
            out[jj].append(Candidate(g, sp, f, ThresholdSplit(r, a, b)))
        return out

    def _threshold(self, r: int, a: float, b: float) -> float:
        """C4.5's stored cut between sorted neighbours a < b: the largest training
        value <= their midpoint (the midpoint itself when it rounds up to b)."""
        mid = (a + b) / 2
        if mid >= b:
            mid = a
        full = self.full[r]
        return float(full[np.searchsorted(full, mid, side="right") - 1])

    def _arc(self, r: int, o: np.ndarray, counts: np.ndarray, n: int, e_tot: float,
             c: int) -> Candidate | None:
        """Best arc against its complement on toroidal column ``r``, or None.

        Cuts sit in the gaps between distinct sorted angles, the wrap gap included;
        a pair of cuts is a partition. Only gaps between different classes are tried
        (that loses nothing: fix one cut and the other is a threshold on the circle
        opened there); every valid pair counts in T for the MDL correction, as every
        valid cut does for thresholds. Ties in gain go to the widest pair of gaps,
        then to the smallest reading of the circle from a cut (:func:`key`); all
        three keys are rotation-invariant, so only data that is itself symmetric
        under some rotation can leave a tie, settled by position.
        """
        v = self.XT[r, o]
        yv = self.y[o]
        starts = np.flatnonzero(np.r_[True, v[1:] != v[:-1]])
        m = len(starts)
        if m < 2:
            return None
        u = v[starts]
        G = np.add.reduceat(self.eye[yv], starts, axis=0).astype(np.int64)
        P = np.cumsum(G, axis=0)
        Pn = P.sum(1)
        w = np.empty(m)
        w[:-1] = np.diff(u)
        w[-1] = u[0] + TWO_PI - u[-1]
        pure = (G > 0).sum(1) == 1
        cls = G.argmax(1)
        same = pure & np.roll(pure, -1) & (cls == np.roll(cls, -1))
        # all valid pairs a < b: c <= Pn[b] - Pn[a] <= n - c
        lo = np.searchsorted(Pn, Pn + c, side="left")
        hi = np.searchsorted(Pn, Pn + (n - c), side="right")
        tries = int(np.maximum(hi - lo, 0).sum())
        if tries == 0:
            return None
        C = np.flatnonzero(~same)
        Pc, Pnc = P[C], Pn[C]
        margin_c = w[C]
        k = len(C)
        xl = self.xl
        best_g = -np.inf
        found: list[np.ndarray] = []  # rows of (gain, margin, a, b)
        block = max(1, _BLOCK // k)
        PcT = np.ascontiguousarray(Pc.T)
        present = np.flatnonzero(counts).tolist()
        for a0 in range(0, k - 1, block):
            a1 = min(a0 + block, k - 1)
            nin = Pnc[None, a0 + 1 :] - Pnc[a0:a1, None]  # <= 0 unless b > a
            ok = (nin >= c) & (nin <= n - c)
            if not ok.any():
                continue
            nin = np.maximum(nin, 0)
            e_in, e_out = xl.take(nin), xl.take(n - nin)
            for kk in present:  # the same sums for a side, whichever side it is
                Dk = np.maximum(PcT[kk, None, a0 + 1 :] - PcT[kk, a0:a1, None], 0)
                e_in = e_in - xl.take(Dk)
                e_out = e_out - xl.take(counts[kk] - Dk)
            g = np.where(ok, (e_tot - (e_in + e_out)) / n, -np.inf)
            gm = g.max()
            if gm < best_g - _TIE:
                continue
            best_g = max(best_g, gm)
            ia, jb = np.nonzero(g >= best_g - _TIE)
            ia, jb = ia + a0, jb + a0 + 1
            marg = np.rint((margin_c[ia] + margin_c[jb]) * 1e9)
            found.append(np.column_stack([g[ia - a0, jb - a0 - 1], marg, ia, jb]))
        if not found:
            return None
        F = np.concatenate(found)
        F = F[F[:, 0] >= best_g - _TIE]
        F = F[F[:, 1] == F[:, 1].max()]  # the widest pair of gaps
        qw = np.rint(w * 1e9).astype(np.int64)

        def key(g0: int, g1: int) -> tuple[list[int], int]:
            """The circle read from cut g0 on: rotation-invariant, and equal for two
            cuts only if the data is symmetric under the rotation between them."""
            at = (np.arange(m) + g0 + 1) % m
            return np.column_stack([qw[at], G[at]]).ravel().tolist(), (g1 - g0) % m

        pairs = [(int(C[int(i)]), int(C[int(j)])) for i, j in F[:, 2:4]]
        if len(pairs) > 1:
            pairs.sort(key=lambda ab: min(key(*ab), key(*ab[::-1])))
        ga, gb = pairs[0]
        corrected = best_g - math.log2(tries) / n
        if corrected < _SMALL:
            return None
        nin = int(Pn[gb] - Pn[ga])  # groups ga+1 .. gb: the side after cut ga
        p = nin / n
        split = -(p * math.log2(p) + (1 - p) * math.log2(1 - p))
        full = self.full[r]
        sa, sb = self._cut(u, w, ga, full), self._cut(u, w, gb, full)
        span = sb - sa if sb >= sa else sb - sa + TWO_PI
        q_in, q_out = round(span * 1e9), round((TWO_PI - span) * 1e9)
        # first branch: the side with fewer cases, else the narrower, else by key
        first_inside = (nin, q_in, key(ga, gb)) <= (n - nin, q_out, key(gb, ga))
        s0, s1 = (sa, sb) if first_inside else (sb, sa)  # first branch: (s0, s1]
        lo_, hi_ = float(np.nextafter(s0, np.inf)), float(np.nextafter(s1, np.inf))
        arc = ArcSplit(lo_, hi_, False) if lo_ < hi_ else ArcSplit(hi_, lo_, True)
        return Candidate(corrected, split, int(self.ord_cols[r]), arc)

    @staticmethod
    def _cut(u: np.ndarray, w: np.ndarray, g: int, full: np.ndarray) -> float:
        """Where gap g is cut: the largest training angle (of the whole column) from
        u[g] up to the gap's midpoint (C4.5's rule; 1e-9 rad of slack so a value on
        the midpoint is found whatever the rotation)."""
        m = len(u)
        left = float(u[g])
        i0 = int(np.searchsorted(full, left, side="left"))
        if g < m - 1:
            vals = full[i0 : int(np.searchsorted(full, u[g + 1], side="left"))]
            off = vals - left
        else:  # the wrap gap
            i1 = int(np.searchsorted(full, u[0], side="left"))
            vals = np.concatenate([full[i0:], full[:i1]])
            off = np.concatenate([full[i0:] - left, full[:i1] + (TWO_PI - left)])
        ok = np.flatnonzero(off <= float(w[g]) / 2 + 1e-9)
        return float(vals[ok[-1]])

    def _categorical(self, j: int, rows: np.ndarray, n: int, e_tot: float
                     ) -> Candidate | None:
        yr = self.y[rows]
        vals, inv = np.unique(self.X[rows, j], return_inverse=True)
        nv = len(vals)
        if nv < 2:
            return None
        tab = np.bincount(inv * self.K + yr, minlength=nv * self.K).reshape(nv, self.K)
        bag = tab.sum(1)
        if (bag >= self.ms).sum() < 2:
            return None
        gain = (e_tot - (self.xl[bag].sum() - self.xl[tab].sum())) / n
        if abs(gain) < _SMALL:
            gain = 0.0
        p = bag / n
        split = float(-(p * np.log2(p)).sum())
        return Candidate(float(gain), split, j, CategoricalSplit(tuple(vals.tolist())))

    def _apply_split(self, node: GrowNode, best: Candidate) -> list[np.ndarray]:
        node.feature = best.feature
        split = best.split
        if isinstance(split, CategoricalSplit):
            node.values = np.array(split.values, dtype=np.float64)
        elif isinstance(split, ThresholdSplit):
            t = self._threshold(split.row, split.below, split.above)
            node.lo, node.hi = -math.inf, float(np.nextafter(t, np.inf))
        else:
            node.lo, node.hi, node.swap = split.lo, split.hi, split.swap
        return route(node, node.rows, self.X)


def _before(cum: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Running totals just before each segment starts (zero for the first)."""
    out = np.zeros((cum.shape[0], len(starts), *cum.shape[2:]), dtype=cum.dtype)
    out[:, 1:] = cum[:, starts[1:] - 1]
    return out


def _choose(cands: list[Candidate]) -> Candidate | None:
    """J48's attribute choice: the best gain ratio among candidates with at least
    the average gain (and split information above 1e-3); attribute order breaks
    ties (the first of equal ratios wins)."""
    if not cands:
        return None
    cands.sort(key=lambda c: c.feature)
    avg = sum(c.gain for c in cands) / len(cands)
    best, best_ratio = None, 0.0
    for cand in cands:
        gain, split = cand.gain, cand.split_info
        if gain >= avg - 1e-3 and split > 1e-3 and gain / split > best_ratio + _SMALL:
            best, best_ratio = cand, gain / split
    return best


def route(node: GrowNode, rows: np.ndarray, X: np.ndarray, grow_values: bool = False
          ) -> list[np.ndarray]:
    """Split ``rows`` (indices into ``X``) among ``node``'s branches, in order.

    For a categorical node, values the node has not seen form extra groups after the
    known ones; with ``grow_values`` they become new values of the node (the branch
    J48 would have had for them), in sorted place.
    """
    x = X[rows, node.feature]
    if node.values is None:
        inside = (node.lo <= x) & (x < node.hi)
        a, b = rows[inside], rows[~inside]
        return [b, a] if node.swap else [a, b]
    vals = node.values
    seen, inv = np.unique(x, return_inverse=True)
    if grow_values:
        new = np.setdiff1d(seen, vals)
        if len(new):
            allv = np.union1d(vals, new)
            kids = {float(v): ch for v, ch in zip(vals, node.children, strict=True)}
            node.values = allv
            node.children = [kids.get(float(v))
                             or GrowNode(rows[:0], np.zeros(0, np.int64))
                             for v in allv]
            vals = allv
    parts = [rows[:0]] * len(vals)
    extra = []
    pos = np.searchsorted(vals, seen)
    for i, v in enumerate(seen):
        grp = rows[inv == i]
        if pos[i] < len(vals) and vals[pos[i]] == v:
            parts[pos[i]] = grp
        else:
            extra.append(grp)
    return parts + extra


class Pruner:
    """J48's collapse and pessimistic-error pruning with subtree raising.

    ``prune`` returns a subtree's estimated errors and caches them on the node
    (``est``), so the largest branch is re-evaluated on the node's cases by routing
    only the cases it has not seen (the other branches') through it.
    """

    def __init__(self, X: np.ndarray, y: np.ndarray, K: int, confidence: float) -> None:
        self.X, self.y, self.K, self.cf = X, y, K, confidence
        self.z = NormalDist().inv_cdf(1.0 - confidence)

    def add_errs(self, N: float, e: float) -> float:
        """Errors to add to ``e`` of ``N`` for the upper confidence bound at CF
        (J48's Stats.addErrs)."""
        if e < 1:
            base = N * (1 - self.cf ** (1 / N))
            return base if e == 0 else base + e * (self.add_errs(N, 1.0) - base)
        if e + 0.5 >= N:
            return max(N - e, 0.0)
        z = self.z
        f = e + 0.5
        root = math.sqrt(f * (1 - f / N) + z * z / 4)
        return N * (f + z * z / 2 + z * root) / (N + z * z) - e

    def est_dist(self, counts: list[float]) -> float:
        N = sum(counts)
        if N == 0:
            return 0.0
        e = N - max(counts)
        return e + self.add_errs(N, e)

    def _counts(self, rows: np.ndarray) -> list[float]:
        return np.bincount(self.y[rows], minlength=self.K).tolist()

    def est_branch(self, node: GrowNode, extra: np.ndarray) -> float:
        """Estimated errors of ``node``'s subtree on its own cases plus ``extra``."""
        if len(extra) == 0:
            return node.est
        if node.feature < 0:
            own = node.counts.tolist()
            more = self._counts(extra)
            return self.est_dist([a + b for a, b in zip(own, more, strict=True)])
        parts = route(node, extra, self.X)
        total = 0.0
        for ch, p in zip(node.children, parts, strict=False):
            total += self.est_branch(ch, p)
        for p in parts[len(node.children):]:  # unseen values: J48's empty branches
            total += self.est_dist(self._counts(p))
        return total

    def collapse(self, node: GrowNode) -> None:
        """Make a leaf of each subtree that fits its cases no better than a leaf."""
        errors: dict[int, float] = {}
        order, stack = [], [node]
        while stack:
            nd = stack.pop()
            order.append(nd)
            stack.extend(nd.children)
        for nd in reversed(order):
            errors[id(nd)] = (sum(errors[id(ch)] for ch in nd.children) if nd.children
                              else float(nd.counts.sum() - nd.counts.max()))
        stack = [node]
        while stack:
            nd = stack.pop()
            if nd.feature < 0:
                continue
            if errors[id(nd)] >= float(nd.counts.sum() - nd.counts.max()) - 1e-3:
                nd.make_leaf()
            else:
                stack.extend(nd.children)

    def redistribute(self, node: GrowNode, rows: np.ndarray) -> None:
        node.rows = rows
        node.counts = np.bincount(self.y[rows], minlength=self.K)
        if node.feature >= 0:
            parts = route(node, rows, self.X, True)  # may add branches: first
            for ch, p in zip(node.children, parts, strict=True):
                self.redistribute(ch, p)

    def prune(self, node: GrowNode) -> float:
        """Prune bottom-up; the subtree's estimated errors afterwards."""
        if node.feature < 0:
            node.est = self.est_dist(node.counts.tolist())
            return node.est
        e_tree = 0.0
        for ch in node.children:
            e_tree += self.prune(ch)
        sizes = [len(ch.rows) for ch in node.children]
        ib = int(np.argmax(sizes))
        big = node.children[ib]
        others = [ch.rows for i, ch in enumerate(node.children) if i != ib]
        extra = np.concatenate(others) if others else big.rows[:0]
        e_branch = self.est_branch(big, extra)
        e_leaf = self.est_dist(node.counts.tolist())
        if e_leaf <= e_tree + 0.1 + _SMALL and e_leaf <= e_branch + 0.1 + _SMALL:
            node.make_leaf()
            node.est = e_leaf
        elif e_branch <= e_tree + 0.1 + _SMALL:
            node.feature, node.lo, node.hi = big.feature, big.lo, big.hi
            node.swap, node.values, node.children = big.swap, big.values, big.children
            self.redistribute(node, node.rows)
            self.prune(node)
        else:
            node.est = e_tree
        return node.est


def depth_of(node: GrowNode) -> int:
    stack, deepest = [(node, 0)], 0
    while stack:
        nd, d = stack.pop()
        deepest = max(deepest, d)
        stack.extend((ch, d + 1) for ch in nd.children)
    return deepest


class deep_recursion:
    """Lift the recursion limit for the recursive passes over a deep tree.

    (Python 3.11 calls between Python functions do not grow the C stack.)
    """

    def __init__(self, depth: int) -> None:
        self.need = 4 * depth + 500

    def __enter__(self) -> None:
        self.old = sys.getrecursionlimit()
        if self.need > self.old:
            sys.setrecursionlimit(self.need)

    def __exit__(self, *exc: object) -> None:
        sys.setrecursionlimit(self.old)


def compile_tree(root: GrowNode, K: int) -> dict[str, np.ndarray]:
    """Flatten into interval-test arrays (layout: preorder, first branch first).

    A categorical node becomes a chain of equality tests ``[v, nextafter(v))`` whose
    last ``outside`` is a default leaf holding the node's own counts. A leaf left
    with no cases (possible after subtree raising) takes its nearest non-empty
    ancestor's counts, as J48 answers with the parent's distribution.
    """
    feat: list[int] = []
    lo: list[float] = []
    hi: list[float] = []
    ins: list[int] = []
    outs: list[int] = []
    leaf: list[int] = []
    counts: list[np.ndarray] = []

    def new(f: int, a: float, b: float) -> int:
        feat.append(f)
        lo.append(a)
        hi.append(b)
        ins.append(-1)
        outs.append(-1)
        leaf.append(-1)
        return len(feat) - 1

    def new_leaf(c: np.ndarray) -> int:
        i = new(-1, -math.inf, math.inf)
        leaf[i] = len(counts)
        counts.append(c)
        return i

    def emit(node: GrowNode, fallback: np.ndarray) -> int:
        own = node.counts if node.counts.sum() > 0 else fallback
        if node.feature < 0:
            return new_leaf(own)
        if node.values is None:
            i = new(node.feature, node.lo, node.hi)
            first, second = emit(node.children[0], own), emit(node.children[1], own)
            ins[i], outs[i] = (second, first) if node.swap else (first, second)
            return i
        top = prev = -1
        for v, ch in zip(node.values, node.children, strict=True):
            i = new(node.feature, float(v), float(np.nextafter(v, np.inf)))
            if prev < 0:
                top = i
            else:
                outs[prev] = i
            ins[i] = emit(ch, own)
            prev = i
        outs[prev] = new_leaf(own)
        return top

    with deep_recursion(depth_of(root)):
        emit(root, root.counts)
    return {
        "feature": np.array(feat, dtype=np.int64),
        "lo": np.array(lo, dtype=np.float64),
        "hi": np.array(hi, dtype=np.float64),
        "inside": np.array(ins, dtype=np.int64),
        "outside": np.array(outs, dtype=np.int64),
        "leaf": np.array(leaf, dtype=np.int64),
        "counts": np.array(counts, dtype=np.float64).reshape(len(counts), K),
    }


def learn(X: np.ndarray, y: np.ndarray, kinds: list[int], K: int, min_leaf: int,
          confidence: float, prune: bool) -> dict[str, np.ndarray]:
    """Grow, then (if ``prune``) collapse and prune as J48 does, then compile."""
    g = Grower(X, y, kinds, K, min_leaf)
    root = g.grow()
    if prune:
        p = Pruner(g.X, g.y, K, confidence)
        with deep_recursion(depth_of(root)):
            p.collapse(root)
            p.prune(root)
    return compile_tree(root, K)
