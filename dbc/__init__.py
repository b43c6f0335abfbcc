"""The espsim CAN network contract: ``esp.dbc`` and the E2E-protected codec."""

from . import pure_python  # noqa: F401  # first: ESPSIM_PURE_PYTHON acts on every import
from .codec import Codec
from .e2e import Profile2, profile2_crc
from .errors import (
    EspsimError,
    NetworkDefinitionError,
    SignalError,
    SignalRangeError,
    UnknownMessageError,
)
from .network import DBC_PATH, load_database, load_network
from .receive import MessageState, MessageStatus, Receiver
from .spec import MessageSpec, Network, SignalSpec
from .transmit import Transmitter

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
