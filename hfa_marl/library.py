"""The behavior library: a folder of JSON files, one behavior a file.

Loading is all or nothing: every file is read and checked, references between
behaviors are resolved in dependency order, and any problem raises one
:class:`LibraryError` naming the file and the JSON path. Saving writes each file to a
temporary name and renames it, so a crash never leaves a half-written behavior.
"""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

from hfa_marl.errors import LibraryError, ValidationError
from hfa_marl.model import HFA

SUFFIX = ".json"


def default_library_path() -> Path:
    """The shipped ``library/`` folder, installed or in a source checkout."""
    here = Path(__file__).resolve().parent
    for candidate in (here / "library", here.parent / "library"):
        if candidate.is_dir():
            return candidate
    raise LibraryError(
        f"the shipped behavior library was not found next to {here} "
        "(is hfa-marl installed with its package data?)"
    )


class Library(Mapping[str, HFA]):
    """Named behaviors (HFAs), with every child of every behavior present too."""

    def __init__(self, behaviors: Iterable[HFA] = (), path: str | Path | None = None):
        self._items: dict[str, HFA] = {}
        self.path = Path(path) if path is not None else None
        for b in behaviors:
            self.add(b)

    # Mapping
    def __getitem__(self, name: str) -> HFA:
        try:
            return self._items[name]
        except KeyError:
            raise KeyError(
                f"behavior {name!r} is not in the library; known: {sorted(self._items)}"
            ) from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)

    def __repr__(self) -> str:
        where = f" at {self.path}" if self.path else ""
        return f"<Library{where}: {sorted(self._items)}>"

    def add(self, behavior: HFA, *, replace: bool = False) -> HFA:
        """Add a behavior and its descendants; a different one under a taken name is
        refused unless ``replace`` (children must always agree)."""
        if not isinstance(behavior, HFA):
            raise TypeError(f"a library holds HFAs, got {type(behavior).__name__}")
        for child in behavior.children():
            self.add(child)
        old = self._items.get(behavior.name)
        if old is not None and old != behavior and not replace:
            raise LibraryError(
                f"the library already holds a different behavior named "
                f"{behavior.name!r}; pass replace=True to overwrite it"
            )
        self._items[behavior.name] = behavior
        return behavior

    def _check_children(self) -> None:
        """Files name their children, so a parent that embeds a different child
        than the library holds under that name would change meaning when loaded."""
        for name, h in self._items.items():
            for c in _embedded(h):
                if self._items.get(c.name) != c:
                    raise LibraryError(
                        f"{name!r} runs a different {c.name!r} than the library "
                        f"holds (was {c.name!r} replaced?); retrain or rebuild "
                        f"{name!r} on the new {c.name!r} and add it again before saving"
                    )

    def order(self) -> list[str]:
        """Names with every child before its parents (the order to train or save)."""
        seen: list[str] = []

        def visit(h: HFA) -> None:
            for c in h.children():
                visit(c)
            if h.name not in seen:
                seen.append(h.name)

        for name in sorted(self._items):
            visit(self._items[name])
        return seen

    def save(self, path: str | Path | None = None) -> Path:
        """Write every behavior to ``path`` (default: where it was loaded from).

        Each file is written atomically; all files are serialized before any is
        written, so a behavior that cannot be saved leaves the folder untouched.
        """
        target = Path(path) if path is not None else self.path
        if target is None:
            raise LibraryError("this library has no path; pass one to save()")
        self._check_children()
        texts = {}
        for name in self.order():
            try:
                texts[name] = dumps(self._items[name])
            except ValidationError as err:
                raise LibraryError(f"{name}: cannot be saved: {err}") from err
        target.mkdir(parents=True, exist_ok=True)
        for name, text in texts.items():
            write_atomic(target / f"{name}{SUFFIX}", text)
        self.path = target
        return target


def _embedded(h: HFA) -> list[HFA]:
    out = []
    for c in h.children():
        out.append(c)
        out.extend(_embedded(c))
    return out


def dumps(behavior: HFA) -> str:
    """The canonical file text of a behavior (stable: regenerations diff cleanly)."""
    return json.dumps(behavior.to_json(), indent=1, sort_keys=False) + "\n"


def write_atomic(path: Path, text: str) -> None:
    """Write to a temporary file in the same folder, fsync, then rename over."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o644)  # mkstemp makes 0600; a library is meant to be shared
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
        _fsync_dir(path.parent)  # make the rename itself durable
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # some platforms cannot open a folder; the file is synced
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _read_file(path: Path) -> dict:
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise LibraryError(f"{path}: cannot be read: {err.strerror}") from err
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise LibraryError(
            f"{path}: not a text file (invalid UTF-8 at byte {err.start})"
        ) from err
    if "\x00" in text:
        raise LibraryError(f"{path}: not a text file (contains NUL bytes)")
    if not text.strip():
        raise LibraryError(f"{path}: empty file")
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise LibraryError(
            f"{path}: invalid JSON at line {err.lineno} column {err.colno}: {err.msg}"
        ) from err
    if not isinstance(data, dict):
        raise LibraryError(f"{path}: <root>: expected a JSON object")
    return data


def load_library(path: str | Path | None = None) -> Library:
    """Load every ``*.json`` behavior in ``path`` (None: the shipped library)."""
    folder = Path(path) if path is not None else default_library_path()
    if not folder.exists():
        raise LibraryError(f"{folder}: no such library folder")
    if not folder.is_dir():
        raise LibraryError(f"{folder}: not a folder")
    files = sorted(
        p for p in folder.iterdir() if p.suffix == SUFFIX and not p.name.startswith(".")
    )
    raw: dict[str, tuple[Path, dict]] = {}
    for p in files:
        data = _read_file(p)
        name = data.get("name")
        if not isinstance(name, str):
            raise LibraryError(f"{p}: name: missing or not a string")
        if name != p.stem:
            raise LibraryError(
                f"{p}: name: {name!r} does not match the file name {p.stem!r}"
            )
        raw[name] = (p, data)

    # references, checked before any construction so the message can name the file
    deps: dict[str, list[str]] = {}
    for name, (p, data) in raw.items():
        states = data.get("states")
        refs = []
        if isinstance(states, list):
            for i, s in enumerate(states):
                if isinstance(s, dict) and "hfa" in s:
                    ref = s["hfa"]
                    if not isinstance(ref, str):
                        raise LibraryError(f"{p}: states[{i}].hfa: expected a string")
                    if ref not in raw:
                        raise LibraryError(
                            f"{p}: states[{i}].hfa: behavior {ref!r} is not in the "
                            f"library; known: {sorted(raw)}"
                        )
                    refs.append(ref)
        deps[name] = refs

    built: dict[str, HFA] = {}
    visiting: list[str] = []

    def build(name: str) -> HFA:
        if name in built:
            return built[name]
        if name in visiting:
            cycle = [*visiting[visiting.index(name) :], name]
            raise LibraryError(f"{raw[name][0]}: recursion cycle: {' -> '.join(cycle)}")
        visiting.append(name)
        for d in deps[name]:
            build(d)
        visiting.pop()
        p, data = raw[name]
        try:
            built[name] = HFA.from_json(data, built)
        except ValidationError as err:
            raise LibraryError(f"{p}: {err}") from err
        except (KeyError, TypeError, IndexError, AttributeError) as err:  # defensive
            raise LibraryError(f"{p}: malformed behavior: {err!r}") from err
        return built[name]

    for name in sorted(raw):
        build(name)
    return Library(built.values(), path=folder)
