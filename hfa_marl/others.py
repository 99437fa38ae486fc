"""The other agents of a demonstrated episode: a homogeneous group trained with the
group in the loop (the paper's "training an agent with respect to other agents not
under his control, but moving them similarly").

A behavior that reacts to other agents (keep apart, keep together, give way) cannot
be learned by an agent that never met a moving neighbour while it was taught. So
while one agent is demonstrated, every other agent of the world runs one of:

- ``"mirror"``: each is put in the state the demonstrated agent is in, at the top
  level, every tick, and performs it from its own observation (its children run
  their own learned transitions, per agent): "moving them similarly";
- ``"learned"``: the HFA of the session's latest ``train()`` (or ``autonomous()``),
  each agent with its own runtime state and random stream, picking up a retrained
  HFA at once; until the first training they mirror;
- a behavior (an HFA or a library name, with bindings): they run that.

They all run through one :class:`~hfa_marl.vectorized.VectorRuntime`, so a group of
1,000 costs about what a :class:`~hfa_marl.groups.Group` costs. Examples are
recorded from the demonstrated agent only (paper semantics).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hfa_marl.errors import GroundingError, ValidationError
from hfa_marl.model import HFA
from hfa_marl.vectorized import VectorRuntime

__all__ = ["MODES", "Others", "OthersSpec"]

MIRROR, LEARNED = "mirror", "learned"
MODES = (MIRROR, LEARNED)


@dataclass(frozen=True)
class OthersSpec:
    """What the other agents do: a mode, or a behavior with its bindings."""

    mode: str  # "mirror", "learned" or "behavior"
    behavior: HFA | str | None = None
    bindings: Mapping[str, str] = field(default_factory=dict)

    @classmethod
    def parse(cls, others: Any) -> OthersSpec | None:
        """None, a mode name, an HFA or library name, or ``(behavior, bindings)``."""
        if others is None or isinstance(others, OthersSpec):
            return others
        if isinstance(others, str) and others in MODES:
            return cls(others)
        if isinstance(others, tuple) and len(others) == 2 and \
                isinstance(others[1], Mapping):
            b, bindings = others
        else:
            b, bindings = others, {}
        if not isinstance(b, HFA | str):
            raise ValidationError(
                f"others must be None, {MIRROR!r}, {LEARNED!r}, a behavior (an HFA or "
                f"a library name) or (behavior, bindings); got {others!r:.60}")
        return cls("behavior", b, dict(bindings))

    @property
    def label(self) -> str:
        if self.mode != "behavior":
            return self.mode
        name = self.behavior.name if isinstance(self.behavior, HFA) else self.behavior
        return str(name)

    def to_json(self) -> Any:
        if self.mode != "behavior":
            return self.mode
        return {"behavior": self.label, "bindings": dict(self.bindings)}

    @classmethod
    def from_json(cls, data: Any) -> OthersSpec | None:
        if data is None or isinstance(data, str):
            return cls.parse(data)
        return cls("behavior", str(data["behavior"]), dict(data.get("bindings", {})))


class Others:
    """The runtime of every agent but ``agent`` of an episode.

    ``session_hfa`` is the HFA the session runs (all its states; children as in the
    library), ``rows`` the other agents' rows in the world's arrays.
    """

    def __init__(self, spec: OthersSpec, session_hfa: HFA, world: object,
                 bind: Mapping[str, str], rows: np.ndarray, keys: np.ndarray,
                 library: Mapping[str, HFA] | None, latest: HFA | None) -> None:
        self.spec = spec
        self.rows = np.asarray(rows, dtype=np.intp)
        if spec.mode == "behavior":
            b = spec.behavior
            if isinstance(b, str):
                if library is None or b not in library:
                    raise GroundingError(
                        f"others: behavior {b!r} is not in the library"
                        + ("" if library is None else f"; known: {sorted(library)}"))
                b = library[b]
            assert isinstance(b, HFA)
            self.runtime = VectorRuntime(b, world, bind=spec.bindings)
        else:
            self.runtime = VectorRuntime(session_hfa, world, bind=bind)
        self.runtime.reset(keys)
        self.learning = False
        if latest is not None:
            self.retrained(latest)

    def retrained(self, hfa: HFA) -> None:
        """The session trained ``hfa``: in "learned" mode the others run it now."""
        if self.spec.mode == LEARNED:
            self.runtime.retarget(hfa)
            self.learning = True

    def act(self, obs: np.ndarray, top_state: int) -> np.ndarray:
        """One tick of the others on the world's observation array (all rows);
        ``top_state``: the state the demonstrated agent is in after its transition."""
        rows = obs[self.rows]
        if self.spec.mode == "behavior" or self.learning:
            return self.runtime.step(rows)
        return self.runtime.step(rows, root_next=top_state)
