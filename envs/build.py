"""Building the shipped behavior library: every behavior trained from its scripted
demonstrator, deterministically from one seed.

``hfa-marl library build --out DIR`` builds into a folder of your own;
``hfa-marl library build --shipped`` regenerates the shipped library in place (a test
rebuilds it and compares the files byte for byte). Nothing here writes anywhere it
is not told to.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from hfa_marl.envs.coach import NAME as TEAM_CONTROLLER
from hfa_marl.envs.coach import train_team_controller
from hfa_marl.envs.lessons import (
    train_forage_hierarchy,
    train_group,
    train_navigation,
)
from hfa_marl.envs.search import train_search
from hfa_marl.library import Library

__all__ = ["build_library", "train_library"]


def train_library(
    seed: int = 0, *, progress: Callable[[str], None] | None = None
) -> Library:
    """Train every shipped behavior, in order: the forage hierarchy (go-to, harvest,
    deposit, forage), the team controller ``forage-team`` on it, the navigation
    behaviors, the search behaviors, then the group behaviors. ``progress(name)``
    is called as each behavior starts."""
    say = progress or (lambda _msg: None)
    lib = train_forage_hierarchy(seed, progress=progress)
    say(TEAM_CONTROLLER)
    lib.add(train_team_controller(lib, seed))
    for b in train_navigation(seed, progress=progress).values():
        lib.add(b)
    # the search behaviors (limited sight) and the recruiting team controller
    for b in train_search(lib, seed, progress=progress).values():
        lib.add(b)
    # the group behaviors, trained with the group in the loop (disperse, aggregate,
    # go-to-crowd and the crowd forager on it)
    for b in train_group(lib, seed, progress=progress).values():
        lib.add(b)
    return lib


def build_library(
    seed: int,
    out: str | Path,
    *,
    progress: Callable[[str], None] | None = None,
) -> Library:
    """Train every shipped behavior (:func:`train_library`) and save the library into
    the folder ``out``. To regenerate the shipped library, pass
    :func:`hfa_marl.library.default_library_path` explicitly."""
    lib = train_library(seed, progress=progress)
    lib.save(Path(out))
    return lib
