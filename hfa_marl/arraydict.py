"""Dicts that remember the batched array they were made from (zero-copy dicts).

A PettingZoo env hands out ``{agent: row}`` dicts and takes ``{agent: action}`` dicts;
behind both the batched core works on whole arrays. :class:`ArrayDict` is a plain
``dict`` (same contents, same behaviour for its users: ``isinstance(d, dict)``, equal
to the plain dict, pickles and copies *as* a plain dict) that also carries the array
it was made from (``array``), aligned with its keys in order, and who made it
(``source``). A consumer that recognises ``source`` takes ``array`` directly instead of
unpacking the dict row by row; any change to the dict drops the array (``array``
becomes None), so a mutated dict is always read through its values.

The foraging env returns its observations this way (the values are rows, i.e. views,
of ``array``), and :meth:`hfa_marl.Group.act` returns its actions this way; each
side takes the other's array when it sees its own source.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import numpy as np

__all__ = ["ArrayDict", "array_of"]


def _dropping(name: str) -> Any:
    base = getattr(dict, name)

    def method(self: ArrayDict, *args: Any, **kwargs: Any) -> Any:
        self.array = None
        self.source = None
        return base(self, *args, **kwargs)

    method.__name__ = name
    method.__doc__ = base.__doc__
    return method


class ArrayDict(dict):
    """A dict that also carries ``array`` (row ``i`` belongs to its ``i``-th key) and
    ``source`` (the object that made it), both dropped on any mutation."""

    __slots__ = ("array", "source")

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.array: np.ndarray | None = None
        self.source: object = None

    @classmethod
    def of(cls, keys: Iterable[Any], values: Iterable[Any], array: np.ndarray,
           source: object) -> ArrayDict:
        """``dict(zip(keys, values))`` carrying ``array`` and ``source``."""
        d = cls(zip(keys, values, strict=True))
        d.array = array
        d.source = source
        return d

    __setitem__ = _dropping("__setitem__")
    __delitem__ = _dropping("__delitem__")
    __ior__ = _dropping("__ior__")
    pop = _dropping("pop")
    popitem = _dropping("popitem")
    clear = _dropping("clear")
    update = _dropping("update")
    setdefault = _dropping("setdefault")

    def __reduce__(self) -> tuple:
        # pickle, copy and deepcopy give a plain dict: the array stays here
        return dict, (dict(self),)

    def copy(self) -> dict:  # as dict.copy: a plain dict
        return dict(self)


def array_of(d: object, source: object) -> np.ndarray | None:
    """``d.array`` when ``d`` is an unmutated :class:`ArrayDict` made by ``source``,
    else None."""
    if type(d) is ArrayDict and d.source is source:
        return d.array
    return None
