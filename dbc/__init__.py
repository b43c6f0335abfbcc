"""The espsim CAN network contract: ``esp.dbc`` and the E2E-protected codec.

The names below load on first use (PEP 562), so importing a package that only needs
:mod:`dbc.pure_python` (every espsim package does, first) does not load cantools and python-can.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from espsim.dbc import pure_python  # noqa: F401  # first: ESPSIM_PURE_PYTHON acts on every import

if TYPE_CHECKING:
    from espsim.dbc.codec import Codec
    from espsim.dbc.e2e import Profile2, profile2_crc
    from espsim.dbc.errors import (
        EspsimError,
        NetworkDefinitionError,
        SignalError,
        SignalRangeError,
        UnknownMessageError,
    )
    from espsim.dbc.network import DBC_PATH, load_database, load_network
    from espsim.dbc.receive import MessageState, MessageStatus, Receiver
    from espsim.dbc.spec import MessageSpec, Network, SignalSpec
    from espsim.dbc.transmit import Transmitter

_WHERE = {
    "Codec": "codec",
    "Profile2": "e2e",
    "profile2_crc": "e2e",
    "EspsimError": "errors",
    "NetworkDefinitionError": "errors",
    "SignalError": "errors",
    "SignalRangeError": "errors",
    "UnknownMessageError": "errors",
    "DBC_PATH": "network",
    "load_database": "network",
    "load_network": "network",
    "MessageState": "receive",
    "MessageStatus": "receive",
    "Receiver": "receive",
    "MessageSpec": "spec",
    "Network": "spec",
    "SignalSpec": "spec",
    "Transmitter": "transmit",
}

__all__ = [
    "DBC_PATH",
    "Codec",
    "EspsimError",
    "MessageSpec",
    "MessageState",
    "MessageStatus",
    "Network",
    "NetworkDefinitionError",
    "Profile2",
    "Receiver",
    "SignalError",
    "SignalRangeError",
    "SignalSpec",
    "Transmitter",
    "UnknownMessageError",
    "load_database",
    "load_network",
    "profile2_crc",
]


def __getattr__(name: str) -> Any:
    module = _WHERE.get(name)
    if module is None:
        raise AttributeError(f"module 'dbc' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
