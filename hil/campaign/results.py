"""The results table of a campaign: one CSV row per run, written and flushed as each run
completes, read back to resume; a Parquet copy when the command ends (interrupted too)
when pyarrow is installed.

The columns are ``run_id``, ``index``, ``seed``, the parameters, ``verdict``, ``error``,
``wall_s``, ``worker`` and the metrics (``m.<name>``). A row with a metric not seen before
rewrites the file with the wider header (to a temporary file, then renamed: a crash leaves
the old file or the new one, never half of either).
"""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TextIO

from espsim.dbc.errors import ParameterError
from espsim.dbc.paramfile import number_or_text

Row = dict[str, object]
TEXT_COLUMNS = ("run_id", "error", "worker", "verdict")
"""Columns read back as text whatever they hold."""
CSV_NAME = "results.csv"
PARQUET_NAME = "results.parquet"


def read_rows(path: Path) -> list[Row]:
    """The rows recorded in ``path`` (none if it does not exist), values typed back (numbers,
    true/false, None for an empty cell). A last line cut short by a crash is left out."""
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        return []
    except OSError as exc:
        raise ParameterError(str(path), "", f"cannot read: {exc.strerror or exc}") from None
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # a row cut short when the process died
    reader = csv.DictReader(io.StringIO(text))
    if not reader.fieldnames:  # nothing yet, or the empty header of a campaign without rows
        return []
    if "run_id" not in reader.fieldnames:
        raise ParameterError(str(path), "", "not a campaign results file (no run_id column)")
    return [{k: typed(k, v) for k, v in raw.items() if k is not None} for raw in reader]


def typed(column: str, text: str | None) -> object:
    """A CSV cell as the value it was written from."""
    if text is None:
        return None
    if column in TEXT_COLUMNS:
        return text if text or column == "error" else None
    if text == "":
        return None
    if text in ("True", "False"):
        return text == "True"
    return number_or_text(text)


def completed_ids(path: Path, *, retry_errors: bool = False) -> set[str]:
    """The runs recorded in ``path``; with ``retry_errors`` not those recorded with an error."""
    return {
        str(row["run_id"]) for row in read_rows(path) if not (retry_errors and row.get("error"))
    }


def columns(rows: Iterable[Row], first: Sequence[str] = ()) -> list[str]:
    """Every key of ``rows``: ``first``, then in the order first seen, metrics last."""
    seen: dict[str, None] = dict.fromkeys(first)
    for row in rows:
        seen.update(dict.fromkeys(row))
    names = list(seen)
    return [n for n in names if not n.startswith("m.")] + [n for n in names if n.startswith("m.")]


class ResultsWriter:
    """Appends rows to ``path`` (made if missing), each flushed as it is written.

    Opening keeps the rows already there (one per run: a run recorded twice keeps its last
    row); with ``retry_errors`` the rows with an error are dropped, so their runs run again.
    """

    def __init__(self, path: Path | None, *, retry_errors: bool = False) -> None:
        self.path = path
        """None: the rows are kept in memory only."""
        old = read_rows(path) if path is not None else []
        kept: dict[str, Row] = {}
        for row in old:
            if not (retry_errors and row.get("error")):
                kept[str(row["run_id"])] = row
        self.rows: list[Row] = list(kept.values())
        self.previous = len(self.rows)
        """How many rows were there when it opened (after dropping)."""
        self._columns = columns(self.rows)
        self._file: TextIO | None = None
        if path is None:
            return
        path.parent.mkdir(parents=True, exist_ok=True)
        if len(self.rows) != len(old) or not path.exists() or not _ends_clean(path):
            self._rewrite()
        self._open()

    def _open(self) -> None:
        assert self.path is not None
        self._file = self.path.open("a", encoding="utf-8", newline="")
        self._csv = csv.DictWriter(self._file, self._columns, extrasaction="raise")

    def write(self, row: Row) -> None:
        """Record ``row`` now (flushed); a new column rewrites the file with it."""
        self.rows.append(row)
        if self.path is None:
            return
        if any(key not in self._columns for key in row):
            self._columns = columns([row], self._columns)
            self._rewrite()
            return
        assert self._file is not None
        self._csv.writerow(row)
        self._file.flush()

    def _rewrite(self, order: Sequence[Row] | None = None) -> None:
        if self.path is None:
            return
        if self._file is not None:
            self._file.close()
            self._file = None
        tmp = self.path.with_name(self.path.name + ".tmp")
        with tmp.open("w", encoding="utf-8", newline="") as handle:
            writer = csv.DictWriter(handle, self._columns)
            writer.writeheader()
            writer.writerows(self.rows if order is None else order)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, self.path)
        self._open()

    def sort(self) -> None:
        """Rewrite the file in run order (by ``index``)."""
        self.rows.sort(key=lambda r: (_int(r.get("index")), str(r.get("run_id"))))
        self._rewrite()

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _ends_clean(path: Path) -> bool:
    with path.open("rb") as handle:
        handle.seek(0, os.SEEK_END)
        if handle.tell() == 0:
            return False
        handle.seek(-1, os.SEEK_END)
        return handle.read(1) == b"\n"


def _int(value: object) -> int:
    return value if isinstance(value, int) else -1


def write_parquet(rows: Sequence[Row], path: Path) -> Path | None:
    """``rows`` as Parquet at ``path``; None when pyarrow is not installed. Each column gets
    one type: true/false, integer, float, else text."""
    try:
        import pyarrow as pa
        import pyarrow.parquet as pq
    except ImportError:
        return None
    names = columns(rows)
    arrays = []
    for name in names:
        values = [row.get(name) for row in rows]
        present = [v for v in values if v is not None]
        if present and all(isinstance(v, bool) for v in present):
            kind = pa.bool_()
        elif present and all(isinstance(v, int) and not isinstance(v, bool) for v in present):
            kind = pa.int64()
        elif all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in present):
            kind = pa.float64()
        else:
            kind = pa.string()
            values = [None if v is None else str(v) for v in values]
        arrays.append(pa.array(values, type=kind))
    tmp = path.with_name(path.name + ".tmp")
    pq.write_table(pa.Table.from_arrays(arrays, names=names), tmp)
    os.replace(tmp, path)
    return path
