"""Features, their kinds, and target slots.

A feature is a named sensor of one kind. It may take target slots, written
``distance-to(A)``: ``A`` is either a parameter (bound by a parent HFA) or a ground
target named by the world (``station``, ``nearest-food``). Grounding a feature under a
binding gives the name of a world column, e.g. ``distance-to(station)``.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from dataclasses import dataclass
from enum import Enum

from hfa_marl.errors import ValidationError


class FeatureKind(str, Enum):  # noqa: UP042 - str mixin: kinds compare to strings
    """How a learner may split on a feature."""

    CATEGORICAL = "categorical"  # finite unordered values; booleans are categorical
    CONTINUOUS = "continuous"  # real numbers, split by thresholds
    TOROIDAL = "toroidal"  # angles in [-pi, pi), split by arcs ("pie slices")

    @classmethod
    def parse(cls, value: object, where: str = "kind") -> FeatureKind:
        if isinstance(value, FeatureKind):
            return value
        try:
            return cls(value)
        except ValueError:
            choices = [k.value for k in cls]
            raise ValidationError(
                f"{where}: unknown feature kind {value!r}; known: {choices}"
            ) from None


KINDS = tuple(k.value for k in FeatureKind)

#: The special feature every transition function sees: true when the current state's
#: behavior is an HFA that has raised its done flag.
DONE = "done"

_NAME = r"[A-Za-z_][A-Za-z0-9_\-]*"
_FEATURE_RE = re.compile(rf"^({_NAME})(?:\(\s*({_NAME}(?:\s*,\s*{_NAME})*)\s*\))?$")


def parse_feature(text: str) -> tuple[str, tuple[str, ...]]:
    """Split ``'distance-to(A)'`` into ``('distance-to', ('A',))``."""
    if not isinstance(text, str):
        raise ValidationError(f"feature name must be a string, got {text!r}")
    m = _FEATURE_RE.match(text.strip())
    if not m:
        raise ValidationError(
            f"bad feature name {text!r}: expected 'name' or 'name(T1, T2, ...)'"
        )
    args = tuple(a.strip() for a in m.group(2).split(",")) if m.group(2) else ()
    return m.group(1), args


def format_feature(name: str, args: tuple[str, ...]) -> str:
    return f"{name}({', '.join(args)})" if args else name


def is_valid_name(text: object) -> bool:
    """A state, behavior, parameter or target name."""
    return isinstance(text, str) and re.fullmatch(_NAME, text) is not None


@dataclass(frozen=True)
class Feature:
    """A selected feature of an HFA: its (possibly parameterized) name and kind."""

    name: str
    kind: FeatureKind

    def __post_init__(self) -> None:
        parse_feature(self.name)
        object.__setattr__(self, "kind", FeatureKind.parse(self.kind, self.name))

    @property
    def base(self) -> str:
        return parse_feature(self.name)[0]

    @property
    def targets(self) -> tuple[str, ...]:
        return parse_feature(self.name)[1]

    def ground(self, binding: Mapping[str, str]) -> str:
        """The world column this feature reads under ``binding`` (param -> ground)."""
        base, args = parse_feature(self.name)
        return format_feature(base, tuple(binding.get(a, a) for a in args))

    def to_json(self) -> dict:
        return {"name": self.name, "kind": self.kind.value}
