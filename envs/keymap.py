"""The interactive trainer's key map: which key chooses which state, what the control
keys do, and the names backends give keys.

State keys are given per session (:func:`state_keys`): ``1`` .. ``9``, ``0``, then
letters that no control key uses. :func:`canonical` turns a key as a backend names
it into the key map's name (``" "`` is ``space``); :func:`key_map_text` is the key
map as the trainer's window lists it.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

from hfa_marl.errors import HFAError
from hfa_marl.model import START, State

__all__ = [
    "ALIASES",
    "CONTROL_KEYS",
    "MOUSE",
    "canonical",
    "key_map_text",
    "state_keys",
]

#: Control keys and what they do (the state keys are added per session).
CONTROL_KEYS: Mapping[str, str] = {
    "space": "pause / resume",
    "n": "one tick (paused)",
    "e": "end episode, re-place agent",
    "t": "train, run autonomously",
    "d": "back to demonstrating",
    "u": "undo last unlearning",
    "o": "others: none / mirror / learned",
    "s": "save to the library",
    "+": "faster",
    "-": "slower",
    "q": "quit",
}
#: Mouse buttons in the world and what they do.
MOUSE: Mapping[str, str] = {
    "click an agent": "demonstrate it",
    "click empty / shift+click": "place agent",
    "right click": "face",
}
#: Other names of control keys (as backends or people name them).
ALIASES: Mapping[str, str] = {" ": "space", "=": "+", "pause": "space"}
# state keys after the digits: letters that are not control keys
_LETTERS = "abcfghijklmprvwxyz"


def state_keys(states: Sequence[str]) -> dict[str, str]:
    """Key -> state for the choosable states (start excluded): 1..9, 0, then letters
    that no control key uses."""
    choosable = [s for s in states if s != START]
    pool = [*"123456789", "0", *_LETTERS]
    if len(choosable) > len(pool):
        raise HFAError(f"{len(choosable)} states are more than the trainer has keys")
    return dict(zip(pool, choosable, strict=False))


def canonical(key: str, keys: Mapping[str, str]) -> str:
    """The key map's name of ``key``: aliases resolved, and a key that is neither a
    state key (of ``keys``) nor a control key lower-cased (caps lock, shift)."""
    key = ALIASES.get(key, key)
    if key not in keys and key not in CONTROL_KEYS:
        key = key.lower()
    return key


def key_map_text(keys: Mapping[str, str], states: Sequence[State], current: str) -> str:
    """The key map as the window lists it: each state key with its state (and its
    bindings; ``>`` marks the current state), the control keys, the mouse."""
    lines = ["keys"]
    by_name = {st.name: st for st in states}
    for key, name in keys.items():
        st = by_name[name]
        label = name
        if st.bindings:
            label += f"({', '.join(f'{k}={v}' for k, v in st.bindings.items())})"
        mark = ">" if name == current else " "
        lines.append(f"{mark} {key:<5} {label}")
    lines.append("")
    lines.extend(f"  {k:<5} {what}" for k, what in CONTROL_KEYS.items())
    lines.extend(f"  {b}: {what}" for b, what in MOUSE.items())
    return "\n".join(lines)
