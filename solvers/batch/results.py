"""A batch's durable results table: one row per rise, arm and setting, kept as each rise finishes.

The rows of a finished rise go to a JSONL journal in **one** ``write`` call on an ``O_APPEND``
descriptor, then ``fsync``. A SIGKILL cannot split a write(2) to a regular file, so a killed batch
leaves whole rises or nothing; a power cut can still tear the last line, and the reader drops a
line that has no newline or does not parse, and the writer cuts it off before it appends again.

``--out NAME.jsonl`` *is* the journal. ``--out NAME.parquet`` keeps the journal beside it
(``NAME.parquet.journal.jsonl``) while the batch runs; closing the table compacts parquet rows and
journal into a new parquet file (``atomic_write``: a temporary, fsync, rename) and only then
removes the journal. Whatever moment a kill lands on, the reader sees the old parquet plus the
journal, or the new parquet (plus a journal whose rows it already holds): the reader keeps one
row per key, the last written.

A row's key is (input_sha256, settings_sha256, robot, mass_model, rise): the recording as
content, what was run on it, and which row of the rise it is.
"""
from __future__ import annotations

import contextlib
import json
import os
from pathlib import Path
from typing import Any, Iterable

from solvers.errors import InputError

SUFFIXES: tuple[str, ...] = (".parquet", ".jsonl")
JOURNAL_SUFFIX = ".journal.jsonl"
KEY_FIELDS: tuple[str, ...] = ("input_sha256", "settings_sha256", "robot", "mass_model", "rise")
# Fields that differ between two runs of the same rows: when and how long, not what.
TIMING_FIELDS: tuple[str, ...] = ("rise_wall_s", "finished_at")
# Rows a rerun should retry rather than keep: the engine failed, not the rise.
INTERNAL_ERROR_PREFIX = "internal error:"

# (name, pyarrow type name) in table order; the parquet schema and the reader's field list.
COLUMNS: tuple[tuple[str, str], ...] = (
    ("clip", "string"), ("mot", "string"), ("rise", "int64"), ("robot", "string"),
    ("mass_model", "string"), ("setting", "string"), ("feasible", "bool_"), ("time_scale", "float64"),
    ("planned_margin_min_m", "float64"), ("lead_in_s", "float64"), ("seat_off_s", "float64"),
    ("stood_up", "bool_"), ("fell", "bool_"), ("cop_inside_1cm_fraction", "float64"),
    ("chair_height_m", "float64"), ("verdict", "string"), ("outcome", "string"), ("error", "string"),
    ("notes", "string"),
    ("input_sha256", "string"), ("settings_json", "string"), ("settings_sha256", "string"),
    ("tool_version", "string"), ("rise_wall_s", "float64"), ("finished_at", "string"),
)
FIELDS: tuple[str, ...] = tuple(name for name, _ in COLUMNS)


def row_key(row: dict[str, Any]) -> tuple:
    return tuple(row.get(k) for k in KEY_FIELDS)


def journal_path(path: Path) -> Path:
    """Where rows land before they are in ``path``: the file itself for JSONL."""
    return path if path.suffix.lower() == ".jsonl" else path.with_name(path.name + JOURNAL_SUFFIX)


def tool_version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return f"sts-studio {version('sts-studio')}"
    except PackageNotFoundError:
        return "sts-studio (not installed)"


def check_suffix(path: Path, what: str = "--out") -> None:
    if path.suffix.lower() not in SUFFIXES:
        raise InputError(f"{what} {path}: a results table is .parquet or .jsonl, not "
                         f"{path.suffix or '(no suffix)'!r}")


def _journal_rows(data: bytes) -> list[dict[str, Any]]:
    rows = []
    for line in data.split(b"\n")[:-1]:  # the part after the last newline is a torn write
        with contextlib.suppress(ValueError):
            row = json.loads(line)
            if isinstance(row, dict):
                rows.append(row)
    return rows


