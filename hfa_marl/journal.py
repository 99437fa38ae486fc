"""The demonstration log: an append-only JSON-lines journal.

A session writes every record (its header, each episode, example, removal,
correction) as one line, with one ``write`` call and an ``fsync``, the moment it
happens: a session killed at any point loses at most the line being written, and a
torn last line is cut off when the log is read again, so appending can go on.
Reading checks the header (the first line) and every line's JSON; every problem is a
:class:`~hfa_marl.errors.ValidationError` naming the file and the line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from hfa_marl.errors import ValidationError

try:  # POSIX; elsewhere a log is not locked
    import fcntl
except ImportError:  # pragma: no cover - Windows
    fcntl = None  # type: ignore[assignment]

__all__ = ["LOG_VERSION", "Journal"]

LOG_VERSION = 1
#: The longest log :meth:`Journal.read` reads (1 GiB: millions of examples); only
#: regular files are read (a FIFO or a device is an error, not a hang).
MAX_LOG_BYTES = 1 << 30


class Journal:
    """The log file at ``path`` (created on the first :meth:`append`).

    One writer at a time: when the journal opens the file for appending it takes
    an exclusive non-blocking ``flock``, held until :meth:`close`. A second
    journal appending to the same file, in this process or another, raises
    :class:`~hfa_marl.errors.ValidationError` naming the file instead of
    interleaving records (two sessions would hand out the same example ids); so
    does one whose file grew after it read it (another session wrote to it in
    between: resume again to see those records).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._fd: int | None = None
        #: the file's size when this journal last read it (None: not read)
        self._seen: int | None = None

    def _open(self) -> int:
        """The file, opened for appending and locked (once)."""
        if self._fd is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            try:
                fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT
                             | getattr(os, "O_CLOEXEC", 0), 0o644)
            except OSError as err:
                raise ValidationError(
                    f"{self.path}: cannot open the log: {err.strerror}") from None
            if not _lock(fd):
                os.close(fd)
                raise ValidationError(
                    f"{self.path}: the log is in use by another training session "
                    "(in this process or another); close() that session first: two "
                    "writers would interleave their records and repeat example ids"
                )
            size = os.fstat(fd).st_size
            if self._seen is not None and size != self._seen:
                os.close(fd)
                raise ValidationError(
                    f"{self.path}: the log changed since this session read it "
                    f"({self._seen} bytes then, {size} now: another session wrote "
                    "to it); resume it again to carry on from all of its records"
                )
            self._fd = fd
        return self._fd

    def __repr__(self) -> str:
        return f"<Journal {self.path}>"

    def has_records(self) -> bool:
        """Whether the file exists and holds anything (a session to carry on)."""
        try:
            size = self.path.stat().st_size
        except FileNotFoundError:
            size = 0
        if self._fd is None:
            self._seen = size
        return size > 0

    def append(self, record: dict[str, Any]) -> None:
        """Write one record as one line, durably."""
        line = (json.dumps(record, separators=(",", ":")) + "\n").encode()
        fd = self._open()
        os.write(fd, line)  # one write per record: a kill leaves whole lines
        os.fsync(fd)

    def close(self) -> None:
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None

    def __del__(self) -> None:
        try:
            self.close()
        except OSError:  # pragma: no cover - interpreter shutdown
            pass

    def read(self) -> list[dict[str, Any]]:
        """Every record, header first. A torn last line (a kill mid-write) is cut
        from the file so that appending can go on."""
        path = self.path
        if not path.exists():
            raise ValidationError(f"{path}: no such log")
        from hfa_marl._jsonform import read_regular

        data = read_regular(path, ValidationError, MAX_LOG_BYTES, "log")
        if data and not data.endswith(b"\n"):
            cut = data.rfind(b"\n") + 1
            self._cut(len(data), cut)
            data = data[:cut]
        if self._fd is None:
            self._seen = len(data)
        return self._parse(data)

    def _cut(self, size: int, cut: int) -> None:
        """Cut a torn last line off the file, unless another writer holds it (then
        the line may be one being written: it is only left out of this read)."""
        try:
            fd = os.open(self.path, os.O_WRONLY | getattr(os, "O_CLOEXEC", 0))
        except OSError:
            return
        try:
            if (self._fd is not None or _lock(fd)) and os.fstat(fd).st_size == size:
                os.ftruncate(fd, cut)
        finally:
            os.close(fd)  # (releases a lock it took)

    def _parse(self, data: bytes) -> list[dict[str, Any]]:
        path = self.path
        records = []
        for lineno, raw in enumerate(data.split(b"\n"), 1):
            if not raw.strip():
                continue
            try:
                line = raw.decode("utf-8")
            except UnicodeDecodeError as err:
                raise ValidationError(
                    f"{path}: line {lineno}: not text (invalid UTF-8 at byte "
                    f"{err.start}): not a demonstration log") from None
            try:
                rec = json.loads(line)
            except (json.JSONDecodeError, RecursionError, ValueError) as err:
                msg = err.msg if isinstance(err, json.JSONDecodeError) else str(err)
                raise ValidationError(
                    f"{path}: line {lineno}: invalid JSON: {msg}") from None
            if not isinstance(rec, dict):
                raise ValidationError(f"{path}: line {lineno}: expected an object")
            records.append(rec)
        if not records or records[0].get("type") != "session":
            raise ValidationError(
                f"{path}: line 1: not a demonstration log (no header)")
        if records[0].get("version") != LOG_VERSION:
            raise ValidationError(
                f"{path}: line 1: version: unknown log version "
                f"{records[0].get('version')!r}"
            )
        return records


def _lock(fd: int) -> bool:
    """Take an exclusive flock on ``fd`` without waiting; False if another holds
    one."""
    if fcntl is None:  # pragma: no cover - Windows
        return True
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        return False
    return True
