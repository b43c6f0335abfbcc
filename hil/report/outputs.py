"""A run's output files, checked before the run starts: the ``--out`` folder can be made and
written to, the ``--log`` file is not a folder and can be written. A run then fails at once,
not after minutes of simulation, when a path is wrong."""

from __future__ import annotations

import contextlib
import os
import tempfile
from pathlib import Path

from espsim.dbc.errors import EspsimError


class OutputError(EspsimError, ValueError):
    """An output path that cannot be written (not an OSError: the compiled EspsimError cannot
    share OSError's instance layout)."""


def _reason(exc: OSError) -> str:
    return exc.strerror or str(exc)


def check_folder(path: Path, option: str = "--out") -> None:
    """``path`` is (or can be made) a folder this process can create files in."""
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: is a file, not a folder; give a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
        fd, probe = tempfile.mkstemp(dir=path, prefix=".espsim-probe-")
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot write there: {_reason(exc)}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def check_file(path: Path, option: str = "--log") -> None:
    """``path`` is not a folder and can be opened for writing (an existing file is not
    changed; a new one is made and removed again)."""
    if path.is_dir():
        raise OutputError(
            f"{option} {path}: is a folder; give a file name, e.g. {path / 'run.log'}"
        )
    existed = path.exists()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with path.open("ab"):
            pass
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot write the file: {_reason(exc)}") from None
    if not existed:
        with contextlib.suppress(OSError):
            path.unlink()


def check_outputs(out: Path, log: Path | None) -> None:
    """Both checks of ``espsim run``, before anything starts."""
    check_folder(out)
    if log is not None:
        check_file(log)