def _parquet_rows(path: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def read_rows(path: str | Path) -> list[dict[str, Any]]:
    """The table's rows, one per key (the last written), in the order they were first written.
    A missing table has no rows; a file that is not a results table is an InputError."""
    p = Path(path)
    check_suffix(p, "results table")
    rows: list[dict[str, Any]] = []
    try:
        if p.suffix.lower() == ".parquet" and p.is_file():
            rows += _parquet_rows(p)
        journal = journal_path(p)
        if journal.is_file():
            rows += _journal_rows(journal.read_bytes())
    except OSError as exc:
        raise InputError(f"cannot read {p}: {exc.strerror or exc}") from None
    except Exception as exc:  # noqa: BLE001 - pyarrow's errors: a damaged or foreign file
        raise InputError(f"{p}: not a readable results table ({type(exc).__name__}: {exc})") from None
    by_key: dict[tuple, dict[str, Any]] = {}
    for row in rows:
        by_key[row_key(row)] = {f: row.get(f) for f in FIELDS}
    return list(by_key.values())


def arrow_schema() -> Any:
    import pyarrow as pa

    return pa.schema([(name, getattr(pa, kind)()) for name, kind in COLUMNS])


class ResultsTable:
    """The writer of one results table; rows are durable when ``append`` returns.

    Holds an exclusive lock on the journal while open, so two batches never write one table."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        check_suffix(self.path)
        self.journal = journal_path(self.path)
        self._fd: int | None = None

    def open(self, fresh: bool) -> list[dict[str, Any]]:
        """Lock the table and return the rows it holds (none if ``fresh``: the old table is cleared)."""
        import fcntl

        self._fd = os.open(self.journal, os.O_RDWR | os.O_CREAT | os.O_APPEND, 0o666)
        try:
            fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(self._fd)
            self._fd = None
            raise InputError(f"{self.path}: another batch is writing this table; wait for it or "
                             "name another --out") from None
        if fresh:
            os.ftruncate(self._fd, 0)
            if self.journal != self.path:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self.path)
            os.fsync(self._fd)
            return []
        data = os.pread(self._fd, os.fstat(self._fd).st_size, 0)
        if data and not data.endswith(b"\n"):
            # A torn last line (a power cut mid-write): cut it, or the next row would join it.
            os.ftruncate(self._fd, data.rfind(b"\n") + 1)
            os.fsync(self._fd)
        return read_rows(self.path)

    def append(self, rows: Iterable[dict[str, Any]]) -> None:
        from solvers.jsonable import to_jsonable

        if self._fd is None:
            raise RuntimeError("append to a results table that is not open")
        data = b"".join(json.dumps(to_jsonable({f: r.get(f) for f in FIELDS}), allow_nan=False)
                        .encode() + b"\n" for r in rows)
        if not data:
            return
        written = os.write(self._fd, data)  # one call: whole rows or none survive a kill
        if written != len(data):  # only a full disk splits it; cut back to whole rows
            os.ftruncate(self._fd, os.fstat(self._fd).st_size - written)
            raise InputError(f"cannot write {self.journal}: the disk took {written} of {len(data)} bytes")
        os.fsync(self._fd)

    def close(self) -> None:
        """Compact the journal into the parquet file (for .parquet), then unlock."""
        if self._fd is None:
            return
        try:
            if self.journal != self.path:
                self._compact()
        finally:
            os.close(self._fd)
            self._fd = None

    def _compact(self) -> None:
        import pyarrow as pa
        import pyarrow.parquet as pq

        from solvers.session.files import atomic_write
        from solvers.session.outputs import writing

        rows = read_rows(self.path)
        table = pa.Table.from_pylist(rows, schema=arrow_schema())
        with writing(self.path):
            atomic_write(self.path, lambda f: pq.write_table(table, f))
        # The parquet file now holds every journal row: the journal can go.
        os.unlink(self.journal)

    def __enter__(self) -> ResultsTable:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


def comparable(rows: Iterable[dict[str, Any]]) -> list[dict[str, Any]]:
    """Rows without their timing fields, sorted by key: what two runs of one batch must agree on."""
    out = [{k: v for k, v in r.items() if k not in TIMING_FIELDS} for r in rows]
    return sorted(out, key=lambda r: json.dumps([r.get(k) for k in KEY_FIELDS]))


__all__ = ["COLUMNS", "FIELDS", "INTERNAL_ERROR_PREFIX", "KEY_FIELDS", "ResultsTable", "SUFFIXES",
           "TIMING_FIELDS", "comparable", "journal_path", "read_rows", "row_key", "tool_version"]
