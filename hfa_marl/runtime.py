"""The reference runtime: one agent, the tick of docs/semantics.md, written plainly.

It is the one implementation of the tick in the core: the vectorized runtime is its
fast twin, tested to agree with it step by step, and a training session runs its
:class:`Runner` on the session's HFA (the demonstrator's choice taking the place of the
demonstrated level's transition), so that what was demonstrated is what runs.

The paper's tick: perform one step of the current state's behavior, then apply the
transition function. In MASON an agent reads its features after its own step; in a
world where all agents act at once, that is the next observation. So ``step(row)``
first completes the previous tick's transitions with ``row`` (the world as the last
action left it), children before parents, then performs::

    decide(node, f):                       # the transition half, child first
        if behavior(state) is an HFA: decide(child, f)
        next = T[state](f, done=child's done flag)
        entering a different state whose behavior is an HFA resets that child
        state = next
    perform(node):                         # the behavior half
        start -> idle; done -> raise the done flag, idle; atomic -> b;
        HFA -> the child performs and its action is ours

``start`` and ``done`` cost one tick each; a parent sees a child's done flag in the
same transition phase in which the child leaves ``done``; and a decision takes effect
in the very tick whose features caused it (no one-tick lag, no overshoot).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence

import numpy as np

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
from hfa_marl.rng import DRAWS_PER_TICK, uniform

#: ``hook(node, row, child_done) -> next state index``: a replacement for a node's
#: own transition function (see :meth:`Node.decide`).
TransitionHook = Callable[["Node", Sequence[float], bool], int]


class Node:
    """One HFA instance of one agent: its current state and done flag."""

    def __init__(
        self,
        hfa: HFA,
        binding: Mapping[str, str],
        columns: Sequence[str],
        actions: Sequence[str],
        depth: int = 0,
    ):
        if depth >= DRAWS_PER_TICK:
            raise ValidationError(f"{hfa.name}: hierarchy deeper than {DRAWS_PER_TICK}")
        self.hfa = hfa
        self.binding = dict(binding)
        self.depth = depth
        self.cols = feature_columns(hfa, binding, columns)
        self.actions = state_actions(hfa, actions)
        self.idle = self.actions[0]
        self.children: dict[int, Node] = {
            i: Node(
                s.behavior,
                child_binding(binding, s.bindings),
                columns,
                actions,
                depth + 1,
            )
            for i, s in enumerate(hfa.states)
            if isinstance(s.behavior, HFA)
        }
        self.state = 0
        self.done = False

    def reset(self) -> None:
        """(Re)initialize: start state, done flag cleared."""
        self.state = 0
        self.done = False

    def decide(
        self,
        row: Sequence[float],
        key: int,
        tick: int,
        stochastic: bool,
        transition: TransitionHook | None = None,
    ) -> None:
        """The transition half of a tick, children first: ``row`` is the world as the
        last action left it. ``transition(node, row, child_done) -> state index``
        replaces this node's own transition function (its children keep theirs): a
        training session passes the demonstrator's choice this way."""
        s = self.state
        child = self.children.get(s)
        if child is not None:
            child.decide(row, key, tick, stochastic)
        child_done = child.done if child is not None else False
        if transition is None:
            nxt = self.next_state(row, child_done, key, tick, stochastic)
        else:
            nxt = transition(self, row, child_done)
        self.enter(nxt)

    def enter(self, nxt: int) -> None:
        """Go to state ``nxt``; entering a different state whose behavior is an HFA
        resets that child."""
        if nxt != self.state and nxt in self.children:
            self.children[nxt].reset()
        self.state = nxt

    def selected(self, row: Sequence[float]) -> tuple[float, ...]:
        """This node's selected feature values in ``row``, in order."""
        return tuple(float(row[c]) for c in self.cols)

    def perform(self) -> int:
        """The behavior half: the current state's action (a child HFA performs its
        own); the done state raises the done flag."""
        child = self.children.get(self.state)
        if child is not None:
            return child.perform()
        if self.hfa.states[self.state].behavior == DONE_BEHAVIOR:
            self.done = True
        return self.actions[self.state]

    def next_state(
        self,
        row: Sequence[float],
        child_done: bool,
        key: int,
        tick: int,
        stochastic: bool,
        transition: Transition | None = None,
    ) -> int:
        """The state the transition function (by default the current state's own,
        else ``transition``, one over the same features) goes to from ``row``."""
        t = self.hfa.transitions[self.state] if transition is None else transition
        if isinstance(t, Constant):
            return self.hfa.state_index(t.to)
        x = self.selected(row)
        if isinstance(t, Tree):
            tree = t.tree
            leaf = tree.apply_one([*x, 1.0 if child_done else 0.0])
            if stochastic:
                u = uniform(key, tick * DRAWS_PER_TICK + self.depth)
                cls = tree.draw(leaf, u)
            else:
                cls = int(tree.tree_.plurality[leaf])
            return self.hfa.state_index(str(tree.classes_[cls]))
        if isinstance(t, Function):
            if t.vectorized:  # written for arrays over agents: give it one agent
                cols = {f.name: np.array([v]) for f, v in
                        zip(self.hfa.features, x, strict=True)}
                out = t.fn(cols, np.array([child_done]))
                return self._checked(next(iter(out)))
            feats = {f.name: v for f, v in zip(self.hfa.features, x, strict=True)}
            return self._checked(t.fn(feats, child_done))
        raise ValidationError(f"{self.hfa.name}: unknown transition {t!r}")

    def _checked(self, name: object) -> int:
        names = self.hfa.state_names
        if name not in names:
            raise ValidationError(
                f"{self.hfa.name}: the transition function of state "
                f"{names[self.state]!r} returned {name!r}; states: {list(names)}"
            )
        if name == START and self.hfa.states[self.state].behavior != DONE_BEHAVIOR:
            raise ValidationError(
                f"{self.hfa.name}: the transition function of state "
                f"{names[self.state]!r} returned 'start'; only done may"
            )
        return names.index(name)

    def path(self) -> list[str]:
        """Current state names from this node down to the atomic level."""
        out = [self.hfa.states[self.state].name]
        child = self.children.get(self.state)
        return out + child.path() if child is not None else out


class Runner:
    """Runs one behavior on one agent, one tick at a time.

    ``runner.reset(key)`` starts it over with a random stream key (see
    :mod:`hfa_marl.rng`); ``runner.step(row)`` takes the agent's observation row (all
    world columns) and returns one action index.
    """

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
        self.root = Node(
            behavior, top_binding(behavior, bind), self.columns, self.actions
        )
        self.key = 0
        self.ticks = 0

    def reset(self, key: int | None = None) -> None:
        def walk(n: Node) -> None:
            n.reset()
            for c in n.children.values():
                walk(c)

        walk(self.root)
        self.key = int(key) if key is not None else 0
        self.ticks = 0

    def step(
        self,
        row: Sequence[float] | np.ndarray,
        transition: TransitionHook | None = None,
    ) -> int:
        """One tick: finish the previous tick's transitions with ``row`` (the world
        after the last action), then perform. ``transition`` replaces the root's own
        transition function for this tick (see :meth:`Node.decide`)."""
        if self.ticks:
            self.root.decide(row, self.key, self.ticks, self.stochastic, transition)
        action = self.root.perform()
        self.ticks += 1
        return action

    def path(self) -> list[str]:
        return self.root.path()
