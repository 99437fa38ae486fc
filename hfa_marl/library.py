"""The behavior library: a folder of JSON files, one behavior a file, plus a manifest.

Loading is all or nothing: every file is read and checked, references between
behaviors are resolved in dependency order, and any problem raises one
:class:`LibraryError` naming the file and the JSON path.

A folder is saved as a whole, as one transaction. The layout::

    mylib/
      go-to.json            one behavior a file, named after the behavior
      harvest.json
      library.manifest      every behavior, the sha256 of its file, and the
                            sha256 of each child it was built on (its pins)
      .library.lock         writers hold an exclusive flock on it
      .harvest.<hash16>.json  a staged new version (only while a save runs,
                            or after a save was killed)

The manifest (JSON)::

    {"format": "hfa-marl/library-manifest", "version": 1,
     "behaviors": {"go-to":   {"sha256": "…", "children": {}},
                   "harvest": {"sha256": "…", "children": {"go-to": "…"}}}}

:meth:`Library.save`, holding the lock:

1. finishes or cleans up what a killed save left (below), then reads the folder as
   it is now; behaviors the save does not name stay, so a save adds to the folder;
2. refuses (:class:`DependentsError`, naming them) if a behavior that stays was
   built on a behavior the save changes: it would run a child it was never
   trained on;
3. writes each changed behavior to its staged name ``.<name>.<hash16>.json``
   (fsync), never touching ``<name>.json``;
4. publishes the new manifest by one atomic rename (fsync of file and folder):
   this is the commit point;
5. renames each staged file over ``<name>.json``, then removes temporaries.

The loader reads the manifest and, for each behavior, the staged file named by its
hash if it exists, else ``<name>.json``, and checks the sha256 of what it read.
Why every kill point gives the old library or the new one, never a mix:

* killed before step 4: the manifest is the old one and every ``<name>.json`` is
  untouched (staged files are dotfiles the loader only reads when the manifest
  names their hash): the old library;
* killed during step 5: the manifest is the new one; each behavior is either
  already renamed (``<name>.json`` holds the new hash) or still staged (the staged
  file holds it): the new library;
* a folder without a manifest (written by an older hfa-marl, or empty) stays
  exactly as it was until the first manifest appears, so the same holds.

A reader that races a writer sees either a manifest whose hashes all match (a
consistent library, whatever the timing) or a mismatch, which makes it re-read the
manifest and start again; a mismatch that persists with an unchanged manifest is a
file changed outside :meth:`Library.save`, and loading fails naming it (and the
behaviors built on it). Two writers at once are serialized by the flock; the second
applies its save on top of the first's. Folders without a manifest (today's, and
the shipped library until it is rebuilt) still load, without hash or pin checks;
the next save adds the manifest.

Hostile files: only regular files of at most :data:`MAX_FILE_BYTES` bytes are read
(``HFA_MARL_MAX_FILE_BYTES`` or ``load_library(..., max_bytes=)`` to change it), JSON
may nest at most :data:`MAX_JSON_DEPTH` levels, integers have at most
:data:`MAX_INT_DIGITS` digits and decision trees at most :data:`MAX_TREE_DEPTH`
levels; anything else is a :class:`LibraryError` naming the file and the place.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import tempfile
import time
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

from hfa_marl._jsonform import (
    MAX_FILE_BYTES,
    MAX_INT_DIGITS,
    MAX_JSON_DEPTH,
    MAX_TREE_DEPTH,
    loads,
    read_regular,
)
from hfa_marl.errors import LibraryError, ValidationError
from hfa_marl.model import HFA

try:  # POSIX; elsewhere writers are not locked
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = [
    "MANIFEST",
    "MAX_FILE_BYTES",
    "MAX_INT_DIGITS",
    "MAX_JSON_DEPTH",
    "MAX_TREE_DEPTH",
    "DependentsError",
    "Library",
    "LibraryError",
    "default_library_path",
    "dumps",
    "load_library",
]

SUFFIX = ".json"
#: The manifest's file name in a library folder.
MANIFEST = "library.manifest"
MANIFEST_FORMAT = "hfa-marl/library-manifest"
MANIFEST_VERSION = 1
#: The lock file writers flock.
LOCK = ".library.lock"
#: Seconds a save waits for another writer to finish.
LOCK_TIMEOUT = 60.0
_STAGED = re.compile(r"^\.(?P<name>[A-Za-z_][A-Za-z0-9_\-]*)\.(?P<hash>[0-9a-f]{16})"
                     r"\.json$")
_HEX64 = re.compile(r"^[0-9a-f]{64}$")


def default_library_path() -> Path:
    """The shipped behavior library: the folder of the data package
    ``hfa_marl.shipped`` (the repository's ``library/`` in an editable install)."""
    package = "hfa_marl.shipped"
    try:
        folder = resources.files(package)
    except ModuleNotFoundError as err:
        raise LibraryError(
            f"the shipped behavior library (package {package}) is not installed; "
            "reinstall hfa-marl (in a source checkout: pip install -e .)"
        ) from err
    if not isinstance(folder, Path) or not folder.is_dir():
        raise LibraryError(
            f"the shipped behavior library {folder} is not a folder on disk "
            "(hfa-marl must be installed unzipped)"
        )
    if not any(p.suffix == SUFFIX for p in folder.iterdir()):
        raise LibraryError(
            f"{folder}: the shipped behavior library holds no {SUFFIX} files "
            "(is hfa-marl installed with its package data?)"
        )
    return folder


class DependentsError(LibraryError):
    """A save would change behaviors that others in the folder were built on.

    ``dependents`` maps each behavior that would be left running a child it was never
    trained on to the changed behaviors it is built on."""

    def __init__(self, message: str, dependents: Mapping[str, list[str]]):
        super().__init__(message)
        self.dependents = dict(dependents)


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

    def _texts(self) -> dict[str, bytes]:
        self._check_children()
        texts = {}
        for name in self.order():
            try:
                texts[name] = dumps(self._items[name]).encode("utf-8")
            except ValidationError as err:
                raise LibraryError(f"{name}: cannot be saved: {err}") from err
        return texts

    def stale_dependents(self, path: str | Path | None = None) -> dict[str, list[str]]:
        """The behaviors of the folder ``path`` that saving this library there would
        leave built on a changed child: ``{dependent: [changed children]}`` (what
        :meth:`save` refuses). Empty if the folder does not exist."""
        target = Path(path) if path is not None else self.path
        if target is None or not target.is_dir():
            return {}
        texts = self._texts()
        _, current = _snapshot(target, tolerate=set(texts))
        return _stale(current, texts)

    def save(self, path: str | Path | None = None) -> Path:
        """Save every behavior into the folder ``path`` (default: where it was loaded
        from), as one transaction: a kill at any moment, or another writer at the
        same time, leaves the folder loading as the old library or the new one
        (see the module docstring). Behaviors already in the folder that this
        library does not hold stay; a save that would change a child they were
        built on raises :class:`DependentsError` naming them, and changes nothing.

        All files are serialized before any is written, so a behavior that cannot
        be saved leaves the folder untouched.
        """
        target = Path(path) if path is not None else self.path
        if target is None:
            raise LibraryError("this library has no path; pass one to save()")
        texts = self._texts()
        _make_folder(target)
        with _writer_lock(target):
            _recover(target)
            manifest, current = _snapshot(target, tolerate=set(texts))
            stale = _stale(current, texts)
            if stale:
                raise DependentsError(_stale_message(target, stale), stale)
            shas = {n: _sha(b) for n, b in texts.items()}
            merged = {n: r for n, r in current.items() if r is not None}
            sha_of = {n: r.sha for n, r in merged.items()} | shas
            refs = {n: r.refs for n, r in merged.items()}
            refs.update({n: [c.name for c in self._items[n].children()] for n in texts})
            behaviors = {
                n: {"sha256": sha_of[n],
                    "children": {c: sha_of[c] for c in dict.fromkeys(refs[n])
                                 if c in sha_of}}
                for n in sorted(sha_of)
            }
            text = _manifest_text(behaviors)
            changed = [n for n in texts if n not in merged or merged[n].sha != shas[n]
                       or merged[n].path.name != f"{n}{SUFFIX}"]
            if changed or manifest != behaviors:
                staged = {n: target / _staged_name(n, shas[n]) for n in changed}
                try:
                    for n in changed:  # 3: new versions beside the old ones
                        write_atomic(staged[n], texts[n])
                    write_atomic(target / MANIFEST, text)  # 4: the commit point
                except BaseException:  # not committed: the folder is as it was
                    for f in staged.values():
                        with contextlib.suppress(OSError):
                            os.unlink(f)
                    raise
                for n in changed:  # 5: into place
                    os.replace(staged[n], target / f"{n}{SUFFIX}")
                if changed:
                    _fsync_dir(target)
        self.path = target
        return target


@dataclass
class _Raw:
    """One behavior file as read: where from, its bytes' sha256, its JSON, and the
    children it names."""

    path: Path
    sha: str
    data: dict
    refs: list[str] = field(default_factory=list)


class _Mismatch(Exception):
    """A file does not hold what the manifest says: a writer may be racing us."""

    def __init__(self, error: LibraryError):
        super().__init__(str(error))
        self.error = error


def _sha(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _staged_name(name: str, sha: str) -> str:
    return f".{name}.{sha[:16]}{SUFFIX}"


def _manifest_text(behaviors: Mapping[str, dict]) -> str:
    return json.dumps({"format": MANIFEST_FORMAT, "version": MANIFEST_VERSION,
                       "behaviors": behaviors}, indent=1) + "\n"


def _embedded(h: HFA) -> list[HFA]:
    out = []
    for c in h.children():
        out.append(c)
        out.extend(_embedded(c))
    return out


def _stale(current: Mapping[str, _Raw | None], texts: Mapping[str, bytes]
           ) -> dict[str, list[str]]:
    """Behaviors that stay in the folder and are built, directly or through others
    that stay, on a behavior the save changes."""
    changed = {n for n, b in texts.items()
               if current.get(n) is not None and current[n].sha != _sha(b)}  # type: ignore[union-attr]
    if not changed:
        return {}
    kept = {n: r for n, r in current.items() if r is not None and n not in texts}
    out: dict[str, list[str]] = {}

    def under(n: str, seen: set[str]) -> set[str]:
        if n in seen:
            return set()
        seen.add(n)
        found: set[str] = set()
        r = kept.get(n)
        for c in r.refs if r is not None else ():
            if c in changed:
                found.add(c)
            elif c in kept:
                found |= under(c, seen)
        return found

    for n in sorted(kept):
        hit = under(n, set())
        if hit:
            out[n] = sorted(hit)
    return out


def _stale_message(target: Path, stale: Mapping[str, list[str]]) -> str:
    changed = sorted({c for cs in stale.values() for c in cs})
    deps = ", ".join(stale)
    return (
        f"{target}: saving would change {', '.join(map(repr, changed))}, which "
        f"{deps} in that folder were built on (they would run a child they were "
        f"never trained on); retrain {deps} on the new version and save them "
        "together (hfa-marl train ... --with-dependents), or save to another folder"
    )


def dumps(behavior: HFA) -> str:
    """The canonical file text of a behavior (stable: regenerations diff cleanly)."""
    return json.dumps(behavior.to_json(), indent=1, sort_keys=False) + "\n"


def write_atomic(path: Path, text: str | bytes) -> None:
    """Write to a temporary file in the same folder, fsync, then rename over."""
    data = text.encode("utf-8") if isinstance(text, str) else text
    prefix = f"{path.name}." if path.name.startswith(".") else f".{path.name}."
    fd, tmp = tempfile.mkstemp(prefix=prefix, suffix=".tmp", dir=path.parent)
    try:
        os.fchmod(fd, 0o644)  # mkstemp makes 0600; a library is meant to be shared
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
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


def _make_folder(target: Path) -> None:
    if target.exists() and not target.is_dir():
        raise LibraryError(f"{target}: not a folder (a library is a folder)")
    for parent in target.parents:
        if parent.exists():
            if not parent.is_dir():
                raise LibraryError(f"{target}: {parent} is a file, not a folder")
            break
    try:
        target.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise LibraryError(f"{target}: cannot create the folder: {err.strerror}") \
            from None


@contextlib.contextmanager
def _writer_lock(folder: Path, timeout: float | None = None,
                 blocking: bool = True) -> Iterator[bool]:
    """Hold the folder's exclusive writer lock (a flock on ``.library.lock``).
    Non-``blocking``: yields False at once if it cannot be had."""
    if fcntl is None:  # pragma: no cover - Windows
        yield True
        return
    try:
        fd = os.open(folder / LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    except OSError as err:
        if not blocking:
            yield False
            return
        raise LibraryError(
            f"{folder}: cannot be written ({folder / LOCK}: {err.strerror})"
        ) from None
    try:
        wait = LOCK_TIMEOUT if timeout is None else timeout
        deadline = time.monotonic() + wait
        while True:
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if not blocking:
                    yield False
                    return
                if time.monotonic() > deadline:
                    raise LibraryError(
                        f"{folder}: another process has been saving into this library "
                        f"for {wait:.0f} s (it holds the lock {folder / LOCK}); "
                        "try again when it is done"
                    ) from None
                time.sleep(0.005)
        yield True
    finally:
        os.close(fd)  # releases the lock


def _leftovers(names: Iterable[str]) -> list[str]:
    return [n for n in names
            if n.startswith(".") and (n.endswith(".tmp") or _STAGED.match(n))]


def _recover(folder: Path) -> None:
    """With the writer lock held: finish a save killed after its commit (rename the
    staged files the manifest names into place), then remove every temporary and
    staged file (none is needed any more)."""
    touched = False
    try:
        manifest = _read_manifest(folder)[1]
    except LibraryError:
        manifest = None  # a broken manifest is reported by the read that follows
    for name, entry in (manifest or {}).items():
        staged = folder / _staged_name(name, entry["sha256"])
        plain = folder / f"{name}{SUFFIX}"
        if not staged.exists():
            continue
        try:
            good = _sha(staged.read_bytes()) == entry["sha256"]
            done = plain.exists() and _sha(plain.read_bytes()) == entry["sha256"]
        except OSError:
            continue
        if good and not done:
            os.replace(staged, plain)
            touched = True
    for n in _leftovers(os.listdir(folder)):
        with contextlib.suppress(OSError):
            os.unlink(folder / n)
            touched = True
    if touched:
        _fsync_dir(folder)


def _decode(path: Path, raw: bytes) -> str:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise LibraryError(
            f"{path}: not a text file (invalid UTF-8 at byte {err.start})"
        ) from None
    if "\x00" in text:
        raise LibraryError(f"{path}: not a text file (contains NUL bytes)")
    if not text.strip():
        raise LibraryError(f"{path}: empty file")
    return text


def _parse(path: Path, raw: bytes) -> dict:
    data = loads(_decode(path, raw), path, LibraryError)
    if not isinstance(data, dict):
        raise LibraryError(f"{path}: <root>: expected a JSON object")
    return data


def _read_file(path: Path, max_bytes: int | None = None) -> dict:
    return _parse(path, read_regular(path, LibraryError, max_bytes, "behavior file"))


def _refs(path: Path, data: dict) -> list[str]:
    states = data.get("states")
    refs = []
    if isinstance(states, list):
        for i, s in enumerate(states):
            if isinstance(s, dict) and "hfa" in s:
                ref = s["hfa"]
                if not isinstance(ref, str):
                    raise LibraryError(f"{path}: states[{i}].hfa: expected a string")
                refs.append(ref)
    return refs


def _raw(path: Path, raw: bytes, name: str) -> _Raw:
    data = _parse(path, raw)
    got = data.get("name")
    if not isinstance(got, str):
        raise LibraryError(f"{path}: name: missing or not a string")
    if got != name:
        raise LibraryError(
            f"{path}: name: {got!r} does not match the file name {name!r}")
    return _Raw(path, _sha(raw), data, _refs(path, data))


def _read_manifest(folder: Path, max_bytes: int | None = None
                   ) -> tuple[bytes | None, dict[str, dict] | None]:
    """The manifest's bytes and its behaviors (None, None: no manifest)."""
    path = folder / MANIFEST
    if not os.path.lexists(path):
        return None, None
    raw = read_regular(path, LibraryError, max_bytes, "library manifest")
    data = loads(_decode(path, raw), path, LibraryError)
    if not isinstance(data, dict):
        raise LibraryError(f"{path}: <root>: expected a JSON object")
    if data.get("format") != MANIFEST_FORMAT:
        raise LibraryError(f"{path}: format: expected {MANIFEST_FORMAT!r}, got "
                           f"{data.get('format')!r:.60}")
    if data.get("version") != MANIFEST_VERSION:
        raise LibraryError(f"{path}: version: unknown manifest version "
                           f"{data.get('version')!r:.20}; this hfa-marl reads "
                           f"{MANIFEST_VERSION}")
    behaviors = data.get("behaviors")
    if not isinstance(behaviors, dict):
        raise LibraryError(f"{path}: behaviors: expected an object")
    for name, entry in behaviors.items():
        where = f"{path}: behaviors.{name}"
        if not _STAGED.match(f".{name}.{'0' * 16}{SUFFIX}"):
            raise LibraryError(f"{where}: {name!r} is not a valid behavior name")
        if not isinstance(entry, dict) or set(entry) != {"sha256", "children"}:
            raise LibraryError(f"{where}: expected an object with sha256 and children")
        if not isinstance(entry["sha256"], str) or not _HEX64.match(entry["sha256"]):
            raise LibraryError(f"{where}.sha256: expected 64 hex digits")
        children = entry["children"]
        if not isinstance(children, dict) or not all(
                isinstance(v, str) and _HEX64.match(v) for v in children.values()):
            raise LibraryError(
                f"{where}.children: expected an object of child names to sha256s")
    return raw, behaviors


def _read_entries(folder: Path, behaviors: dict[str, dict] | None,
                  tolerate: set[str], max_bytes: int | None) -> dict[str, _Raw | None]:
    names = os.listdir(folder)
    plain = sorted(n for n in names if n.endswith(SUFFIX) and not n.startswith("."))
    out: dict[str, _Raw | None] = {}

    def guarded(name: str, read) -> None:
        try:
            out[name] = read()
        except LibraryError:
            if name not in tolerate:
                raise
            out[name] = None  # being replaced by the save: its old form is moot

    listed = behaviors or {}
    mpath = folder / MANIFEST
    for name, entry in listed.items():
        want = entry["sha256"]

        def read(name: str = name, want: str = want) -> _Raw:
            staged = folder / _staged_name(name, want)
            for path in (staged, folder / f"{name}{SUFFIX}"):
                if path is staged and not os.path.lexists(path):
                    continue
                try:
                    raw = read_regular(path, LibraryError, max_bytes, "behavior file")
                except LibraryError as err:
                    if path is staged:
                        continue
                    if not os.path.lexists(path):
                        raise _Mismatch(LibraryError(
                            f"{path}: missing; the library manifest {mpath} lists "
                            f"{name!r}")) from None
                    raise err from None
                got = _sha(raw)
                if got == want:
                    return _raw(path, raw, name)
                if path is staged:
                    continue
                users = sorted(p for p, e in listed.items() if name in e["children"])
                built = (f"; {', '.join(users)} {'was' if len(users) == 1 else 'were'}"
                         f" built on the {name!r} it records" if users else "")
                raise _Mismatch(LibraryError(
                    f"{path}: does not match the library manifest {mpath} (sha256 "
                    f"{got[:12]}, the manifest records {want[:12]}): it was changed "
                    f"outside Library.save{built}; restore it, or retrain and save "
                    f"together, or delete {MANIFEST} to load the folder unchecked"))
            raise AssertionError("unreachable")  # pragma: no cover

        guarded(name, read)
    for n in plain:  # files no manifest lists: loaded as they are, unpinned
        name = n[: -len(SUFFIX)]
        if name in listed:
            continue
        path = folder / n
        guarded(name, lambda path=path, name=name: _raw(
            path, read_regular(path, LibraryError, max_bytes, "behavior file"), name))
    for parent, entry in listed.items():  # the pins
        for child, pin in entry["children"].items():
            have = listed.get(child, {}).get("sha256")
            if have != pin:
                what = ("is not in the manifest" if have is None else
                        f"is sha256 {have[:12]} in the manifest")
                raise LibraryError(
                    f"{mpath}: behaviors.{parent}.children.{child}: {parent!r} was "
                    f"built on a different {child!r} (sha256 {pin[:12]}) than the "
                    f"library holds ({child!r} {what}); retrain {parent!r} on it, or "
                    f"restore the {child!r} it was built on"
                )
    return out


_ATTEMPTS = 40


def _snapshot(folder: Path, tolerate: set[str] | None = None,
              max_bytes: int | None = None
              ) -> tuple[dict[str, dict] | None, dict[str, _Raw | None]]:
    """The folder's behaviors as one consistent version (the manifest's behaviors
    and every file's bytes): retried while a writer is seen changing it."""
    tolerate = tolerate or set()
    for attempt in range(_ATTEMPTS):
        mbytes, behaviors = _read_manifest(folder, max_bytes)
        try:
            raws = _read_entries(folder, behaviors, tolerate, max_bytes)
        except _Mismatch as m:
            if attempt == _ATTEMPTS - 1:
                raise m.error from None
            again = _read_manifest(folder, max_bytes)[0]
            if again == mbytes and attempt >= 3:
                raise m.error from None
            time.sleep(0.001 * (attempt + 1))
            continue
        except LibraryError:
            # a file caught mid-rename by a manifest-less reader: look again
            if behaviors is None and os.path.lexists(folder / MANIFEST) \
                    and attempt < _ATTEMPTS - 1:
                continue
            raise
        if behaviors is None and os.path.lexists(folder / MANIFEST):
            continue  # a first manifest was published while we read: read it
        return behaviors, raws
    raise LibraryError(f"{folder}: the library kept changing while it was read")


def load_library(path: str | Path | None = None, *, max_bytes: int | None = None
                 ) -> Library:
    """Load every behavior of the folder ``path`` (None: the shipped library).

    With a manifest, exactly the version it records (every file's sha256 and every
    parent's pins are checked); without one, every ``*.json`` file. Files are read
    only if regular and at most ``max_bytes`` long (default
    :data:`MAX_FILE_BYTES` or ``$HFA_MARL_MAX_FILE_BYTES``).
    """
    folder = Path(path) if path is not None else default_library_path()
    if not folder.exists():
        raise LibraryError(f"{folder}: no such library folder")
    if not folder.is_dir():
        raise LibraryError(f"{folder}: not a folder")
    _, found = _snapshot(folder, max_bytes=max_bytes)
    raw = {n: r for n, r in found.items() if r is not None}
    if _leftovers(os.listdir(folder)):  # a killed save's: tidy up if we may
        with contextlib.suppress(OSError, LibraryError), \
                _writer_lock(folder, blocking=False) as mine:
            if mine:
                _recover(folder)

    for r in raw.values():  # references, checked before any construction
        for i, ref in enumerate(r.refs):
            if ref not in raw:
                pos = _ref_index(r.data, i)
                raise LibraryError(
                    f"{r.path}: states[{pos}].hfa: behavior {ref!r} is not in the "
                    f"library; known: {sorted(raw)}"
                )

    built: dict[str, HFA] = {}
    visiting: list[str] = []

    def build(name: str) -> HFA:
        if name in built:
            return built[name]
        if name in visiting:
            cycle = [*visiting[visiting.index(name) :], name]
            raise LibraryError(
                f"{raw[name].path}: recursion cycle: {' -> '.join(cycle)}")
        visiting.append(name)
        for d in raw[name].refs:
            build(d)
        visiting.pop()
        r = raw[name]
        try:
            built[name] = HFA.from_json(r.data, built)
        except ValidationError as err:
            raise LibraryError(f"{r.path}: {err}") from err
        except RecursionError:
            raise LibraryError(f"{r.path}: nested too deeply to be read") from None
        except (KeyError, TypeError, IndexError, AttributeError) as err:  # defensive
            raise LibraryError(f"{r.path}: malformed behavior: {err!r}") from err
        return built[name]

    for name in sorted(raw):
        build(name)
    return Library(built.values(), path=folder)


def _ref_index(data: dict, k: int) -> int:
    """The index in ``states`` of the ``k``-th state that names a child."""
    seen = -1
    for i, s in enumerate(data.get("states") or ()):
        if isinstance(s, dict) and "hfa" in s:
            seen += 1
            if seen == k:
                return i
    return k  # pragma: no cover
