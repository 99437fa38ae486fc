"""Records on disk and in tables: CSV and JSON, and a mean-over-seeds summary.

Records are plain dicts of JSON-safe values (what :func:`~hfa_marl.analysis.evaluate`
returns), so both formats hold them exactly; CSV reads numbers back as ``int`` or
``float`` and ``True``/``False`` as booleans, and an empty cell as None.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import Any

from hfa_marl._jsonform import MAX_INT_DIGITS, loads, read_regular
from hfa_marl.errors import HFAError

__all__ = [
    "RecordsError",
    "format_table",
    "incomplete_reason",
    "load_records",
    "save_records",
    "summarize",
]

FORMATS = (".csv", ".json")


class RecordsError(HFAError, ValueError):
    """A records file cannot be read or written; the message names the file."""


def _format(path: Path) -> str:
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise RecordsError(
            f"{path}: unknown records format {suffix or '(no suffix)'!r}; "
            f"use one of {list(FORMATS)}"
        )
    return suffix


def _columns(records: Sequence[Mapping[str, Any]]) -> list[str]:
    cols: dict[str, None] = {}
    for r in records:
        cols.update(dict.fromkeys(r))
    return list(cols)


def save_records(records: Iterable[Mapping[str, Any]], path: str | Path, *,
                 incomplete: str | None = None) -> Path:
    """Write records to ``path`` (``.csv`` or ``.json``, by suffix), atomically.

    ``incomplete``: why the run stopped early; the file is then marked as holding
    only part of the run (JSON: ``{"incomplete": true, "error": ..., "records":
    [...]}``; CSV: a first line ``# incomplete: ...``). :func:`load_records` reads
    both, and :func:`incomplete_reason` tells whether a file is marked."""
    path = Path(path)
    fmt = _format(path)
    rows = [dict(r) for r in records]
    if fmt == ".json":
        body: Any = rows if incomplete is None else {
            "incomplete": True, "error": incomplete, "records": rows}
        try:
            text = json.dumps(body, indent=1, allow_nan=False, default=_default) + "\n"
        except (ValueError, TypeError) as err:
            raise RecordsError(f"{path}: records cannot be written as JSON: {err}") \
                from None
    else:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=_columns(rows), lineterminator="\n")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: "" if v is None else v for k, v in r.items()})
        text = buf.getvalue()
        if incomplete is not None:
            text = f"# incomplete: {' '.join(incomplete.split())}\n" + text
    path.parent.mkdir(parents=True, exist_ok=True)
    _write_atomic(path, text)
    return path


def _write_atomic(path: Path, text: str) -> None:
    """Write a sibling temporary file, then rename it over ``path`` (the file keeps
    the permissions the umask gives, unlike ``mkstemp``'s 0600)."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _default(v: Any) -> Any:
    if hasattr(v, "item"):  # numpy scalars
        return v.item()
    raise TypeError(f"{type(v).__name__} is not JSON-safe")


_INT = re.compile(r"^[+-]?\d+$")
_NUMBER = re.compile(r"^[+-]?[\d.]+([eE][+-]?\d+)?$")


def _column_type(cells: list[str]) -> Any:
    """How to read one CSV column: a column is numbers (or booleans) only if every
    non-empty cell is, so a behavior named "True" or a code "007" stays text."""
    filled = [c for c in cells if c != ""]
    if not filled:
        return str
    if all(c in ("True", "False") for c in filled):
        return lambda c: c == "True"
    if all(_INT.match(c) for c in filled):
        return int
    try:
        for c in filled:
            float(c)
    except ValueError:
        return str
    return float


def load_records(path: str | Path, *, max_bytes: int | None = None
                 ) -> list[dict[str, Any]]:
    """Read records written by :func:`save_records` (or any CSV with a header, or a
    JSON list of objects). Only a regular file of at most ``max_bytes`` (default
    16 MiB, or ``$HFA_MARL_MAX_FILE_BYTES``) is read; JSON may nest at most 32
    levels and numbers have at most 100 digits (:mod:`hfa_marl._jsonform`)."""
    path = Path(path)
    fmt = _format(path)
    raw = read_regular(path, RecordsError, max_bytes, "records file")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise RecordsError(
            f"{path}: not a text file (invalid UTF-8 at byte {err.start})") from None
    if not text.strip():
        raise RecordsError(f"{path}: empty records file")
    if fmt == ".json":
        data = loads(text, path, RecordsError)
        if isinstance(data, dict) and isinstance(data.get("records"), list):
            data = data["records"]
        if not isinstance(data, list) or not all(isinstance(r, dict) for r in data):
            raise RecordsError(f"{path}: expected a JSON list of records (objects)")
        return data
    while text.startswith("#"):  # a mark such as "# incomplete: ..."
        text = text.partition("\n")[2]
    reader = csv.reader(io.StringIO(text))
    try:
        rows = list(reader)
    except csv.Error as err:
        raise RecordsError(f"{path}: bad CSV: {err}") from None
    header, body = rows[0], [r for r in rows[1:] if r]
    if len(set(header)) != len(header) or not all(header):
        raise RecordsError(
            f"{path}: line 1: the CSV header has empty or repeated names"
        )
    for lineno, row in enumerate(body, 2):
        if len(row) != len(header):
            raise RecordsError(
                f"{path}: line {lineno}: {len(row)} cells, but the header has "
                f"{len(header)} columns"
            )
    for lineno, row in enumerate(body, 2):
        for name, cell in zip(header, row, strict=True):
            if len(cell) > MAX_INT_DIGITS and _NUMBER.match(cell):
                raise RecordsError(
                    f"{path}: line {lineno}: {name}: a number of {len(cell)} "
                    f"characters (at most {MAX_INT_DIGITS})"
                )
    readers = [_column_type([row[j] for row in body]) for j in range(len(header))]
    return [
        {k: (None if v == "" else read(v))
         for k, v, read in zip(header, row, readers, strict=True)}
        for row in body
    ]


def incomplete_reason(path: str | Path) -> str | None:
    """Why the run whose records ``path`` holds stopped early (None: complete)."""
    path = Path(path)
    text = read_regular(path, RecordsError, None, "records file").decode(
        "utf-8", errors="replace")
    if _format(path) == ".csv":
        first = text.partition("\n")[0]
        return first[len("# incomplete: "):] if first.startswith(
            "# incomplete: ") else None
    data = loads(text, path, RecordsError)
    if isinstance(data, dict) and data.get("incomplete"):
        return str(data.get("error", ""))
    return None


def _mean_std(values: list[float]) -> tuple[float, float]:
    m = sum(values) / len(values)
    if len(values) < 2:
        return m, 0.0
    var = sum((v - m) ** 2 for v in values) / (len(values) - 1)
    return m, math.sqrt(var)


def summarize(
    records: Iterable[Mapping[str, Any]],
    by: Sequence[str] | None = None,
    value: str = "yield",
) -> list[dict[str, Any]]:
    """Mean, sample standard deviation, min, max and count of ``value`` per group of
    ``by`` (groups in order of first appearance). By default the groups are behavior
    and agent count, and env variant and team size too when the records hold
    several (so that different worlds, or a controller in teams of 5 and of 10, are
    never pooled; a record without ``team_size``, from before teams, counts as 1)."""
    records = list(records)
    defaults: dict[str, Any] = {}
    if by is None:
        by = ["behavior", "n_agents"]
        if len({r.get("variant") for r in records}) > 1:
            by.append("variant")
        if len({r.get("team_size", 1) for r in records}) > 1:
            by.append("team_size")
            defaults["team_size"] = 1
        by = tuple(by)
    groups: dict[tuple, list[float]] = {}
    for r in records:
        if value not in r:
            raise RecordsError(f"records have no {value!r} field; fields: {list(r)}")
        r = {**defaults, **r} if defaults else r
        missing = [k for k in by if k not in r]
        if missing:
            raise RecordsError(f"records have no {missing} field(s); fields: {list(r)}")
        v = r[value]
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise RecordsError(f"{value!r} must be a number; got {v!r}")
        groups.setdefault(tuple(r[k] for k in by), []).append(float(v))
    out = []
    for key, vals in groups.items():
        m, s = _mean_std(vals)
        out.append({**dict(zip(by, key, strict=True)), "mean": m, "std": s,
                    "min": min(vals), "max": max(vals), "count": len(vals)})
    return out


def format_table(rows: Sequence[Mapping[str, Any]], columns: Sequence[str] | None = None
                 ) -> str:
    """A plain aligned text table (numbers right-aligned, floats to 2 decimals)."""
    if not rows:
        return "(no records)\n"
    cols = list(columns) if columns is not None else _columns(rows)

    def cell(v: Any) -> str:
        if isinstance(v, float):
            return f"{v:.2f}"
        return "" if v is None else str(v)

    table = [[cell(r.get(c)) for c in cols] for r in rows]
    numeric = [all(isinstance(r.get(c), int | float) and not isinstance(r.get(c), bool)
                   for r in rows) for c in cols]
    widths = [max(len(c), *(len(row[j]) for row in table)) for j, c in enumerate(cols)]

    def line(cells: Sequence[str]) -> str:
        parts = zip(cells, widths, numeric, strict=True)
        text = "  ".join(c.rjust(w) if num else c.ljust(w) for c, w, num in parts)
        return text.rstrip()

    out = [line(cols), line(["-" * w for w in widths])]
    out.extend(line(row) for row in table)
    return "\n".join(out) + "\n"
