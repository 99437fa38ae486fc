"""The project's error types: one base, each also a builtin so existing ``except``
clauses keep working (scikit-learn's pattern)."""

from __future__ import annotations


class HFAError(Exception):
    """Base of every error hfa-marl raises on purpose."""


class ValidationError(HFAError, ValueError):
    """A definition (HFA, state, feature, binding) breaks the model's rules."""


class LibraryError(HFAError, ValueError):
    """A behavior library file or folder cannot be loaded or saved.

    The message names the file and the JSON path of the bad field.
    """


class NotFittedError(HFAError, ValueError, AttributeError):
    """A model was asked to predict before ``fit``."""


class GroundingError(HFAError, LookupError):
    """A feature or parameter of a behavior cannot be grounded against a world."""
