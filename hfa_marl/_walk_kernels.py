"""The compiled tick (numba): every agent's decision over the nodes' bit tables and
its action, one call a tick. Imported by :mod:`hfa_marl.vectorized` the first time
a runtime whose every node has a bit table (:class:`~hfa_marl.vectorized.Bits`)
steps.

The tables of all nodes are packed into two flat arrays (one call's arguments are
type-checked one by one: two tables cost less than twenty), ``itab`` (int64) and
``ftab`` (float64). ``itab`` starts with a preamble (the ``G_*`` fields), then node
``j``'s header at ``PREAMBLE + j * HEADER`` (the ``H_*`` fields); the tables are
slices of ``itab``/``ftab`` at the offsets the headers give
(:func:`hfa_marl.vectorized._walk_plan` builds them).

:func:`tick` does what ``runtime.Node.decide`` then ``perform`` do for every agent,
by blocks of agents and, in a block, node by node (see its docstring): a node's code
(its state's bits, then one bit per test ``lo <= x < hi`` in float64: a float32 or
integer column is converted exactly, so the bits are the float64 tests' of the
reference; a NaN fails every test, as ``lo <= x < hi`` does), a pure leaf's next
state from the table, an impure leaf's from a SplitMix64 draw (:mod:`hfa_marl.rng`,
in uint64 arithmetic: the same bits) against the leaf's cumulative class shares
(``bisect_right`` of a sorted row is the count of its values ``<= u``), entering a
different child HFA resetting that child; then the action down each agent's path, a
done state raising its node's flag. A column is read (converted to float64) for a
block of agents the first time a node some agent of the block is at tests it, and
an angle column is wrapped into [0, 2pi) then, value by value, by :func:`wrap`:
``wrap_angles``' arithmetic (:mod:`hfa_marl.angles`) in float64, division, floor,
product, difference and the same two corrections in the same order, each an exact
IEEE 754 operation in LLVM as in numpy (fastmath off), so the same bits. Only those,
comparisons, conversions to float64 and integer arithmetic are compiled here: the
decisions are bit for bit the reference's (``tests/test_walk_kernels.py``).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from hfa_marl import angles as _angles
from hfa_marl import rng as _rng

#: Constants of other modules these kernels are compiled with, written out in this
#: file: numba bakes globals into the machine code it caches, and its cache is keyed
#: on this file alone. Importing checks that they still are the other modules'.
TWO_PI = 2.0 * math.pi
DRAWS_PER_TICK = 64
if (_angles.TWO_PI, _rng.DRAWS_PER_TICK) != (TWO_PI, DRAWS_PER_TICK):
    raise RuntimeError(
        "hfa_marl/_walk_kernels.py: its copy of TWO_PI or DRAWS_PER_TICK differs from "
        "hfa_marl.angles / hfa_marl.rng; numba's cache sees only this file, so change "
        "both together")

_jit = nb.njit(cache=True, nogil=True)

#: the preamble of ``itab``. A test reads slot 0 (its node's child's done flag)
#: or a slot ``1..``: a world column some test reads, as a number or (its wrap
#: flag 1) as an angle (the same column read both ways is two slots)
G_NCOLS = 0  # number of slots past 0
G_COLS = 1  # itab offset of their columns (>= the observation's width: extra's)
G_WRAP = 2  # itab offset of their wrap flags (1: an angle, wrapped)
G_ORDER = 3  # itab offset of the node ids by depth, the root first
PREAMBLE = 4
#: header fields of node ``j``, at ``itab[PREAMBLE + j * HEADER:]``
H_NTESTS = 0  # number of tests
H_SLOT = 1  # itab offset of each test's slot
H_LOHI = 2  # ftab offset of the tests' (lo, hi) pairs
H_NEXT = 3  # itab offset of next_state[code]
H_IMPURE = 4  # itab offset of impure[code] (-1: no impure leaf)
H_LEAF = 5  # itab offset of leaf[code]
H_CDF = 6  # ftab offset of cdf[leaf, class] (row-major, n_cls a row)
H_CLS = 7  # itab offset of cls_state[leaf, class]
H_NCLS = 8  # classes per leaf row
H_CHILD = 9  # itab offset of child[state] (-1: no child HFA)
H_ACTION = 10  # itab offset of action[state]
H_DONE = 11  # the done state (-1: none)
H_DEPTH = 12  # depth (the draw's counter offset)
H_NSTATES = 13  # number of states
H_NREAD = 14  # number of distinct slots past 0 its tests read
H_READ = 15  # itab offset of those slots
HEADER = 16

#: ``flags`` bits of :func:`tick`
ALL_ROWS = 1
FORCED = 2
STOCHASTIC = 4

_DRAWS = np.uint64(DRAWS_PER_TICK)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_ONE = np.uint64(1)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_SCALE = 2.0**-53


@_jit
def uniform(key, counter):  # pragma: no cover - compiled
    """:func:`hfa_marl.rng.uniform` in uint64 arithmetic (wrapping: the same bits)."""
    z = key + (counter + _ONE) * _GOLDEN
    z = (z ^ (z >> _S30)) * _M1
    z = (z ^ (z >> _S27)) * _M2
    z = z ^ (z >> _S31)
    return np.float64(z >> _S11) * _SCALE


@_jit
def wrap(a):  # pragma: no cover - compiled
    """:func:`hfa_marl.angles.wrap_angles` of one float64, its operations in its
    order: ``a - floor(a / 2pi) * 2pi``, 2pi added below 0 (then 0 if still below),
    0 at 2pi or above; NaN and infinities give NaN. Written as selects, so that a
    loop of it is vector code."""
    q = np.floor(a / TWO_PI)
    q = q * TWO_PI
    out = a - q
    out = out + TWO_PI if out < 0.0 else out
    out = 0.0 if out < 0.0 else out
    return 0.0 if out >= TWO_PI else out


@_jit
def wrap_into(a, out):  # pragma: no cover - compiled
    """``out[:] = wrap(a[:])`` (float64 arrays), as the tick wraps a block of an
    angle column (the tests hold it to ``wrap_angles``)."""
    for i in range(a.shape[0]):
        out[i] = wrap(a[i])


#: agents decided together: a block's per-node arrays stay in the first cache
BLOCK = 512


@_jit
def tick(obs, extra, idx, forced, state, done, ticks, keys, itab, ftab, flags,
         out):  # pragma: no cover - compiled
    """One tick of the agents ``idx`` (``flags & ALL_ROWS``: of every agent, in
    order), their actions into ``out`` (one per entry of ``idx``, or per agent).

    ``obs`` (n, w) and ``extra`` (n, more) are the world's columns (a column
    ``>= w`` reads ``extra``), angles as they are (any range). ``state``/``done``:
    (nodes, n), written in place, and so is ``ticks``. ``forced``
    (``flags & FORCED``): the root's next state per entry of ``idx`` (per agent),
    replacing its transitions. Impure leaves draw if ``flags & STOCHASTIC``, else
    take their plurality class (the table's). An agent listed twice in ``idx``
    ticks once (the last entry's ``forced``), as the numpy path's fancy-index
    writes do. False (and nothing done) when an entry of ``idx`` is not a row.

    Agents go by blocks of ``BLOCK``, and a block node by node, as the numpy
    path goes over all rows (each loop below is over the agents of a block, so
    the compiler makes it vector code): which agents are at each node (the root
    first), then each node's decision, deepest first (a child's before its
    parent reads the child's done flag and may reset it), for a node some agent
    of the block is at: the slots its tests read that no node of the block read
    yet (a column as float64, an angle column then wrapped, :func:`wrap`), the
    code of every agent of the block (its state's bits, then a bit per test),
    the table's next state, a draw for the agents at the node whose leaf is
    impure, the entered children reset, the new state for the agents at the
    node. Then each agent performs down its new path.

    Indices are made unsigned (np.uint64) where they are used: numba then skips
    the wrap-around of negative indices, which keeps loops from being vector
    code; every one is in range by construction."""
    all_rows = (flags & ALL_ROWS) != 0
    has_forced = (flags & FORCED) != 0
    stochastic = (flags & STOCHASTIC) != 0
    n_nodes = state.shape[0]
    n = state.shape[1]
    width = obs.shape[1]
    n_cols = itab[G_NCOLS]
    cols0 = itab[G_COLS]
    wrap0 = itab[G_WRAP]
    order0 = itab[G_ORDER]
    # who performs, and where its forced state is: the last entry of idx
    m = n if all_rows else idx.shape[0]
    fpos = np.empty(0 if all_rows else n, np.int64)
    if not all_rows:
        for p in range(m):
            if idx[p] < -n or idx[p] >= n:
                return False
        fpos[:] = -1
        for p in range(m):
            i = idx[p]
            fpos[np.uint64(i + n if i < 0 else i)] = p
    at = np.zeros((n_nodes, BLOCK), np.bool_)
    code = np.empty(BLOCK, np.int64)
    nxt = np.empty(BLOCK, np.int64)
    # the block's slots (row 0 the done flag, set node by node), each read when
    # a node first needs it (``ready``)
    xb = np.empty((1 + n_cols, BLOCK), np.float64)
    ready = np.zeros(1 + n_cols, np.bool_)
    by_columns = obs.strides[0] < obs.strides[1]
    for b0 in range(0, n, BLOCK):
        ub0 = np.uint64(b0)
        bm = np.uint64(min(BLOCK, n - b0))
        for k in range(1, n_cols + 1):
            ready[k] = False
        # -- who is at which node: the root's agents (those performing that have
        # ticked), then down the states' children
        for i in range(bm):
            at[0, i] = ticks[ub0 + i] > 0 and (all_rows or fpos[ub0 + i] >= 0)
        for q in range(1, n_nodes):
            uj = np.uint64(itab[np.uint64(order0 + q)])
            for i in range(bm):
                at[uj, i] = False
        for q in range(n_nodes):
            j = itab[np.uint64(order0 + q)]
            uj = np.uint64(j)
            h = PREAMBLE + j * HEADER
            child0 = itab[np.uint64(h + H_CHILD)]
            for k in range(itab[np.uint64(h + H_NSTATES)]):
                c = itab[np.uint64(child0 + k)]
                if c >= 0:
                    uc = np.uint64(c)
                    for i in range(bm):
                        at[uc, i] |= at[uj, i] & (state[uj, ub0 + i] == k)
        # -- the decisions, deepest first
        for q in range(n_nodes - 1, -1, -1):
            j = itab[np.uint64(order0 + q)]
            uj = np.uint64(j)
            some = False
            for i in range(bm):
                some |= at[uj, i]
            if not some:
                continue
            h = PREAMBLE + j * HEADER
            child0 = itab[np.uint64(h + H_CHILD)]
            k_states = itab[np.uint64(h + H_NSTATES)]
            if q == 0 and has_forced:
                for i in range(bm):
                    gi = ub0 + i
                    if at[0, i]:
                        nxt[i] = forced[gi] if all_rows \
                            else forced[np.uint64(fpos[gi])]
            else:
                for i in range(bm):
                    code[i] = np.int64(state[uj, ub0 + i])
                    xb[0, i] = 0.0
                for k in range(k_states):
                    c = itab[np.uint64(child0 + k)]
                    if c >= 0:  # the done flag of the child of the agent's state
                        uc = np.uint64(c)
                        for i in range(bm):
                            if (state[uj, ub0 + i] == k) & done[uc, ub0 + i]:
                                xb[0, i] = 1.0
                # -- the slots this node reads first in the block
                read0 = itab[np.uint64(h + H_READ)]
                n_read = itab[np.uint64(h + H_NREAD)]
                missing = False
                for r in range(n_read):
                    missing |= not ready[np.uint64(itab[np.uint64(read0 + r)])]
                if missing:
                    if by_columns:  # a column at a time: vector code
                        for r in range(n_read):
                            sl = itab[np.uint64(read0 + r)]
                            us = np.uint64(sl)
                            if ready[us]:
                                continue
                            col = itab[np.uint64(cols0 + sl - 1)]
                            if col < width:
                                uc = np.uint64(col)
                                for i in range(bm):
                                    xb[us, i] = np.float64(obs[ub0 + i, uc])
                            else:
                                uc = np.uint64(col - width)
                                for i in range(bm):
                                    xb[us, i] = np.float64(extra[ub0 + i, uc])
                    else:  # a row at a time: each row of a rows-first table
                        # read once
                        for i in range(bm):
                            for r in range(n_read):
                                sl = itab[np.uint64(read0 + r)]
                                us = np.uint64(sl)
                                if ready[us]:
                                    continue
                                col = itab[np.uint64(cols0 + sl - 1)]
                                xb[us, i] = np.float64(
                                    obs[ub0 + i, np.uint64(col)]) if col < width \
                                    else np.float64(
                                        extra[ub0 + i, np.uint64(col - width)])
                    for r in range(n_read):
                        sl = itab[np.uint64(read0 + r)]
                        us = np.uint64(sl)
                        if ready[us]:
                            continue
                        if itab[np.uint64(wrap0 + sl - 1)] != 0:
                            for i in range(bm):  # an angle: wrapped in place
                                xb[us, i] = wrap(xb[us, i])
                        ready[us] = True
                slot0 = itab[np.uint64(h + H_SLOT)]
                lh = itab[np.uint64(h + H_LOHI)]
                for t in range(itab[np.uint64(h + H_NTESTS)]):
                    lo = ftab[np.uint64(lh + 2 * t)]
                    hi = ftab[np.uint64(lh + 2 * t + 1)]
                    us = np.uint64(itab[np.uint64(slot0 + t)])
                    for i in range(bm):
                        x = xb[us, i]
                        # bitwise, not short-circuit: no branch on the data
                        code[i] = code[i] + code[i] + np.int64((lo <= x) & (x < hi))
                next0 = itab[np.uint64(h + H_NEXT)]
                for i in range(bm):
                    nxt[i] = itab[np.uint64(next0 + code[i])]
                imp = itab[np.uint64(h + H_IMPURE)]
                if stochastic and imp >= 0:
                    leaf0 = itab[np.uint64(h + H_LEAF)]
                    k_cls = itab[np.uint64(h + H_NCLS)]
                    cdf0 = itab[np.uint64(h + H_CDF)]
                    cls0 = itab[np.uint64(h + H_CLS)]
                    depth = np.uint64(itab[np.uint64(h + H_DEPTH)])
                    for i in range(bm):
                        if at[uj, i] and itab[np.uint64(imp + code[i])] != 0:
                            gi = ub0 + i
                            leaf = itab[np.uint64(leaf0 + code[i])]
                            u = uniform(keys[gi], ticks[gi] * _DRAWS + depth)
                            row = leaf * k_cls
                            kk = 0
                            for c in range(k_cls):  # bisect_right of a sorted row
                                if ftab[np.uint64(cdf0 + row + c)] <= u:
                                    kk += 1
                            if kk > k_cls - 1:
                                kk = k_cls - 1
                            nxt[i] = itab[np.uint64(cls0 + row + kk)]
            for k in range(k_states):  # entering another child HFA resets it
                c = itab[np.uint64(child0 + k)]
                if c >= 0:
                    uc = np.uint64(c)
                    for i in range(bm):
                        gi = ub0 + i
                        if at[uj, i] & (nxt[i] == k) & (nxt[i] != state[uj, gi]):
                            state[uc, gi] = 0
                            done[uc, gi] = False
            for i in range(bm):
                if at[uj, i]:
                    state[uj, ub0 + i] = nxt[i]
        # -- perform: down the path to an atomic state
        for i in range(bm):
            gi = ub0 + i
            if not all_rows and fpos[gi] < 0:
                continue
            j = 0
            while True:
                h = PREAMBLE + j * HEADER
                s = np.int64(state[np.uint64(j), gi])
                c = itab[np.uint64(itab[np.uint64(h + H_CHILD)] + s)]
                if c < 0:
                    break
                j = c
            if s == itab[np.uint64(h + H_DONE)]:
                done[np.uint64(j), gi] = True
            a = itab[np.uint64(itab[np.uint64(h + H_ACTION)] + s)]
            out[gi if all_rows else np.uint64(fpos[gi])] = a
            ticks[gi] += _ONE
    if not all_rows:  # an agent listed twice: its action at every entry
        for p in range(m):
            i = idx[p]
            out[p] = out[np.uint64(fpos[np.uint64(i + n if i < 0 else i)])]
    return True
