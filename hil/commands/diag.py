"""``espsim diag``: a UDS tester (udsoncan's client over can-isotp) for espsim's ECU.

The operations take an open udsoncan :class:`~udsoncan.client.Client` and a ``wait(seconds)``
(a sleep on a real bus, rig steps in lockstep) and return what they print as JSON-able data,
so the tests drive the same code against a lockstep rig.
"""

from __future__ import annotations

import argparse
import json
import struct
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from espsim.dbc.errors import EspsimError
from espsim.hil.commands.options import Range, add_bus_arguments, ranged

DESCRIPTION = (
    "Talk UDS (ISO 14229) over ISO-TP to the ESP ECU at 0x713 (responses on 0x77D) on a "
    "python-can bus: read and clear DTCs (with their snapshot records), read and write DIDs, "
    "change the session, run the brake actuator test, keep a session alive."
)
P2_RANGE = Range(0.01, 10.0, "s")
EVERY_RANGE = Range(0.1, 4.0, "s")
COUNT_RANGE = Range(1, 10**9, integer=True)
WHEELS = ("FL", "FR", "RL", "RR")
BAR_RANGE = Range(0.0, 100.0, "bar", low_open=True)
SECONDS_RANGE = Range(0.01, 60.0, "s")
KEEP_ALIVE_S = 1.0
"""The actuator test sends TesterPresent this often while it waits (S3 is 5 s)."""
Wait = Callable[[float], None]
FAILED_MASK = 0x2F
"""read-dtc's default status mask: failed now, this cycle, pending, confirmed or since the
last clear (0xFF would also list every DTC not yet tested since the clear: status 0x50)."""
MASK_RANGE = Range(1, 0xFF, integer=True, text="0x01–0xFF")


class DiagError(EspsimError):
    """No answer, a negative response or a malformed response, in one line."""


class HexRange(Range):
    """A :class:`Range` of integers written in hex without ``0x`` (DIDs: F190)."""

    def __call__(self, text: str) -> float:
        try:
            value = int(text, 16)
        except ValueError:
            raise argparse.ArgumentTypeError(f"{text!r} is not a hex DID (e.g. F190)") from None
        if not self.contains(value):
            raise argparse.ArgumentTypeError(f"{text} is outside {self}")
        return value


DID_RANGE = HexRange(0, 0xFFFF, integer=True, text="hex 0000–FFFF")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The operations of ``espsim diag``, each with the common options (--json, --p2, the
    bus) after it: ``espsim diag read F190 -i socketcand -c vcan0 ...``."""
    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--json", action="store_true", help="print JSON instead of text")
    common.add_argument(
        "--p2", metavar="S", default=1.0, **ranged(P2_RANGE, "client P2 timeout (default 1 s)")
    )
    add_bus_arguments(common)
    sub = parser.add_subparsers(dest="operation", required=True, metavar="OPERATION")

    def op(name: str, help: str) -> argparse.ArgumentParser:
        return sub.add_parser(name, help=help, description=help, parents=[common])

    p = op("read-dtc", "read the DTCs (0x19 0x02)")
    p.add_argument("--snapshot", action="store_true", help="with each DTC's snapshot records")
    p.add_argument(
        "--mask", default=FAILED_MASK, **ranged(MASK_RANGE, "status mask (default 0x2F)")
    )
    op("clear-dtc", "clear the DTC memory (0x14 FFFFFF)")
    p = op("read", "read DIDs (0x22), hex: F190 0100 0105")
    p.add_argument("dids", nargs="+", metavar="DID", **ranged(DID_RANGE, "data identifier"))
    p = op("write", "write a DID (0x2E) in the extended session: F190 VIN")
    p.add_argument("did", metavar="DID", **ranged(DID_RANGE, "data identifier"))
    p.add_argument("value", metavar="VALUE")
    p = op("session", "change the session (0x10)")
    p.add_argument("session", choices=("default", "extended"))
    p = op(
        "actuator-test",
        "build BAR on WHEEL for SECONDS (extended session, security access, 0x31 0x0200)",
    )
    p.add_argument("wheel", choices=WHEELS)
    p.add_argument("bar", **ranged(BAR_RANGE, "pressure"))
    p.add_argument("seconds", **ranged(SECONDS_RANGE, "duration"))
    p = op("tester-present", "send TesterPresent (0x3E) periodically")
    p.add_argument("--every", metavar="S", default=2.0, **ranged(EVERY_RANGE, "period"))
    p.add_argument("--count", metavar="N", **ranged(COUNT_RANGE, "stop after N (default: never)"))
    parser.set_defaults(func=run)


# -- operations --------------------------------------------------------------------------
def security_key(level: int, seed: bytes, params: Any = None) -> bytes:
    """The key of the ECU's documented emulator algorithm (:mod:`espsim.ecu.uds.security`)."""
    from espsim.ecu.uds.security import emulator_key

    return struct.pack(">I", emulator_key(int.from_bytes(seed, "big")))


