"""The vectorized runtime: one shared HFA advanced for many agents with numpy.

The hierarchy is compiled once: every distinct (HFA, bindings, depth) becomes a
:class:`CompiledNode` with its feature column indices, per-state action codes and
transition functions (trees as the learner's flat arrays). Runtime state is two arrays
per node, over all agents: the current state and the done flag. A tick walks the
hierarchy twice (the transitions of the previous tick, children first, then the
behaviors); at each node the agents are grouped by current state, and each group is
handled by one numpy operation, never one Python call per agent. The semantics are
exactly those of :mod:`hfa_marl.runtime`, and so are the
random draws (:mod:`hfa_marl.rng`), so both give the same actions tick for tick.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hfa_marl._c45 import wrap_angles
from hfa_marl.errors import GroundingError, ValidationError
from hfa_marl.grounding import (
    child_binding,
    feature_columns,
    schema_of,
    state_actions,
    top_binding,
)
from hfa_marl.model import DONE_BEHAVIOR, HFA, START, Constant, Function, Tree
from hfa_marl.rng import DRAWS_PER_TICK, uniforms

_IDLE, _DONE, _ATOMIC, _HFA = 0, 1, 2, 3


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
    # per state: ("const", to) | ("tree", tree, class->state, pure leaves) | ("fn", f)
    trans: list[tuple] = field(default_factory=list)
    # array forms, filled once the states are known
    const_next: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    action_table: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    done_state: int = -1
    has_children: bool = False

    def finish(self) -> None:
        k = len(self.kind)
        self.const_next = np.array(
            [t[1] if t[0] == "const" else i for i, t in enumerate(self.trans)],
            dtype=np.int64,
        )
        self.action_table = np.array(self.action, dtype=np.int64)
        self.done_state = next((i for i in range(k) if self.kind[i] == _DONE), -1)
        self.has_children = any(c is not None for c in self.child)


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
        names = hfa.state_names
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
            t = hfa.transitions[i]
            if isinstance(t, Constant):
                node.trans.append(("const", names.index(t.to)))
            elif isinstance(t, Tree):
                cls_state = np.array(
                    [names.index(str(c)) for c in t.tree.classes_], dtype=np.int64
                )
                pure = t.tree.leaf_proba_.max(axis=1) >= 1.0
                # which columns to gather each tick: only those some split reads
                n_sel = len(hfa.features)
                reads = tuple(
                    (j, -1 if j == n_sel else int(node.cols[j]),
                     t.tree.kinds_[j] == "toroidal")
                    for j in t.tree.used_features_
                )
                node.trans.append(("tree", t.tree, cls_state, pure, reads))
            elif isinstance(t, Function):
                node.trans.append(("fn", t))
            else:
                raise ValidationError(f"{hfa.name}: unknown transition {t!r}")
        node.finish()
        return node

    build(behavior, dict(bind or {}), 0)
    return nodes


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
        self.n = 0
        self.reset(np.zeros(0, dtype=np.uint64))

    def reset(self, keys: np.ndarray) -> None:
        """Start every agent over; ``keys`` are their random stream keys."""
        self.keys = np.asarray(keys, dtype=np.uint64).copy()
        self.n = len(self.keys)
        self.state = [np.zeros(self.n, dtype=np.int64) for _ in self.nodes]
        self.done = [np.zeros(self.n, dtype=bool) for _ in self.nodes]
        self.ticks = np.zeros(self.n, dtype=np.uint64)
        self._all = np.arange(self.n)

    def step(self, obs: np.ndarray, idx: np.ndarray | None = None) -> np.ndarray:
        """One tick for the agents ``idx`` (default: all); ``obs`` has one row per
        agent of the runtime (all world columns). Returns their action indices."""
        obs = np.asarray(obs)
        if obs.ndim != 2 or obs.shape[0] != self.n or obs.shape[1] != len(self.columns):
            raise ValueError(
                f"observations must have shape ({self.n}, {len(self.columns)}), "
                f"got {obs.shape}"
            )
        idx = self._all if idx is None else np.asarray(idx, dtype=np.intp)
        started = self.ticks[idx] > 0
        deciding = idx if started.all() else idx[started]
        if len(deciding):
            self._decide(self.root, deciding, obs)
        actions = np.empty(self.n, dtype=np.int64)
        self._perform(self.root, idx, actions)
        self.ticks[idx] += np.uint64(1)
        return actions[idx]

    # -- one node ----------------------------------------------------------------

    @staticmethod
    def _positions(st: np.ndarray, n_states: int) -> dict[int, np.ndarray]:
        """Positions (into ``st``) of the agents in each state that has any."""
        if n_states == 1:
            return {0: np.arange(len(st))}
        counts = np.bincount(st, minlength=n_states)
        present = np.flatnonzero(counts)
        if len(present) == 1:
            return {int(present[0]): np.arange(len(st))}
        return {int(k): np.flatnonzero(st == k) for k in present}

    def _decide(self, node: CompiledNode, idx: np.ndarray, obs: np.ndarray) -> None:
        """The transition half of a tick for agents ``idx``, children first."""
        state = self.state[node.id]
        st = state[idx]
        groups = self._positions(st, len(node.kind))
        nxt = node.const_next[st]  # constants (and "stay") in one gather
        for k, pos in groups.items():
            t = node.trans[k]
            child = node.child[k]
            if child is None and t[0] == "const":
                continue
            who = idx[pos]
            child_done = None
            if child is not None:
                self._decide(child, who, obs)
                child_done = self.done[child.id][who]
            if t[0] == "tree":
                nxt[pos] = self._tree_next(node, t, who, child_done, obs)
            elif t[0] == "fn":
                flags = (
                    np.zeros(len(who), dtype=bool) if child_done is None else child_done
                )
                nxt[pos] = self._function(node, k, t[1], obs[who][:, node.cols], flags)
        # entering a different HFA state resets that child, in bulk
        if node.has_children:
            entered = nxt != st
            if entered.any():
                for k in np.unique(nxt[entered]).tolist():
                    child = node.child[k]
                    if child is not None:
                        who = idx[entered & (nxt == k)]
                        self.state[child.id][who] = 0
                        self.done[child.id][who] = False
        state[idx] = nxt

    def _tree_next(
        self,
        node: CompiledNode,
        t: tuple,
        who: np.ndarray,
        child_done: np.ndarray | None,
        obs: np.ndarray,
    ) -> np.ndarray:
        _, tree, cls_state, pure, reads = t
        # rows as the tree's fast path wants them; columns no split reads stay unset
        x = np.empty((len(who), len(node.cols) + 1), dtype=np.float64)
        for j, c, toroidal in reads:
            if c < 0:
                x[:, j] = False if child_done is None else child_done
            elif toroidal:
                x[:, j] = wrap_angles(obs[:, c].take(who).astype(np.float64))
            else:
                x[:, j] = obs[:, c].take(who)
        leaves = tree.apply_prepared(x)
        cls = tree.leaf_plurality_.take(leaves)
        if self.stochastic:
            # only impure leaves need a draw (same numbers as drawing for all)
            mixed = np.flatnonzero(~pure.take(leaves))
            if len(mixed):
                w = who[mixed]
                counter = self.ticks[w] * np.uint64(DRAWS_PER_TICK) + np.uint64(
                    node.depth
                )
                cls[mixed] = tree.draw_many(
                    leaves[mixed], uniforms(self.keys[w], counter)
                )
        return cls_state.take(cls)

    def _perform(
        self, node: CompiledNode, idx: np.ndarray, actions: np.ndarray
    ) -> None:
        """The behavior half: atomic actions, done flags; children perform theirs."""
        st = self.state[node.id][idx]
        actions[idx] = node.action_table.take(st)
        if node.done_state >= 0:
            raised = idx[st == node.done_state]
            if len(raised):
                self.done[node.id][raised] = True
        if node.has_children:
            for k, pos in self._positions(st, len(node.kind)).items():
                child = node.child[k]
                if child is not None:
                    self._perform(child, idx[pos], actions)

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
