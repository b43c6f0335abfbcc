"""Fuzzing the log readers of ``espsim dump --file``: every format python-can writes and
reads here (candump .log, .asc, .blf, .csv, .trc, SQLite .db, gzip-compressed .log.gz),
intact, truncated, with bytes changed, with lines cut, doubled or swapped, and random bytes.

Properties: ``dump`` either prints the frames (never an exception while printing) or stops
with one :class:`EspsimError` naming the file (the CLI's one-line error, exit 1); an intact
log gives back every frame written.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import random
import sqlite3
import time
import warnings
from pathlib import Path

import can
import pytest
from fuzz_frames import FRAMES_PER_PATH, FUZZ_SETTINGS, KINDS, FrameSource, Tally
from fuzz_frames import seeds as seed_values
from hypothesis import given, settings

from espsim.dbc import Codec
from espsim.dbc.errors import EspsimError
from espsim.hil import cli
from espsim.hil.commands import dump

pytestmark = pytest.mark.fuzz

CODEC = Codec()
NAMES = [spec.name for spec in CODEC.network.messages]
FORMATS = (".log", ".asc", ".blf", ".csv", ".trc", ".db", ".log.gz")
TEXT = (".log", ".asc", ".csv", ".trc")
MUTATIONS = ("intact", "truncated", "bytes changed", "lines changed", "random bytes")
FRAMES_PER_LOG = 150
CLASSIC = [1 if k != "wrong_length" else 0 for k in KINDS]
"""Every kind but the CAN FD and DLC 9..15 frames, which not every writer writes."""


def _write(path: Path, frames: list[can.Message]) -> None:
    if path.suffix == ".db":  # python-can's SqliteWriter commits (fsync) from a thread: slow
        _write_sqlite(path, frames)
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with can.Logger(str(path)) as logger:
            for msg in frames:
                logger.on_message_received(msg)


def _write_sqlite(path: Path, frames: list[can.Message]) -> None:
    """The table python-can's SqliteWriter writes (``can.io.sqlite``), without its fsyncs."""
    with contextlib.closing(sqlite3.connect(path)) as db:
        db.execute("PRAGMA synchronous = OFF")
        db.execute(
            "CREATE TABLE messages (ts REAL, arbitration_id INTEGER, extended INTEGER,"
            " remote INTEGER, error INTEGER, dlc INTEGER, data BLOB)"
        )
        db.executemany(
            "INSERT INTO messages VALUES (?, ?, ?, ?, ?, ?, ?)",
            [
                (
                    m.timestamp,
                    m.arbitration_id,
                    m.is_extended_id,
                    m.is_remote_frame,
                    m.is_error_frame,
                    m.dlc,
                    memoryview(m.data),
                )
                for m in frames
            ],
        )
        db.commit()


def _mutate(data: bytes, mutation: str, suffix: str, rng: random.Random) -> bytes:
    if mutation == "truncated":
        return data[: rng.randint(0, max(0, len(data) - 1))]
    if mutation == "bytes changed":
        changed = bytearray(data)
        for _ in range(rng.randint(1, 12)):
            if changed:
                changed[rng.randrange(len(changed))] = rng.getrandbits(8)
        return bytes(changed)
    if mutation == "lines changed" and suffix in TEXT:
        lines = data.split(b"\n")
        for _ in range(rng.randint(1, 6)):
            i, j = rng.randrange(len(lines)), rng.randrange(len(lines))
            pick = rng.random()
            if pick < 0.3:
                lines[i] = lines[i][: rng.randint(0, len(lines[i]))]  # cut short
            elif pick < 0.5:
                lines.insert(i, lines[j])  # doubled
            elif pick < 0.7:
                lines[i], lines[j] = lines[j], lines[i]  # swapped
            elif pick < 0.85:
                words = lines[i].split()
                if words:
                    words[rng.randrange(len(words))] = rng.choice(
                        [b"", b"-1", b"nan", b"inf", b"1e999", b"FFFFFFFFFF", b"Rx", b"99"]
                    )
                lines[i] = b" ".join(words)
            else:
                lines.insert(i, rng.randbytes(rng.randint(0, 40)))
        return b"\n".join(lines)
    if mutation == "random bytes":
        return rng.randbytes(rng.randint(0, 3000))
    return data


def _read(path: Path, tally: Tally) -> int:
    """Lines ``espsim dump --file path`` printed before it ended (or stopped with its one
    clear error): what ``dump.run`` does, without building the command line each time."""
    args = argparse.Namespace(file=path, id=[], message=[], count=None, raw=False)
    out = io.StringIO()
    failure = ""
    try:
        with contextlib.redirect_stdout(out):
            code = dump.run(args)
        assert code == 0
    except EspsimError as exc:  # the CLI prints it as one line, exit 1
        failure = str(exc)
        tally.see("clear errors")
    assert not failure or (str(path) in failure and "\n" not in failure), failure
    printed = out.getvalue().count("\n")
    tally.see("frames read", printed)
    return printed