def read_dtcs(client: Any, snapshot: bool = False, mask: int = FAILED_MASK) -> list[dict[str, Any]]:
    """The DTCs whose status matches ``mask``, with their snapshot records if asked."""
    from espsim.hil.testing.uds_client import DTC_TEXT, dtc_code

    found = []
    for dtc in client.get_dtc_by_status_mask(mask).service_data.dtcs:
        code = dtc_code(dtc.id)
        entry: dict[str, Any] = {
            "dtc": f"{dtc.id:06X}",
            "code": code,
            "text": DTC_TEXT.get(code, ""),
            "status": f"0x{dtc.status.get_byte_as_int():02X}",
            "test_failed": bool(dtc.status.test_failed),
            "confirmed": bool(dtc.status.confirmed),
        }
        if snapshot:
            resp = client.get_dtc_snapshot_by_dtc_number(dtc.id, record_number=0xFF)
            entry["snapshots"] = [
                {"record": s.record_number, "did": f"{s.did:04X}", "value": s.data}
                for d in resp.service_data.dtcs
                for s in d.snapshots
            ]
        found.append(entry)
    return found


def read_dids(client: Any, dids: list[int]) -> dict[str, Any]:
    from espsim.hil.testing.uds_client import DID_NAMES

    values = client.read_data_by_identifier(dids).service_data.values
    return {f"{d:04X}": {"name": DID_NAMES.get(d, ""), "value": values[d]} for d in dids}


def change_session(client: Any, name: str) -> dict[str, Any]:
    data = client.change_session(1 if name == "default" else 3).service_data
    return {
        "session": name,
        "p2_ms": data.p2_server_max * 1000,
        "p2_star_s": data.p2_star_server_max,
    }


RUNNING = 1
"""The actuator test's state byte while it runs (espsim.ecu.uds.routines.TestState)."""


def actuator_test(
    client: Any, wheel: str, bar: float, seconds: float, wait: Wait
) -> dict[str, Any]:
    """Extended session, security access level 1, start routine 0x0200, wait (keeping the
    session alive), read its results; stop it if it still runs."""
    from espsim.ecu.uds.routines import ACTUATOR_TEST

    client.change_session(3)
    client.unlock_security_access(1)
    option = struct.pack(">BHH", WHEELS.index(wheel), round(bar * 10), round(seconds * 100))
    client.start_routine(ACTUATOR_TEST, data=option)
    left = seconds
    while left > 0:
        step = min(KEEP_ALIVE_S, left)
        wait(step)
        left -= step
        client.tester_present()
    wait(0.05)  # the ESP ends the test on its next cycle
    result = bytes(client.get_routine_result(ACTUATOR_TEST).service_data.routine_status_record)
    state = result[0] if result else 0
    if state == RUNNING:  # not yet ended by the ECU: stop it (released at once)
        client.stop_routine(ACTUATOR_TEST)
        result = bytes(client.get_routine_result(ACTUATOR_TEST).service_data.routine_status_record)
        state = result[0] if result else 0
    states = ("never started", "running", "completed", "stopped", "aborted")
    return {
        "wheel": wheel,
        "bar": bar,
        "seconds": seconds,
        "state": states[state] if state < len(states) else state,
    }


