"""The vectorized runtime: one shared HFA advanced for many agents with numpy.

The hierarchy is compiled once: every distinct (HFA, bindings, depth) becomes a
:class:`CompiledNode` with its feature column indices, per-state action codes and
transition functions. All of a node's transitions are then compiled together: every
distinct interval test of its trees becomes one bit, and one lookup table, indexed by
the current state and those bits, gives the next state of a pure leaf, or says an
impure leaf must draw (:class:`Bits`; a node with too many distinct tests for one
table walks all its trees side by side instead, :class:`Forest`).

Runtime state is two arrays per node, over all agents: the current state and the
done flag. A tick walks the hierarchy twice (the transitions of the previous tick,
children first, then the behaviors). Every node works on all rows at once, with a
mask of the agents actually at it: a handful of whole-array operations per node and
test (float32 columns are compared with float32 roundings of the thresholds that give
exactly the float64 answers), one table lookup per node, no per-state grouping, no
gathers by index (except for a node few of many agents are at: its rows are gathered,
see ``_GATHER_SHARE``) and no masked writes (blends instead). The semantics are exactly
those of :mod:`hfa_marl.runtime`, and so are the random draws (:mod:`hfa_marl.rng`:
counter-based, so computing a row that is not at a node changes nothing), so both give
the same actions tick for tick.

When every node has a bit table (and no hand-written transition), and all nodes
share one state dtype (the shipped behaviors do), the whole tick is
instead one compiled call (:mod:`hfa_marl._walk_kernels`, numba, imported on first
use) over the same tables, by blocks of agents: the same work node by node, fused,
in cache, with no per-call cost (a handful of agents paid numpy's per call, many
paid passes over whole arrays). The state arrays of all nodes are then rows of one
table (``self.state[j]`` and ``self.done[j]`` stay the per-node arrays, views of
it), which the call reads and writes in place. The numpy passes above remain for the
other hierarchies (a node that walks a forest, hand-written transitions).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hfa_marl.angles import TWO_PI, wrap_angles
from hfa_marl.compiled import CompiledTree
from hfa_marl.errors import GroundingError, ValidationError
from hfa_marl.grounding import (
    child_binding,
    feature_columns,
    schema_of,
    state_actions,
    top_binding,
)
from hfa_marl.model import (
    DONE_BEHAVIOR,
    HFA,
    START,
    Constant,
    Function,
    Transition,
    Tree,
)
from hfa_marl.rng import DRAWS_PER_TICK, uniforms

_IDLE, _DONE, _ATOMIC, _HFA = 0, 1, 2, 3


@dataclass(frozen=True, eq=False)
class ConstantStep:
    """A transition that always goes to state ``to`` (staying put included)."""

    to: int


@dataclass(frozen=True)
class Read:
    """One column of a tree's input: ``slot`` in the tree's row, read from world
    column ``source`` (-1: the child's done flag), wrapped if ``toroidal``."""

    slot: int
    source: int
    toroidal: bool


@dataclass(frozen=True, eq=False)
class TreeStep:
    """A learned transition: the compiled tree, the state of each of its classes,
    and the columns some split reads (only those are gathered each tick)."""

    tree: CompiledTree
    class_state: np.ndarray
    reads: tuple[Read, ...]


@dataclass(frozen=True, eq=False)
class FunctionStep:
    """A hand-written transition (called once per state per tick when vectorized,
    else once per agent: the documented slow path)."""

    fn: Function


Step = ConstantStep | TreeStep | FunctionStep


@dataclass(eq=False)
class Forest:
    """Every transition of one node as one walk: the trees of all its states side by
    side in one set of walk tables, each state's walk starting at its own root (a
    constant transition is a root that is a leaf). One walk a tick decides all the
    node's agents, whatever state each is in.

    Walk tables are indexed by ``2 * node`` (+1 once a test sends the row outside),
    as :class:`~hfa_marl.compiled.CompiledTree`'s own walk; a leaf loops to itself.
    ``slots``: the tree-row columns some test reads, packed into the walk's rows in
    this order (``wf`` holds those packed positions)."""

    depth: int
    root: np.ndarray  # (k,) 2 * the root node of each state
    wf: np.ndarray
    wlo: np.ndarray
    whi: np.ndarray
    kids: np.ndarray
    wleaf: np.ndarray
    use_lo: bool
    reads: tuple[Read, ...]  # one per packed column
    leaf_state: np.ndarray  # (L,) the plurality class's state
    impure: np.ndarray  # (L,) bool
    any_impure: bool
    cdf: np.ndarray  # (L, K) padded with 1.0
    cls_state: np.ndarray  # (L, K) padded with the last class's state
    reads_done: bool  # some test reads the child's done flag


def _forest(trans: Sequence[Step]) -> Forest:
    wf: list[np.ndarray] = []
    wlo: list[np.ndarray] = []
    whi: list[np.ndarray] = []
    kids: list[np.ndarray] = []
    wleaf: list[np.ndarray] = []
    leaf_state: list[np.ndarray] = []
    impure: list[np.ndarray] = []
    cdfs: list[np.ndarray] = []
    cls: list[np.ndarray] = []
    roots: list[int] = []
    slot_of: dict[int, int] = {}
    reads: list[Read] = []
    at = n_leaves = depth = 0
    use_lo = False
    for i, t in enumerate(trans):
        roots.append(2 * at)
        if isinstance(t, TreeStep):
            tree = t.tree
            for r in t.reads:
                if r.slot not in slot_of:
                    slot_of[r.slot] = len(reads)
                    reads.append(r)
            n = tree.n_nodes
            is_leaf = tree.feature < 0
            me = np.arange(n, dtype=np.int64)
            packed = np.array([slot_of.get(int(f), 0) for f in tree.feature.tolist()],
                              dtype=np.int64)
            wf.append(np.repeat(np.where(is_leaf, 0, packed), 2))
            wlo.append(np.repeat(np.where(is_leaf, -np.inf, tree.lo), 2))
            whi.append(np.repeat(np.where(is_leaf, np.inf, tree.hi), 2))
            k = np.empty(2 * n, dtype=np.int64)
            k[0::2] = 2 * (at + np.where(is_leaf, me, tree.inside))
            k[1::2] = 2 * (at + np.where(is_leaf, me, tree.outside))
            kids.append(k)
            wleaf.append(np.repeat(np.where(is_leaf, tree.leaf + n_leaves, -1), 2))
            leaf_state.append(t.class_state.take(tree.plurality))
            impure.append(~tree.pure)
            cdfs.append(tree.cdf)
            cls.append(np.broadcast_to(t.class_state, tree.cdf.shape))
            use_lo |= bool((tree.lo[~is_leaf] > -np.inf).any())
            depth = max(depth, tree.depth)
            at += n
            n_leaves += tree.n_leaves
        else:  # a constant (or a function, handled apart): one leaf, stay or go
            to = t.to if isinstance(t, ConstantStep) else i
            wf.append(np.zeros(2, np.int64))
            wlo.append(np.full(2, -np.inf))
            whi.append(np.full(2, np.inf))
            kids.append(np.array([2 * at, 2 * at], np.int64))
            wleaf.append(np.array([n_leaves, n_leaves], np.int64))
            leaf_state.append(np.array([to], np.int64))
            impure.append(np.zeros(1, bool))
            cdfs.append(np.ones((1, 1)))
            cls.append(np.array([[to]], np.int64))
            at += 1
            n_leaves += 1
    n_cls = max(c.shape[1] for c in cdfs)
    cdf = np.ones((n_leaves, n_cls))
    cls_state = np.empty((n_leaves, n_cls), np.int64)
    row = 0
    for c, s in zip(cdfs, cls, strict=True):
        cdf[row:row + len(c), : c.shape[1]] = c
        cls_state[row:row + len(c), : c.shape[1]] = s
        cls_state[row:row + len(c), c.shape[1]:] = s[:, -1:]
        row += len(c)
    imp = np.concatenate(impure)
    return Forest(
        depth=depth,
        root=np.array(roots, np.int64),
        wf=np.concatenate(wf), wlo=np.concatenate(wlo), whi=np.concatenate(whi),
        kids=np.concatenate(kids), wleaf=np.concatenate(wleaf), use_lo=use_lo,
        reads=tuple(reads), leaf_state=np.concatenate(leaf_state), impure=imp,
        any_impure=bool(imp.any()), cdf=cdf, cls_state=cls_state,
        reads_done=any(r.source < 0 for r in reads),
    )


#: Up to this many agents (any number, unless a test lowers it), a tick is one
#: compiled call over the nodes' bit tables (:mod:`hfa_marl._walk_kernels`) when
#: every node has one and no hand-written transition. Measured against the numpy
#: paths below with the learned forage (column-major float32 rows, interleaved,
#: 2 shared cores), angles wrapped in the call: 3 us a tick at 10 agents against
#: 100 (and 37 in the plain Python walk it replaced), 7x numpy at 1,000, 2x at
#: 10,000, 1.4x at 100,000 (rows-first: 1.5x at 10,000, even at 100,000); every
#: agent in deposit's done state: 7x at 10, even at 10,000 and 100,000.
_SCALAR = 1 << 62
#: Up to this many agents, a node's tests run as one matrix operation.
_SMALL = 256
#: Up to this many agents, a node's tests on one column run as one binary search
#: (``searchsorted`` into the column's thresholds); beyond, one test at a time
#: (compares stream through memory; the search's branches do not).
_BUCKETS = 1024
#: ... and only for a node with a column of at least this many thresholds (+inf
#: included: three one-sided tests make five).
_BUCKET_MIN_EDGES = 5
#: Rows-first observations are turned column-wise in blocks of this many rows
#: (measured 2x faster than one ``take`` and a transposing copy).
_ROWS_BLOCK = 8192
#: A node whose agents are at most this share of many (over ``_BUCKETS``) tests
#: only those rows, gathered (a go-to under deposit holds about a fifth).
_GATHER_SHARE = 0.3
#: Largest table of a bit-coded node (state bits + test bits); past it, the walk.
_MAX_CODE_BITS = 16


def _ceil32(v: float) -> np.float32:
    """The smallest float32 >= ``v``: for a float32 ``x``, ``x < v`` exactly when
    ``x < _ceil32(v)`` and ``x >= v`` exactly when ``x >= _ceil32(v)``, so float32
    columns are tested without a float64 copy, bit for bit as in float64."""
    with np.errstate(over="ignore"):
        f = np.float32(v)
    if float(f) < v:
        f = np.nextafter(f, np.float32(np.inf))
    return f


@dataclass(frozen=True)
class Test:
    """One distinct interval test ``lo <= x < hi`` of a node's trees on the column
    of ``read``; on the child's done flag, ``on_done``/``on_not_done`` give its
    outcome for a done and a not-done child."""

    read: Read
    lo: float
    hi: float
    lo32: np.float32
    hi32: np.float32
    on_done: bool
    on_not_done: bool


@dataclass(eq=False)
class Bits:
    """A node's transitions as one lookup: each distinct test of its trees is one
    bit, the current state the high bits; ``next_state[code]`` is where the agent
    goes (a pure leaf's class), ``impure[code]`` says a draw decides instead, at
    leaf ``leaf[code]`` of the node's :class:`Forest`."""

    tests: tuple[Test, ...]
    code_dtype: type
    next_state: np.ndarray
    impure: np.ndarray | None
    leaf: np.ndarray


def _bits(trans: Sequence[Step], forest: Forest, state_dtype: type) -> Bits | None:
    k = len(trans)
    keys: dict[tuple[int, float, float], int] = {}
    tests: list[Test] = []
    trees: list[tuple[CompiledTree | None, int, dict[int, Read]]] = []
    leaf0 = 0
    for t in trans:
        if isinstance(t, TreeStep):
            reads = {r.slot: r for r in t.reads}
            tree = t.tree
            for f, lo, hi in zip(tree.feature.tolist(), tree.lo.tolist(),
                                 tree.hi.tolist(), strict=True):
                if f < 0 or (f, lo, hi) in keys:
                    continue
                keys[(f, lo, hi)] = len(tests)
                r = reads[f]
                tests.append(Test(r, lo, hi, _ceil32(lo), _ceil32(hi),
                                  lo <= 1.0 < hi, lo <= 0.0 < hi))
            trees.append((tree, leaf0, reads))
            leaf0 += tree.n_leaves
        else:
            trees.append((None, leaf0, {}))
            leaf0 += 1
    n_t = len(tests)
    s_bits = max(1, (k - 1).bit_length())
    if n_t + s_bits > _MAX_CODE_BITS:
        return None
    leaf = _leaf_table([(tree, off) for tree, off, _ in trees], keys, n_t)
    imp = forest.impure.take(leaf)
    return Bits(
        tests=tuple(tests),
        code_dtype=np.uint8 if n_t + s_bits <= 8 else np.uint16,
        next_state=forest.leaf_state.take(leaf).astype(state_dtype),
        impure=imp if imp.any() else None,
        leaf=leaf,
    )


def _leaf_table(trees: Sequence[tuple[CompiledTree | None, int]],
                keys: Mapping[tuple[int, float, float], int], n_t: int) -> np.ndarray:
    """The forest leaf reached from each (state, test bits) code: every code's walk
    at once, one step per tree level (compiling a node with a dozen tests walked
    thousands of codes one by one in Python: milliseconds a node).
    :func:`_leaf_table_reference` is the same, code by code."""
    codes = np.arange(1 << n_t, dtype=np.int64)
    out = []
    for tree, off in trees:
        if tree is None:
            out.append(np.full(len(codes), off, dtype=np.int64))
            continue
        feat = tree.feature
        shift = np.array([n_t - 1 - keys[(f, lo, hi)] if f >= 0 else 0
                          for f, lo, hi in zip(feat.tolist(), tree.lo.tolist(),
                                               tree.hi.tolist(), strict=True)],
                         dtype=np.int64)
        i = np.zeros(len(codes), dtype=np.int64)
        for _ in range(tree.depth):
            inner = feat.take(i) >= 0
            inside = (codes >> shift.take(i)) & 1
            i = np.where(inner, np.where(inside == 1, tree.inside.take(i),
                                         tree.outside.take(i)), i)
        out.append(off + tree.leaf.take(i).astype(np.int64))
    return np.concatenate(out)


def _leaf_table_reference(trees: Sequence[tuple[CompiledTree | None, int]],
                          keys: Mapping[tuple[int, float, float], int],
                          n_t: int) -> np.ndarray:
    """:func:`_leaf_table`, one code at a time (the plain walk it is tested
    against)."""
    leaf = np.empty(len(trees) << n_t, dtype=np.int64)
    for s, (tree, off) in enumerate(trees):
        for c in range(1 << n_t):
            if tree is None:
                leaf[(s << n_t) | c] = off
                continue
            i = 0
            feat, lo, hi = tree.feature, tree.lo, tree.hi
            while feat[i] >= 0:
                j = keys[(int(feat[i]), float(lo[i]), float(hi[i]))]
                inside = (c >> (n_t - 1 - j)) & 1
                i = int(tree.inside[i] if inside else tree.outside[i])
            leaf[(s << n_t) | c] = off + int(tree.leaf[i])
    return leaf


def _bucket_plan(bits: Bits) -> list[tuple]:
    """Per column the tests of ``bits`` read: its thresholds (sorted, +inf last) in
    float64 and as float32 roundings up (:func:`_ceil32`), and for each bucket of
    either (``searchsorted(..., side="right")``) the code bits of all its tests.
    ``x >= v`` exactly when ``x``'s bucket is at least ``v``'s, ``x < v`` exactly
    when it is below; NaN and +inf fall past the last threshold, where every
    test is false, as ``lo <= x < hi`` is. The done flag: ``(None, extra if done,
    bits if not done, None, None)``."""
    n_t = len(bits.tests)
    by: dict[tuple[int, bool], list[int]] = {}
    for j, t in enumerate(bits.tests):
        by.setdefault((t.read.source, t.read.toroidal), []).append(j)
    out: list[tuple] = []
    for (src, _), js in by.items():
        tests = [bits.tests[j] for j in js]
        w = [1 << (n_t - 1 - j) for j in js]
        if src < 0:
            on = sum(wj for wj, t in zip(w, tests, strict=True) if t.on_done)
            off = sum(wj for wj, t in zip(w, tests, strict=True) if t.on_not_done)
            out.append((None, on - off, off, None, None))
            continue
        plans = []
        for f32 in (False, True):
            cut = (lambda v: float(_ceil32(v))) if f32 else float
            edges = np.array(sorted({cut(v) for t in tests for v in (t.lo, t.hi)}
                                    | {np.inf}), dtype=np.float32 if f32
                             else np.float64)
            pat = np.zeros(len(edges) + 1, dtype=np.intp)
            at = np.arange(len(edges) + 1)
            for wj, t in zip(w, tests, strict=True):
                lo, hi = np.searchsorted(edges, [cut(t.lo), cut(t.hi)], side="right")
                pat += wj * ((at >= lo) & (at < hi))
            plans += [edges, pat]
        out.append((tests[0].read, *plans))
    return out


@dataclass(eq=False)
class CompiledNode:
    """One (HFA, bindings, depth) of a hierarchy, ready for array work."""

    id: int
    hfa: HFA
    binding: dict[str, str]
    depth: int
    cols: np.ndarray
    kind: list[int]
    action: list[int]
    child: list[CompiledNode | None]
    trans: list[Step] = field(default_factory=list)
    # array forms, filled once the states are known
    const_next: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    action_table: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    done_state: int = -1
    has_children: bool = False
    #: (state, child) of each state whose behavior is an HFA
    children: list[tuple[int, CompiledNode]] = field(default_factory=list)
    #: states whose transition is a hand-written function
    functions: list[int] = field(default_factory=list)
    forest: Forest | None = None
    bits: Bits | None = None
    action_small: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    state_dtype: type = np.int8

    def finish(self) -> None:
        k = len(self.kind)
        self.const_next = np.array(
            [t.to if isinstance(t, ConstantStep) else i
             for i, t in enumerate(self.trans)],
            dtype=np.int64,
        )
        self.action_table = np.array(self.action, dtype=np.int64)
        small = not self.action or (min(self.action) >= -128 and max(self.action) < 128)
        self.action_small = self.action_table.astype(np.int8 if small else np.int64)
        self.done_state = next((i for i in range(k) if self.kind[i] == _DONE), -1)
        self.has_children = any(c is not None for c in self.child)
        self.children = [(i, c) for i, c in enumerate(self.child) if c is not None]
        self.functions = [i for i, t in enumerate(self.trans)
                          if isinstance(t, FunctionStep)]
        if len(self.trans) == k:
            self.forest = _forest(self.trans)
            self.bits = _bits(self.trans, self.forest, self.state_dtype)


def compile_hierarchy(
    behavior: HFA,
    columns: Sequence[str],
    actions: Sequence[str],
    bind: Mapping[str, str] | None,
) -> list[CompiledNode]:
    """Every distinct node of the hierarchy, root first."""
    nodes: list[CompiledNode] = []
    cache: dict[tuple, CompiledNode] = {}

    def build(hfa: HFA, binding: dict[str, str], depth: int) -> CompiledNode:
        if depth >= DRAWS_PER_TICK:
            raise ValidationError(f"{hfa.name}: hierarchy deeper than {DRAWS_PER_TICK}")
        key = (id(hfa), tuple(sorted(binding.items())), depth)
        if key in cache:
            return cache[key]
        acts = state_actions(hfa, actions)
        node = CompiledNode(
            id=len(nodes),
            hfa=hfa,
            binding=binding,
            depth=depth,
            cols=np.asarray(feature_columns(hfa, binding, columns), dtype=np.intp),
            kind=[],
            action=[],
            child=[],
        )
        cache[key] = node
        nodes.append(node)
        for i, s in enumerate(hfa.states):
            if isinstance(s.behavior, HFA):
                node.kind.append(_HFA)
                node.action.append(-1)
                node.child.append(
                    build(s.behavior, child_binding(binding, s.bindings), depth + 1)
                )
            else:
                node.kind.append(
                    _IDLE
                    if i == 0
                    else _DONE
                    if s.behavior == DONE_BEHAVIOR
                    else _ATOMIC
                )
                node.action.append(acts[i])
                node.child.append(None)
            node.trans.append(_step(hfa.transitions[i], hfa, node.cols))
        node.state_dtype = np.int8 if len(hfa.states) <= 127 else np.int64
        node.finish()
        return node

    build(behavior, dict(bind or {}), 0)
    return nodes


def _step(t: Transition, hfa: HFA, cols: np.ndarray) -> Step:
    """The array form of transition ``t`` of ``hfa`` (feature columns ``cols``)."""
    names = hfa.state_names
    if isinstance(t, Constant):
        return ConstantStep(names.index(t.to))
    if isinstance(t, Tree):
        ct = t.tree.tree_
        n_sel = len(hfa.features)
        return TreeStep(
            ct,
            np.array([names.index(str(c)) for c in t.tree.classes_], dtype=np.int64),
            tuple(Read(j, -1 if j == n_sel else int(cols[j]), bool(ct.toroidal[j]))
                  for j in ct.used_features),
        )
    if isinstance(t, Function):
        return FunctionStep(t)
    raise ValidationError(f"{hfa.name}: unknown transition {t!r}")


#: :func:`wrap_column` takes its short cut for columns within [-this, this].
_NEAR_WRAP = 4.0


def wrap_column(col: np.ndarray) -> np.ndarray:
    """``wrap_angles(col.astype(np.float64))``, the same bits, cheaper for a column
    within [-4, 4] (the world's angles are in [-pi, pi)): there ``x / 2pi`` floors
    to -1 or 0 exactly (an underflow to -0.0 included: the reference then adds
    2pi too), so the wrap is ``x + 2pi`` for a negative ``x`` and ``x`` otherwise
    (+0.0 for -0.0, as the reference), a result rounded to 2pi set to 0, and no
    result below 0. One min/max checks the range (NaN and inf fail it, and so
    does a column that is not numbers: the reference wrap then). About 4x cheaper
    than the reference at 100,000 rows."""
    if (col.dtype.kind not in "fiu" or not len(col)
            or not (col.min() >= -_NEAR_WRAP and col.max() <= _NEAR_WRAP)):
        return wrap_angles(col.astype(np.float64))
    out = np.multiply(col < 0, TWO_PI)  # 2pi where negative, 0.0 elsewhere: float64
    out += col
    top = out >= TWO_PI
    if top.any():
        out[top] = 0.0
    return out


def _blend(dst: np.ndarray, src: np.ndarray, where: np.ndarray) -> None:
    """``dst[where] = src[where]``, in place, as arithmetic (masked writes and
    ``copyto(where=)`` measured several times slower)."""
    d = np.subtract(src, dst, dtype=dst.dtype, casting="unsafe")
    d *= where
    dst += d


_kernels = None


def _walk():
    """The compiled tick (:mod:`hfa_marl._walk_kernels`), loaded (and numba
    imported) on first use."""
    global _kernels
    if _kernels is None:
        from hfa_marl import _walk_kernels

        _kernels = _walk_kernels
    return _kernels


#: Placeholders for the compiled tick's absent arguments (no extra columns, all
#: rows, no forced root): never read.
_NO_COLUMNS = np.zeros((0, 0))
_NO_ROWS = np.zeros(0, dtype=np.intp)


def _numbers(a: np.ndarray) -> np.ndarray | None:
    """``a`` as the compiled tick reads it: float32 and float64 as they are, other
    numbers and booleans as float64 (as the numpy paths compare them: exactly
    below 2**53), None for anything else."""
    if a.ndim != 2:
        return None
    if a.dtype == np.float32 or a.dtype == np.float64:
        return a
    if a.dtype.kind in "biuf":
        return a.astype(np.float64)
    return None


def _walk_plan(nodes: Sequence[CompiledNode]) -> tuple:
    """Every node's tables packed into ``(itab, ftab)`` for
    :func:`hfa_marl._walk_kernels.tick` (its docstring has the layout). An
    agent's tests read its slots: 0 the child's done flag, then every world
    column some test reads, as a number or as an angle (the tick wraps those),
    in the order the nodes' tests first read them; each node lists the slots
    its tests read, which the tick reads for a block when a node first needs
    them."""
    from hfa_marl import _walk_kernels as k

    reads: list[tuple[int, bool]] = []  # slot 1 + i reads reads[i]
    for nd in nodes:
        for t in nd.bits.tests:
            key = (t.read.source, bool(t.read.toroidal))
            if key[0] >= 0 and key not in reads:
                reads.append(key)
    pre = k.PREAMBLE
    head = np.zeros(pre + len(nodes) * k.HEADER, dtype=np.int64)
    ints: list[np.ndarray] = [head]
    floats: list[np.ndarray] = [np.zeros(0)]
    at = [len(head), 0]

    def put(a, dtype, into: list, which: int) -> int:
        a = np.asarray(a, dtype=dtype).reshape(-1)
        into.append(a)
        at[which] += len(a)
        return at[which] - len(a)

    head[k.G_NCOLS] = len(reads)
    head[k.G_COLS] = put([c for c, _ in reads], np.int64, ints, 0)
    head[k.G_WRAP] = put([int(w) for _, w in reads], np.int64, ints, 0)
    head[k.G_ORDER] = put(sorted(range(len(nodes)), key=lambda j: nodes[j].depth),
                          np.int64, ints, 0)
    for nd in nodes:
        b, f = nd.bits, nd.forest
        slots = [0 if t.read.source < 0 else
                 1 + reads.index((t.read.source, bool(t.read.toroidal)))
                 for t in b.tests]
        h = head[pre + nd.id * k.HEADER:pre + (nd.id + 1) * k.HEADER]
        h[k.H_NTESTS] = len(b.tests)
        h[k.H_SLOT] = put(slots, np.int64, ints, 0)
        h[k.H_LOHI] = put([v for t in b.tests for v in (t.lo, t.hi)], np.float64,
                          floats, 1)
        h[k.H_NEXT] = put(b.next_state, np.int64, ints, 0)
        h[k.H_IMPURE] = -1 if b.impure is None else put(b.impure, np.int64, ints, 0)
        h[k.H_LEAF] = put(b.leaf, np.int64, ints, 0)
        h[k.H_CDF] = put(f.cdf, np.float64, floats, 1)
        h[k.H_CLS] = put(f.cls_state, np.int64, ints, 0)
        h[k.H_NCLS] = f.cdf.shape[1]
        h[k.H_CHILD] = put([-1 if c is None else c.id for c in nd.child], np.int64,
                           ints, 0)
        h[k.H_ACTION] = put(nd.action, np.int64, ints, 0)
        h[k.H_DONE] = nd.done_state
        h[k.H_DEPTH] = nd.depth
        h[k.H_NSTATES] = len(nd.kind)
        mine = sorted({sl for sl in slots if sl > 0})
        h[k.H_NREAD] = len(mine)
        h[k.H_READ] = put(mine, np.int64, ints, 0)
    return np.concatenate(ints), np.concatenate(floats)


class VectorRuntime:
    """Runtime state of one behavior over ``n`` agents, advanced all at once."""

    def __init__(
        self,
        behavior: HFA,
        world: object,
        *,
        bind: Mapping[str, str] | None = None,
        stochastic: bool = True,
    ):
        if not isinstance(behavior, HFA):
            raise GroundingError(f"expected an HFA, got {type(behavior).__name__}")
        self.columns, self.actions = schema_of(world)
        self.behavior = behavior
        self.stochastic = stochastic
        self.nodes = compile_hierarchy(
            behavior, self.columns, self.actions, top_binding(behavior, bind)
        )
        self.root = self.nodes[0]
        #: every world column the hierarchy may read (its nodes' feature columns,
        #: which its trees and functions read from): a caller that builds ``obs``
        #: may leave the other columns stale (:meth:`Team.command` copies these only)
        self.reads: tuple[int, ...] = tuple(sorted(
            {int(c) for nd in self.nodes for c in nd.cols}))
        self.n = 0
        self.reset(np.zeros(0, dtype=np.uint64))

    def reset(self, keys: np.ndarray) -> None:
        """Start every agent over; ``keys`` are their random stream keys."""
        self.keys = np.asarray(keys, dtype=np.uint64).copy()
        self.n = len(self.keys)
        dtypes = {nd.state_dtype for nd in self.nodes}
        if len(dtypes) == 1:  # one table, a row a node: the compiled tick's form
            self._state2d = np.zeros((len(self.nodes), self.n), dtype=dtypes.pop())
            self.state = list(self._state2d)
        else:
            self._state2d = None
            self.state = [np.zeros(self.n, dtype=nd.state_dtype) for nd in self.nodes]
        self._done2d = np.zeros((len(self.nodes), self.n), dtype=bool)
        self.done = list(self._done2d)
        self.ticks = np.zeros(self.n, dtype=np.uint64)
        self._all = np.arange(self.n)
        small = all(len(nd.action) == 0 or (-128 <= min(nd.action) and
                                            max(nd.action) < 128) for nd in self.nodes)
        self._actions = np.zeros(self.n, dtype=np.int8 if small else np.int64)
        self._bases: dict[tuple[int, int], np.ndarray] = {}
        self._plans: dict[int, tuple] = {}
        self._walk_tables: tuple | None = None  # (the root's Bits, _walk_plan)

    def __getstate__(self) -> dict:
        # the per-node lists are views of the 2-D tables the compiled tick writes:
        # a copy or a pickle must make them views of *its* tables again (copied one
        # by one they would be arrays of their own, stale after the copy's next tick)
        d = self.__dict__.copy()
        if d.get("_state2d") is not None:
            del d["state"]
        del d["done"]
        return d

    def __setstate__(self, d: dict) -> None:
        self.__dict__.update(d)
        if self._state2d is not None:
            self.state = list(self._state2d)
        self.done = list(self._done2d)

    def step(
        self,
        obs: np.ndarray,
        idx: np.ndarray | None = None,
        root_next: np.ndarray | int | None = None,
        *,
        extra: np.ndarray | None = None,
    ) -> np.ndarray:
        """One tick for the agents ``idx`` (default: all); ``obs`` has one row per
        agent of the runtime (all world columns). Returns their action indices.

        ``root_next`` (one state index, or one per agent of ``idx``) replaces the
        root's own transition this tick: the root goes there, its children still
        take their own (how a group mirrors a demonstrated agent).

        ``extra``: the last columns, apart (``obs`` then has the others): a team's
        members step on the world's own observation and the team-target columns
        without the two being copied into one table, when :meth:`takes_extra`
        (else they are joined here)."""
        if type(obs) is not np.ndarray:
            obs = np.asarray(obs)
        width = obs.shape[1] if obs.ndim == 2 else -1
        if extra is not None:
            extra = np.asarray(extra)
            if extra.ndim != 2 or width < 0 or len(extra) != len(obs):
                raise ValueError(f"extra columns must be one row per agent, got "
                                 f"{extra.shape} beside {obs.shape}")
            width += extra.shape[1]
        if width != len(self.columns) or obs.shape[0] != self.n:
            raise ValueError(
                f"observations must have shape ({self.n}, {len(self.columns)}), "
                f"got {obs.shape}" + ("" if extra is None else
                                      f" and {extra.shape} extra")
            )
        n = self.n
        forced = None
        if root_next is not None:
            shape = (n,) if idx is None else np.shape(idx)
            forced = np.broadcast_to(np.asarray(root_next, dtype=np.int64), shape)
            k = len(self.root.kind)
            if forced.size and (forced.min() < 0 or forced.max() >= k):
                raise ValueError(f"root_next must be state indices of "
                                 f"{self.root.hfa.name}; got {forced.tolist()[:5]}")
        if n <= _SCALAR:
            plan = self._walk_plan()
            if plan is not None:
                got = self._walk_step(plan, obs, extra, idx, forced)
                if got is not None:
                    return got
        cols: dict = {}  # the tick's columns, read once (see _column)
        if extra is not None:
            if self._numpy_takes_extra(obs):
                cols["extra"] = (obs.shape[1], extra)
            else:
                obs = np.concatenate([obs, extra], axis=1)
        ticks = self.ticks
        # Every node works on all rows at once; ``active`` (None: every row) says
        # which rows are at the node: no gathers by index, no per-state groups.
        if idx is None:
            # min, not all(): all() casts every uint64 to bool, min only compares
            active = None if not n or ticks.min() > 0 else ticks > 0
            performing = None
            if forced is not None:
                forced = forced.astype(self.root.state_dtype)
        else:
            idx = np.asarray(idx, dtype=np.intp)
            performing = np.zeros(n, dtype=bool)
            performing[idx] = True
            active = performing & (ticks > 0)
            if forced is not None:
                full = self.state[0].copy()
                full[idx] = forced
                forced = full
        if n and (active is None or active.any()):
            self._decide(self.root, active, cols, obs, forced)
        actions = self._actions
        self._perform(self.root, performing, actions)
        if idx is None:
            ticks += np.uint64(1)
            return actions.astype(np.int64)
        ticks[idx] += np.uint64(1)
        return actions[idx].astype(np.int64)

    def takes_extra(self, obs: np.ndarray) -> bool:
        """Whether :meth:`step` reads ``extra`` columns where they are (else it
        joins them to ``obs`` first): in the compiled tick (every node a bit
        table, numbers), or when every column read goes
        through :meth:`_column` (many agents, column-major observations, every
        node a bit table, no hand-written functions)."""
        if (self.n <= _SCALAR and obs.ndim == 2 and obs.dtype.kind in "fbiu"
                and self._walk_plan() is not None):
            return True
        return self._numpy_takes_extra(obs)

    def _numpy_takes_extra(self, obs: np.ndarray) -> bool:
        """:meth:`takes_extra` for the numpy paths."""
        if self.n <= _SMALL or obs.ndim != 2 or not obs.flags.f_contiguous:
            return False
        bits = tuple(nd.bits for nd in self.nodes)
        got = self._plans.get("extra")
        if got is None or len(got[0]) != len(bits) or any(
                a is not b for a, b in zip(got[0], bits, strict=True)):
            ok = all(nd.bits is not None and not nd.functions for nd in self.nodes)
            got = self._plans["extra"] = (bits, ok)
        return got[1]

    # -- the compiled tick: every node's tables, one call ---------------------------

    def _walk_plan(self) -> tuple | None:
        """The tables of every node's :class:`Bits` packed for
        :func:`hfa_marl._walk_kernels.tick` (None: some node has no table or a
        hand-written transition, or the nodes' states differ in width; then
        numpy does the tick)."""
        got = self._walk_tables  # only retarget changes a table, the root's
        if got is not None and got[0] is self.root.bits:
            return got[1]
        plan = None
        if self._state2d is not None and all(
                nd.bits is not None and not nd.functions for nd in self.nodes):
            plan = _walk_plan(self.nodes)
        self._walk_tables = (self.root.bits, plan)
        return plan

    def _walk_step(self, plan: tuple, obs: np.ndarray, extra: np.ndarray | None,
                   idx: np.ndarray | None, forced: np.ndarray | None
                   ) -> np.ndarray | None:
        """:meth:`step` as one compiled call (None: not for these arguments:
        observations that are not numbers, an ``idx`` that is not a 1-d array of
        rows; then numpy does the tick, and says what is wrong)."""
        itab, ftab = plan
        n = self.n
        obs = _numbers(obs)
        if obs is None:
            return None
        if extra is None:
            extra = _NO_COLUMNS
        else:
            extra = _numbers(extra)
            if extra is None:
                return None
        k = _walk()
        flags = k.STOCHASTIC if self.stochastic else 0
        if idx is None:
            m, idx = n, _NO_ROWS
            flags |= k.ALL_ROWS
        else:
            idx = np.asarray(idx)
            if idx.ndim != 1 or idx.dtype.kind not in "iu":
                return None
            idx = np.ascontiguousarray(idx, dtype=np.intp)
            m = len(idx)
        if forced is None:
            forced = _NO_ROWS
        else:
            forced = np.ascontiguousarray(forced, dtype=np.intp)
            flags |= k.FORCED
        out = np.empty(m, dtype=np.int64)
        if not k.tick(obs, extra, idx, forced, self._state2d, self._done2d,
                      self.ticks, self.keys, itab, ftab, flags, out):
            return None
        return out

    def retarget(self, hfa: HFA) -> None:
        """Let the root take the transitions of ``hfa``, an HFA over (a subset of)
        the root's states, its features and parameters: a state ``hfa`` lacks stays
        put. The runtime state is kept (a session's group picks up a retrained HFA
        at once)."""
        root = self.root
        names = root.hfa.state_names
        unknown = [n for n in hfa.state_names if n not in names]
        if unknown or hfa.features != root.hfa.features:
            raise ValidationError(
                f"{hfa.name}: cannot take the place of {root.hfa.name}'s transitions "
                + (f"(states {unknown} are not its states)" if unknown else
                   "(different features)"))
        steps: list[Step] = []
        for s in root.hfa.states:
            if s.name in hfa.state_names:
                t = hfa.transitions[hfa.state_index(s.name)]
            else:
                t = Constant(s.name)
            steps.append(_step(t, root.hfa, root.cols))
        root.trans = steps
        root.finish()
        self._walk_tables = None

    # -- one node ----------------------------------------------------------------
    # A node works on every row; ``active`` (a bool mask, None for every row) marks
    # the agents actually at it, and only their state is written. The draws are
    # counter-based, so computing a row that is not at the node changes nothing.

    def _decide(self, node: CompiledNode, active: np.ndarray | None, cols: dict,
                obs: np.ndarray, forced: np.ndarray | None = None) -> None:
        """The transition half of a tick for the ``active`` agents, children first;
        ``forced``: the node's next states (all rows), replacing its transitions.
        ``cols``: the tick's float columns, read once (see :meth:`_column`)."""
        state = self.state[node.id]
        st = state
        here: list[tuple[int, np.ndarray, CompiledNode]] = []
        for k, child in node.children:
            m = st == k
            if active is not None:
                m &= active
            if m.any():
                self._decide(child, m, cols, obs)
                here.append((k, m, child))
        if forced is not None:
            nxt = forced
        else:
            child_done = None
            if node.forest.reads_done:
                child_done = np.zeros(self.n, dtype=bool)
                for _, m, child in here:
                    child_done |= m & self.done[child.id]
            rows = self._few_rows(node, active)
            if rows is None:
                nxt = self._next(node, st, active, cols, obs, child_done)
            else:  # a few agents at a node with tests: decide those rows only
                nxt = st.copy()
                nxt[rows] = self._next_rows(node, st.take(rows), rows, cols, obs,
                                            None if child_done is None
                                            else child_done.take(rows))
            for k in node.functions:
                m = st == k
                if active is not None:
                    m &= active
                pos = np.flatnonzero(m)
                if len(pos):
                    flags = (np.zeros(len(pos), dtype=bool) if child_done is None
                             else child_done[pos])
                    x = obs[pos][:, node.cols]
                    nxt[pos] = self._function(node, k, node.trans[k].fn, x, flags)
        # entering a different HFA state resets that child, in bulk
        if node.has_children:
            ent = nxt != st
            if active is not None:
                ent &= active
            if ent.any():
                for k, child in node.children:
                    keep = nxt != k
                    keep |= ~ent
                    # blends, not masked writes: several times cheaper in numpy
                    self.state[child.id] *= keep
                    self.done[child.id] &= keep
        if active is None:
            state[...] = nxt
        else:
            _blend(state, nxt, active)

    def _small_code(self, node: CompiledNode, bits: Bits, st: np.ndarray,
                    cols: dict, obs: np.ndarray, child_done: np.ndarray | None
                    ) -> np.ndarray:
        """The lookup code of every row, all tests in one go (a few rows: numpy's
        cost per call, not per row, is what counts). Columns in float64, exactly
        the reference's values."""
        plan = self._plans.get(node.id)
        if plan is None or plan[0] is not bits:
            keys = [(t.read.source, t.read.toroidal) for t in bits.tests
                    if t.read.source >= 0]
            uniq = list(dict.fromkeys(keys))
            where = {k: i for i, k in enumerate(uniq)}
            src = np.array([where.get((t.read.source, t.read.toroidal), 0)
                            for t in bits.tests], dtype=np.intp)
            done = [j for j, t in enumerate(bits.tests) if t.read.source < 0]
            n_t = len(bits.tests)
            # no angle among them: the tests' columns in one gather from ``obs``
            # (compared as they are: a float32 or integer value against a
            # float64 threshold compares as its float64 value, the reference's)
            direct = None if any(tor for _, tor in uniq) else np.array(
                [max(t.read.source, 0) for t in bits.tests], dtype=np.intp)
            plan = (bits, uniq, src, done,
                    np.array([t.hi for t in bits.tests]),
                    np.array([t.lo for t in bits.tests]),
                    (1 << np.arange(n_t - 1, -1, -1)).astype(np.intp), n_t, direct)
            self._plans[node.id] = plan
        _, uniq, src, done, hi, lo, w, n_t, direct = plan
        key = ("small", *uniq)
        x = cols.get(key)
        if x is None and direct is not None and obs.dtype.kind in "fiub":
            x = obs.take(direct, axis=1)  # no angles: the test columns themselves
        else:
            if x is None:
                x = np.empty((self.n, max(1, len(uniq))), dtype=np.float64)
                for j, (c, tor) in enumerate(uniq):
                    x[:, j] = wrap_angles(obs[:, c].astype(np.float64)) if tor \
                        else obs[:, c]
                cols[key] = x
            x = x.take(src, axis=1)
        if done:
            x[:, done] = child_done[:, None]
        b = x < hi
        b &= x >= lo
        code = b @ w
        code += st.astype(np.intp) << n_t
        return code

    def _bucket_code(self, node: CompiledNode, bits: Bits, st: np.ndarray,
                     cols: dict, obs: np.ndarray, child_done: np.ndarray | None
                     ) -> np.ndarray | None:
        """The lookup code of every row, one binary search per column read: the
        column's thresholds cut the line into buckets, and each bucket has one
        outcome for every test on that column (a pattern of code bits), so a
        column costs a search and a gather, however many tests read it. None
        when no column has enough tests for that to pay (then test by test)."""
        key = ("buckets", node.id)
        plan = self._plans.get(key)
        if plan is None or plan[0] is not bits:
            cuts = _bucket_plan(bits)
            # a search costs about as much as three compares: worth it only for
            # a column with enough thresholds
            worth = any(r is not None and len(b64) >= _BUCKET_MIN_EDGES
                        for r, b64, *_ in cuts)
            plan = self._plans[key] = (bits, cuts if worth else None)
        if plan[1] is None:
            return None
        n_t = len(bits.tests)
        code = np.left_shift(st, n_t, dtype=np.intp)
        for r, b64, p64, b32, p32 in plan[1]:
            if r is None:  # the child's done flag: p64 when not done, b64 more if so
                if p64:
                    code += p64
                if b64:
                    code += child_done * b64
                continue
            x = self._column(cols, obs, r)
            if x.dtype == np.float32:
                code += p32.take(np.searchsorted(b32, x, side="right"))
            else:
                code += p64.take(np.searchsorted(b64, x, side="right"))
        return code

    def _rows_first(self, cols: dict, obs: np.ndarray, source: int) -> np.ndarray:
        """Column ``source`` of rows-first observations (a dict env's), contiguous:
        every column the hierarchy reads, copied out in one pass a tick (a strided
        pass per column would read the whole table each time)."""
        got = cols.get("rows-first")
        if got is None:
            used = sorted({r.source for nd in self.nodes for t in nd.trans
                           if isinstance(t, TreeStep) for r in t.reads
                           if r.source >= 0})
            table = np.empty((len(used), len(obs)), dtype=obs.dtype)
            pick = np.array(used, dtype=np.intp)
            for s in range(0, len(obs), _ROWS_BLOCK):  # blocks that stay in cache
                table[:, s:s + _ROWS_BLOCK] = obs[s:s + _ROWS_BLOCK, pick].T
            got = cols["rows-first"] = ({c: i for i, c in enumerate(used)}, table)
        where, table = got
        i = where.get(source)
        return obs[:, source] if i is None else table[i]

    def _column(self, cols: dict, obs: np.ndarray, r: Read) -> np.ndarray:
        """World column ``r.source`` as the tests read it (float32 or float64 as
        given; angles wrapped, in float64), made once a tick."""
        key = (r.source, r.toroidal)
        col = cols.get(key)
        if col is None:
            apart = cols.get("extra")
            if apart is not None and r.source >= apart[0]:
                col = apart[1][:, r.source - apart[0]]
            elif not obs.flags.f_contiguous and self.n > _SMALL:
                col = self._rows_first(cols, obs, r.source)
            else:
                col = obs[:, r.source]
            if r.toroidal:
                col = wrap_column(col)
            elif col.dtype != np.float32 and col.dtype != np.float64:
                col = col.astype(np.float64)
            cols[key] = col
        return col

    def _few_rows(self, node: CompiledNode, active: np.ndarray | None
                  ) -> np.ndarray | None:
        """The rows at ``node`` when they are few enough (at most
        ``_GATHER_SHARE`` of many agents) that gathering them and testing those
        alone costs less than testing every row; else None. Only for a node with
        a bit table, tests and no hand-written transition."""
        if active is None or self.n <= max(_SMALL, _BUCKETS) or node.functions:
            return None
        bits = node.bits
        if bits is None or not bits.tests:
            return None
        if np.count_nonzero(active) > _GATHER_SHARE * self.n:  # cheaper than
            return None  # the indices
        return np.flatnonzero(active)

    def _next_rows(self, node: CompiledNode, st: np.ndarray, rows: np.ndarray,
                   cols: dict, obs: np.ndarray, child_done: np.ndarray | None
                   ) -> np.ndarray:
        """:meth:`_next` for the agents ``rows`` only (``st``, ``child_done``:
        theirs): each column a test reads is gathered (wrapped after the gather:
        the wrap is elementwise, the same bits), then the same table and draws
        (each row's own key and tick). :meth:`_next` over all rows is the
        reference it is tested against."""
        sub: dict = {}
        for t in node.bits.tests:
            r = t.read
            key = (r.source, r.toroidal)
            if r.source >= 0 and key not in sub:
                raw = self._column(cols, obs, Read(r.slot, r.source, False)) \
                    if r.toroidal else self._column(cols, obs, r)
                col = raw.take(rows)
                sub[key] = wrap_column(col) if r.toroidal else col
        return self._next(node, st, None, sub, obs, child_done, rows)

    def _next(self, node: CompiledNode, st: np.ndarray, active: np.ndarray | None,
              cols: dict, obs: np.ndarray, child_done: np.ndarray | None,
              rows: np.ndarray | None = None) -> np.ndarray:
        """Next state of every row from its current state ``st`` (only the active
        rows' answers are used). ``rows``: ``st`` is those agents' only, and
        ``cols`` holds every column the tests read, for those rows (see
        :meth:`_next_rows`)."""
        bits = node.bits
        n = self.n if rows is None else len(rows)
        if bits is None:  # too many distinct tests for one table: walk the forest
            return self._walk(node, node.forest, st.astype(np.intp), None, obs,
                              child_done)
        # (gathered ``rows`` go test by test: the two paths below read ``obs``)
        if bits.tests and rows is None and self.n <= _SMALL:
            code = self._small_code(node, bits, st, cols, obs, child_done)
        elif bits.tests and rows is None and self.n <= _BUCKETS and (
                code := self._bucket_code(node, bits, st, cols, obs, child_done)
        ) is not None:
            pass
        elif bits.tests:
            code = st.astype(bits.code_dtype)
            b = np.empty(n, dtype=bool)
            bv = b.view(np.uint8) if bits.code_dtype is np.uint8 else b
            tmp = None
            for t in bits.tests:
                code += code
                r = t.read
                if r.source < 0:
                    if t.on_done == t.on_not_done:
                        if t.on_done:
                            code += np.uint8(1)
                        continue
                    if t.on_done:
                        code |= child_done.view(np.uint8) if bv is not b \
                            else child_done
                    else:
                        np.logical_not(child_done, out=b)
                        code |= bv
                    continue
                x = self._column(cols, obs, r)
                f32 = x.dtype == np.float32
                np.less(x, t.hi32 if f32 else t.hi, out=b)
                if t.lo > -np.inf:
                    if tmp is None:
                        tmp = np.empty(n, dtype=bool)
                    np.greater_equal(x, t.lo32 if f32 else t.lo, out=tmp)
                    b &= tmp
                code |= bv
        else:
            code = st
        if code.dtype != np.intp:
            code = code.astype(np.intp)  # take converts any other index, slowly
        # codes are in range by construction: mode='clip' skips take's bounds
        # checks (same values, measured ~20% cheaper at 100,000 rows)
        nxt = bits.next_state.take(code, mode="clip")
        if self.stochastic and bits.impure is not None:
            imp = bits.impure.take(code, mode="clip")
            if active is not None:
                imp &= active
            mixed = np.flatnonzero(imp)
            if len(mixed):
                f = node.forest
                who = mixed if rows is None else rows.take(mixed)
                counter = self.ticks.take(who) * np.uint64(DRAWS_PER_TICK)
                counter += np.uint64(node.depth)
                u = uniforms(self.keys.take(who), counter)
                lm = bits.leaf.take(code.take(mixed))
                k = (f.cdf[lm] <= u[:, None]).sum(axis=1)
                nxt[mixed] = f.cls_state[lm, k]
        return nxt

    def _walk(self, node: CompiledNode, f: Forest, st: np.ndarray,
              idx: np.ndarray | None, obs: np.ndarray,
              child_done: np.ndarray | None) -> np.ndarray:
        """Next states of the agents at ``node`` (current states ``st``): one walk
        of the node's forest, each agent from the root of its state's tree."""
        m = len(st)
        at = f.root.take(st)
        if f.depth:
            nr = len(f.reads)
            x = np.empty((m, nr), dtype=np.float64)
            for j, r in enumerate(f.reads):
                if r.source < 0:
                    x[:, j] = child_done
                else:
                    col = obs[:, r.source]
                    if idx is not None:
                        col = col.take(idx)
                    x[:, j] = wrap_angles(col.astype(np.float64)) if r.toroidal \
                        else col
            flat = x.reshape(-1)
            base = self._base(m, nr)
            wf, whi, kids = f.wf, f.whi, f.kids
            for _ in range(f.depth):
                if nr > 1:
                    i = wf.take(at)
                    i += base
                    v = flat.take(i)
                else:  # one column: every test reads it
                    v = flat
                inside = v < whi.take(at)
                if f.use_lo:
                    inside &= v >= f.wlo.take(at)
                at += ~inside
                at = kids.take(at)
        leaves = f.wleaf.take(at)
        nxt = f.leaf_state.take(leaves)
        if self.stochastic and f.any_impure:
            # only impure leaves need a draw (same numbers as drawing for all)
            mixed = np.flatnonzero(f.impure.take(leaves))
            if len(mixed):
                w = mixed if idx is None else idx.take(mixed)
                counter = self.ticks.take(w) * np.uint64(DRAWS_PER_TICK)
                counter += np.uint64(node.depth)
                u = uniforms(self.keys.take(w), counter)
                lm = leaves.take(mixed)
                k = (f.cdf[lm] <= u[:, None]).sum(axis=1)
                nxt[mixed] = f.cls_state[lm, k]
        return nxt

    def _base(self, m: int, width: int) -> np.ndarray:
        """``arange(m) * width``, kept for the sizes met (row starts of a walk)."""
        key = (m, width)
        b = self._bases.get(key)
        if b is None:
            if len(self._bases) > 64:
                self._bases.clear()
            b = self._bases[key] = np.arange(m, dtype=np.int64) * width
        return b

    def _perform(
        self, node: CompiledNode, active: np.ndarray | None, actions: np.ndarray
    ) -> None:
        """The behavior half: atomic actions, done flags; children perform theirs.
        ``actions`` is written as small ints (see :meth:`step`)."""
        st = self.state[node.id]
        a = node.action_small.take(st.astype(np.intp), mode="clip")  # see _next
        if active is None:
            actions[...] = a
        else:
            _blend(actions, a, active)
        if node.done_state >= 0:
            raised = st == node.done_state
            if active is not None:
                raised &= active
            self.done[node.id] |= raised
        for k, child in node.children:
            m = st == k
            if active is not None:
                m &= active
            if m.any():
                self._perform(child, m, actions)

    def _function(
        self,
        node: CompiledNode,
        k: int,
        fn: Function,
        x: np.ndarray,
        child_done: np.ndarray,
    ) -> np.ndarray:
        names = node.hfa.state_names
        fnames = [f.name for f in node.hfa.features]
        if fn.vectorized:
            out = fn.fn({f: x[:, j] for j, f in enumerate(fnames)}, child_done)
            out = list(out)
        else:  # a plain callable: one call per agent (documented slow path)
            out = [
                fn.fn(dict(zip(fnames, row.tolist(), strict=True)), bool(d))
                for row, d in zip(x, child_done, strict=True)
            ]
        lookup = {n: i for i, n in enumerate(names)}
        is_done = node.hfa.states[k].behavior == DONE_BEHAVIOR
        res = np.empty(len(out), dtype=np.int64)
        for name in set(out):
            if name not in lookup or (name == START and not is_done):
                raise ValidationError(
                    f"{node.hfa.name}: the transition function of state {names[k]!r} "
                    f"returned {name!r}; states: {list(names)}"
                    + ("" if name not in lookup else " (only done may go to start)")
                )
        res[:] = [lookup[n] for n in out]
        return res

    def paths(self, i: int) -> list[str]:
        """Current state names of agent ``i`` from the root down (for display)."""
        out = []
        node: CompiledNode | None = self.root
        while node is not None:
            s = int(self.state[node.id][i])
            out.append(node.hfa.states[s].name)
            node = node.child[s]
        return out