def _one_example(seed: int, folder: Path, tally: Tally) -> None:
    """Each format: a log of random frames read intact, then two mutations of it."""
    rng = random.Random(seed)
    source = FrameSource(CODEC, NAMES, rng, CLASSIC)
    for suffix in FORMATS:
        frames = source.batch(FRAMES_PER_LOG, tally)
        for i, msg in enumerate(frames):
            msg.timestamp = 1.7e9 + 0.001 * i
            msg.channel = 0
        path = folder / f"fuzz{suffix}"
        path.unlink(missing_ok=True)
        _write(path, frames)
        data = path.read_bytes()
        # python-can's TRC writer leaves out error and remote frames
        kept = [m for m in frames if not (m.is_error_frame or m.is_remote_frame)]
        assert _read(path, tally) == len(kept if suffix == ".trc" else frames), suffix
        mutations = [m for m in MUTATIONS[1:] if m != "lines changed" or suffix in TEXT]
        for mutation in rng.sample(mutations, 2):
            path.write_bytes(_mutate(data, mutation, suffix, rng))
            tally.see(f"{suffix} {mutation}")
            _read(path, tally)


TALLY = Tally()


def test_random_and_broken_logs_print_or_fail_clearly_in_every_format(tmp_path: Path) -> None:
    @settings(FUZZ_SETTINGS, max_examples=FUZZ_SETTINGS.max_examples * 7 // 20)
    @given(seed=seed_values)
    def run(seed: int) -> None:
        _one_example(seed, tmp_path, TALLY)
        TALLY.examples += 1

    start = time.perf_counter()
    logging.disable(logging.WARNING)  # the readers log every line they skip
    try:
        run()
    finally:
        logging.disable(logging.NOTSET)
    wall = time.perf_counter() - start
    read = TALLY.seen["frames read"]
    print(f"\nfuzz dump: {TALLY.frames} frames written, {read} read, in {wall:.1f} s")
    print({k: v for k, v in sorted(TALLY.seen.items())})
    assert read >= FRAMES_PER_PATH
    for suffix in FORMATS:
        for mutation in MUTATIONS[1:]:
            if mutation != "lines changed" or suffix in TEXT:
                assert TALLY.seen.get(f"{suffix} {mutation}", 0) > 0, (suffix, mutation)


# -- regressions: what the fuzzing found -------------------------------------------------------
@pytest.mark.parametrize("suffix", [*FORMATS, ".asc.gz", ".mf4", ".xyz"])
@pytest.mark.parametrize(
    "content", [b"\xff\xfe\x00garbage\x00" * 50, b""], ids=["garbage", "empty"]
)
def test_dump_of_a_garbage_or_truncated_log_is_one_clear_error(
    tmp_path: Path, suffix: str, content: bytes, capsys: pytest.CaptureFixture[str]
) -> None:
    """Found: a garbage or truncated log in every format gave a traceback (UnicodeDecodeError,
    ValueError, EOFError, BadGzipFile, zlib.error, struct.error, BLFParseError,
    sqlite3.DatabaseError, binascii.Error); an unknown suffix, ValueError. Now: exit 1, one
    line naming the file (an empty text log is an empty log: exit 0, nothing printed)."""
    path = tmp_path / f"bad{suffix}"
    path.write_bytes(content)
    code = cli.main(["dump", "--file", str(path)])
    err = capsys.readouterr().err
    if code == 0:
        assert not content and err == ""
    else:
        assert code == 1
        assert err.startswith("espsim: error: ") and str(path) in err
        assert "Traceback" not in err and "unexpected" not in err and len(err.splitlines()) == 1


def test_dump_of_a_log_with_rows_that_are_not_frames_is_a_clear_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Found: a SQLite log whose row has NULL (or text) for the identifier gave frames with
    ``arbitration_id=None``, and ``dump`` a TypeError traceback while printing it."""
    path = tmp_path / "rows.db"
    _write(path, [can.Message(arbitration_id=0x0B0, data=bytes(8), is_extended_id=False)])
    with sqlite3.connect(path) as db:
        db.execute("INSERT INTO messages VALUES (1.5, NULL, 0, 0, 0, 8, x'0011223344556677')")
    code = cli.main(["dump", "--file", str(path)])
    out, err = capsys.readouterr()
    assert code == 1
    assert out.count("\n") == 1  # the good frame first
    assert err.startswith("espsim: error: ") and str(path) in err and "frame 2" in err
    assert "unexpected" not in err and len(err.splitlines()) == 1
