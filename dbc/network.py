"""Where the network definition lives and how it is loaded."""

from __future__ import annotations

import functools
from pathlib import Path

import cantools
from cantools.database.can import Database
from cantools.database.errors import Error as CantoolsError

from espsim.dbc.errors import NetworkDefinitionError
from espsim.dbc.spec import Network

#: The packaged DBC file (installed with the ``dbc`` package, also by a non-editable install).
DBC_PATH: Path = Path(__file__).resolve().parent / "esp.dbc"


def load_database(path: str | Path | None = None) -> Database:
    """Load a DBC file strictly (overlapping or oversized signals are errors).

    Without ``path`` the packaged network ``dbc/esp.dbc`` is loaded. A missing or malformed
    file raises :class:`NetworkDefinitionError` naming the file.
    """
    file = Path(path) if path is not None else DBC_PATH
    if not file.is_file():
        raise NetworkDefinitionError(f"{file}: no such DBC file")
    try:
        db = cantools.database.load_file(str(file), database_format="dbc", strict=True)
    except (CantoolsError, ValueError, UnicodeDecodeError) as exc:
        raise NetworkDefinitionError(f"{file}: not a valid DBC file: {exc}") from None
    assert isinstance(db, Database)
    return db


def load_network(path: str | Path | None = None) -> Network:
    """Load a DBC file and check it against the network contract (E2E layout, 11-bit IDs).

    Every error names the file. A file is parsed once per process while it is unchanged
    (≈ 6.5 ms saved per run in a campaign); the :class:`Network` is read-only.
    """
    file = Path(path) if path is not None else DBC_PATH
    try:
        stat = file.stat()
    except OSError:
        stat = None
    if stat is None:
        return _load_network(file, 0, -1)  # raises the "no such DBC file" error
    return _load_network(file, stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=8)
def _load_network(file: Path, mtime_ns: int, size: int) -> Network:
    db = load_database(file)
    try:
        return Network(db)
    except NetworkDefinitionError as exc:
        raise NetworkDefinitionError(f"{file}: {exc}") from None
