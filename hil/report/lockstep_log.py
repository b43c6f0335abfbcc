"""Bus logs of lockstep runs: the same seed gives the same file, byte for byte.

A lockstep run's frames carry virtual timestamps (s since the run's start), but some of
python-can's writers put the wall clock into the file too: the ASC ``date`` line
(``datetime.now()``) and its ``Begin Triggerblock`` date (local time), the gzip header's mtime,
the start time of an MF4 file (which also offsets every timestamp), and the SQLite file's
change counter (python-can's writer thread commits on wall-clock timeouts). TRC names the file
with its folder, and a frame of python-can's ``virtual`` bus carries the run's channel name,
unique per process and run. :func:`lockstep_writer` writes them from the virtual epoch instead:
virtual time ``t`` is :data:`VIRTUAL_EPOCH` + ``t``, in UTC (1970-01-01 00:00:00 at the start).
Not compiled: its classes subclass python-can's.
"""

from __future__ import annotations

import gzip
import importlib
import io
import sqlite3
from datetime import datetime, timedelta, timezone
from pathlib import Path
from typing import Any

import can
from can.io.generic import BinaryIOMessageWriter, TextIOMessageWriter
from can.io.logger import MESSAGE_WRITERS

VIRTUAL_EPOCH = datetime(1970, 1, 1, tzinfo=timezone.utc)
"""Virtual time 0 of a lockstep run, as the log headers give it."""


class VirtualEpochASCWriter(can.ASCWriter):
    """ASC whose ``date`` line is the virtual epoch and whose ``Begin Triggerblock`` is the
    first frame's virtual time, both in UTC."""

    def _format_header_datetime(self, dt: datetime) -> str:
        # python-can formats two dates through this: the "date" line from __init__ (before
        # header_written exists) and "Begin Triggerblock" from the first frame's timestamp
        started = getattr(self, "started", None) if hasattr(self, "header_written") else None
        virtual = VIRTUAL_EPOCH + timedelta(seconds=started or 0.0)
        return super()._format_header_datetime(virtual)


class NamedTRCWriter(can.TRCWriter):
    """TRC whose header names the file without its folder (runs in other folders match)."""

    def __init__(self, file: Any, channel: int = 1, **kwargs: Any) -> None:
        super().__init__(file, channel, **kwargs)
        self.filepath = Path(self.filepath).name


class VirtualEpochMF4Writer(can.MF4Writer):
    """MF4 starting at the virtual epoch: its timestamps are the frames' virtual times
    (python-can's writer starts at ``datetime.now()`` and subtracts it from every timestamp)."""

    def __init__(self, file: Any, **kwargs: Any) -> None:
        super().__init__(file, **kwargs)
        mdf: Any = self._mdf  # asammdf's MDF4 (not needed to type-check or build espsim)
        mdf.header.start_time = VIRTUAL_EPOCH
        self.last_timestamp = self._start_time = 0.0
        save = mdf.save

        def save_at_epoch(*args: Any, **options: Any) -> Any:
            # asammdf's own history block is stamped with time.time(): this one, the epoch
            blocks: Any = importlib.import_module("asammdf.blocks.v4_blocks")
            history = blocks.FileHistory()
            history.time_stamp = VIRTUAL_EPOCH  # its constructor stamps it with the wall clock
            history.comment = "<FHcomment><TX>created</TX><tool_id>espsim</tool_id></FHcomment>"
            mdf.file_history.append(history)
            options["add_history_block"] = False
            return save(*args, **options)

        mdf.save = save_at_epoch


class SqliteLogWriter(can.Listener):
    """python-can's SQLite schema (``can.SqliteReader`` reads it), written in the caller's
    thread and committed every :attr:`BATCH` frames: the file does not depend on a writer
    thread's timing. A file already there is replaced, as the other formats replace it."""

    BATCH = 500
    TABLE = "messages"

    def __init__(self, path: Path) -> None:
        path.unlink(missing_ok=True)
        self._conn = sqlite3.connect(str(path))
        self._conn.execute(
            f"CREATE TABLE {self.TABLE} (ts REAL, arbitration_id INTEGER, extended INTEGER, "
            "remote INTEGER, error INTEGER, dlc INTEGER, data BLOB)"
        )
        self._conn.commit()
        self._rows: list[tuple[Any, ...]] = []
        self._closed = False

    def on_message_received(self, msg: can.Message) -> None:
        self._rows.append(
            (
                msg.timestamp,
                msg.arbitration_id,
                msg.is_extended_id,
                msg.is_remote_frame,
                msg.is_error_frame,
                msg.dlc,
                bytes(msg.data),
            )
        )
        if len(self._rows) >= self.BATCH:
            self._flush()

    def _flush(self) -> None:
        if self._rows:
            with self._conn:
                self._conn.executemany(
                    f"INSERT INTO {self.TABLE} VALUES (?, ?, ?, ?, ?, ?, ?)", self._rows
                )
            self._rows.clear()

    def stop(self) -> None:
        if self._closed:
            return
        self._closed = True
        try:
            self._flush()
        except sqlite3.Error as exc:
            raise OSError(str(exc)) from exc
        finally:
            self._conn.close()


class ChannelFreeLog(can.Listener):
    """Writes frames to ``writer`` without their channel (python-can's ``virtual`` bus names
    each run's channel uniquely); the recorder's frames are its own copies on that bus."""

    def __init__(self, writer: can.Listener) -> None:
        self.writer = writer

    def on_message_received(self, msg: can.Message) -> None:
        msg.channel = None
        self.writer.on_message_received(msg)

    def stop(self) -> None:
        self.writer.stop()


_OWN: dict[str, type[can.Listener]] = {
    ".asc": VirtualEpochASCWriter,
    ".trc": NamedTRCWriter,
    ".mf4": VirtualEpochMF4Writer,
}


def lockstep_writer(path: Path, *, drop_channel: bool = False) -> can.Listener:
    """A python-can writer for ``path`` (chosen by extension as ``can.Logger`` chooses it,
    ``.gz`` compressed) that writes no wall-clock time; ``drop_channel``: frames without their
    channel name. Raises what ``can.Logger`` raises for an unknown extension."""
    writer = _writer(path)
    return ChannelFreeLog(writer) if drop_channel else writer


def _writer(path: Path) -> can.Listener:
    suffixes = [s.lower() for s in path.suffixes]
    compressed = len(suffixes) >= 2 and suffixes[-1] == ".gz"
    suffix = suffixes[-2] if compressed else (suffixes[-1] if suffixes else "")
    if suffix == ".db" and not compressed:
        return SqliteLogWriter(path)
    cls: Any = _OWN.get(suffix) or MESSAGE_WRITERS.get(suffix)
    if cls is None:
        return can.Logger(str(path))  # python-can's own error (or a plug-in's writer)
    writer: can.Listener
    if not compressed:
        writer = cls(str(path))
    elif issubclass(cls, BinaryIOMessageWriter):
        writer = cls(file=gzip.GzipFile(str(path), mode="wb", mtime=0))
    elif issubclass(cls, TextIOMessageWriter):
        writer = cls(file=io.TextIOWrapper(gzip.GzipFile(str(path), mode="wb", mtime=0)))
    else:
        writer = can.Logger(str(path))  # python-can's error: not with gzip
    return writer
