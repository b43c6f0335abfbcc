"""The bus of a running espsim process, from its command line: a python-can client on the
same socketcand channel (``-c CHANNEL --bus-kwargs host=... port=...``)."""

from __future__ import annotations

from pathlib import Path

import can
from waiting import wait_until

from espsim.dbc import Codec

STATUS_ID = Codec().network.message("ESP_Status").frame_id


def bus_of_process(pid: int) -> can.BusABC:
    """A python-can client on the bus of process ``pid``."""
    argv = Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")[:-1]
    kwargs = dict(a.split("=", 1) for a in argv[argv.index("--bus-kwargs") + 1 :])
    return can.Bus(
        interface="socketcand",
        channel=argv[argv.index("-c") + 1],
        host=kwargs["host"],
        port=int(kwargs["port"]),
    )


def wait_until_the_ecu_sends(ecu: int, timeout: float) -> None:
    """Until the ECU process ``ecu``'s status frames are on its bus: the run is under way."""
    with bus_of_process(ecu) as bus:
        wait_until(
            lambda: (msg := bus.recv(0.1)) is not None and msg.arbitration_id == STATUS_ID,
            timeout,
            "an ESP_Status frame from the ECU process",
        )