# -- running -----------------------------------------------------------------------------
def describe(exc: Exception, request_id: int, p2: float) -> str:
    """One line for a failed request."""
    from udsoncan.exceptions import NegativeResponseException, TimeoutException

    if isinstance(exc, TimeoutException):
        return (
            f"no answer from the ECU at 0x{request_id:03X} within P2*/P2 ({p2:g} s client "
            f"timeout): is `espsim ecu` running on this bus? ({exc})"
        )
    if isinstance(exc, NegativeResponseException):
        r = exc.response
        service = r.service.get_name() if r.service is not None else "?"
        return f"negative response to {service}: 0x{r.code:02X} {r.code_name}"
    return f"{type(exc).__name__}: {exc}"


@contextmanager
def opened_client(args: argparse.Namespace) -> Iterator[Any]:
    """udsoncan's client over can-isotp's CanStack on the bus the arguments name."""
    import isotp
    from udsoncan.client import Client
    from udsoncan.connections import PythonIsoTpV2Connection

    from espsim.dbc import Codec
    from espsim.ecu.uds.link import isotp_params
    from espsim.hil.bus.opening import open_bus
    from espsim.hil.testing.uds_client import client_config, tester_address

    address, _, pad = tester_address(Codec().network)
    bus = open_bus(args)
    try:
        stack = isotp.CanStack(bus, address=address, params=isotp_params(pad))
        config: Any = client_config(args.p2)  # udsoncan's ClientConfig TypedDict
        config["security_algo"] = security_key
        with Client(PythonIsoTpV2Connection(stack), config=config) as client:
            yield client
    finally:
        bus.shutdown()


def perform(client: Any, args: argparse.Namespace, wait: Wait) -> object:
    """The operation ``args`` name, its result."""
    op = args.operation
    if op == "read-dtc":
        return read_dtcs(client, args.snapshot, args.mask)
    if op == "clear-dtc":
        client.clear_dtc(0xFFFFFF)
        return {"cleared": True}
    if op == "read":
        return read_dids(client, args.dids)
    if op == "write":
        client.change_session(3)
        client.write_data_by_identifier(args.did, args.value)
        return {"written": f"{args.did:04X}", "value": args.value}
    if op == "session":
        return change_session(client, args.session)
    if op == "actuator-test":
        return actuator_test(client, args.wheel, args.bar, args.seconds, wait)
    raise AssertionError(op)


def show(result: object, as_json: bool) -> None:
    if as_json:
        print(json.dumps(result))
    elif isinstance(result, list):
        if not result:
            print("no DTCs")
        for d in result:
            print(f"{d['code']} {d['dtc']} status {d['status']}  {d['text']}")
            for s in d.get("snapshots", []):
                print(f"    snapshot {s['record']:02X} DID {s['did']}: {s['value']}")
    elif isinstance(result, dict):
        for key, value in result.items():
            if isinstance(value, dict) and "name" in value:  # a DID
                shown = value["value"]
                if isinstance(shown, list):
                    shown = " ".join("-" if v is None else f"{v:g}" for v in shown)
                print(f"{key} {value['name']}: {'-' if shown is None else shown}")
            else:
                print(f"{key}: {value}")


def run(args: argparse.Namespace) -> int:
    import logging

    from espsim.dbc import Codec

    if getattr(args, "verbose", 0) < 1:  # udsoncan logs each NRC and timeout itself
        for name in ("UdsClient", "Connection", "isotp"):
            logging.getLogger(name).setLevel(logging.CRITICAL)

    request_id = Codec().network.message("DIAG_Request").frame_id
    try:
        with opened_client(args) as client:
            if args.operation == "tester-present":
                sent = 0
                while args.count is None or sent < args.count:
                    if sent:
                        time.sleep(args.every)
                    client.tester_present()
                    sent += 1
                    show({"tester_present": sent}, args.json)
                    sys.stdout.flush()
                return 0
            show(perform(client, args, time.sleep), args.json)
    except KeyboardInterrupt:
        return 0
    except EspsimError:
        raise
    except Exception as exc:
        from udsoncan.exceptions import (
            InvalidResponseException,
            NegativeResponseException,
            TimeoutException,
            UnexpectedResponseException,
        )

        known = (
            TimeoutException,
            NegativeResponseException,
            InvalidResponseException,
            UnexpectedResponseException,
        )
        if isinstance(exc, known):
            raise DiagError(describe(exc, request_id, args.p2)) from None
        raise
    return 0
