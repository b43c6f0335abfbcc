"""The CLI's error boundary: every failure one line ``espsim: error: ...`` naming the file,
option or value, exit 1 (2 for usage errors, as argparse does), a traceback only with
``--debug``; broken pipes quiet only when it is standard output that broke."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

from espsim.dbc.errors import EspsimError
from espsim.hil.cli import main

ESPSIM = [sys.executable, "-m", "espsim.hil.cli"]


def one_error_line(err: str) -> str:
    """The single ``espsim: error:`` line of ``err`` (asserts there is no traceback)."""
    assert "Traceback" not in err, err
    lines = [line for line in err.splitlines() if line.startswith("espsim: error:")]
    assert len(lines) == 1, err
    return lines[0]


def fail(argv: list[str], capsys: pytest.CaptureFixture[str], code: int = 1) -> str:
    """Run ``espsim argv`` in process; assert the exit code and one error line; return it."""
    capsys.readouterr()
    if code == 2:  # argparse's usage error
        with pytest.raises(SystemExit) as exit_info:
            main(argv)
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert "Traceback" not in err
        return err.strip().splitlines()[-1]
    assert main(argv) == code
    return one_error_line(capsys.readouterr().err)


# -- the boundary --------------------------------------------------------------------------
def _raising(exc: BaseException):  # type: ignore[no-untyped-def]
    def run(_args: object) -> int:
        raise exc

    return run


def test_an_unexpected_exception_is_one_line_with_its_type_and_the_debug_hint(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import espsim.hil.commands.dbc_table as command

    monkeypatch.setattr(command, "run", _raising(RuntimeError("boom")))
    line = fail(["dbc"], capsys)
    assert "RuntimeError: boom" in line and "--debug" in line
    with pytest.raises(RuntimeError, match="boom"):
        main(["--debug", "dbc"])


def test_a_broken_bus_socket_is_an_error_not_a_quiet_exit(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """A BrokenPipeError from a real socket whose peer went away (the bus server died) while
    standard output is fine: exit 1 and a message, not the quiet exit of `espsim dbc | head`."""
    import espsim.hil.commands.ecu as command

    def run(_args: object) -> int:
        ours, theirs = socket.socketpair()
        theirs.close()
        with ours:
            for _ in range(100):
                ours.send(b"< send vcan0 0B0 1 00 >")
        return 0

    monkeypatch.setattr(command, "run", run)
    line = fail(["ecu"], capsys)
    assert "lost the bus connection" in line
    for exc in (ConnectionResetError(104, "Connection reset by peer"), ConnectionRefusedError()):
        monkeypatch.setattr(command, "run", _raising(exc))
        assert "bus" in fail(["ecu"], capsys)


def test_python_cans_receive_failure_is_one_line_without_its_traceback(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """python-can's socketcand client raises ``CanError(f"Failed to receive: {exc}
    {traceback.format_exc()}") from exc``: a reset connection is a lost bus, and no other
    receive failure lets the embedded traceback through (it did, CI of 4ff9d9d)."""
    import traceback

    import can

    import espsim.hil.commands.ecu as command

    def receive_failure(cause: Exception) -> can.CanError:
        try:
            raise cause
        except Exception as exc:  # the way python-can builds it (raise ... from exc)
            failure = can.CanError(f"Failed to receive: {exc}  {traceback.format_exc()}")
            failure.__cause__ = exc
            return failure

    reset = receive_failure(ConnectionResetError(104, "Connection reset by peer"))
    monkeypatch.setattr(command, "run", _raising(reset))
    line = fail(["ecu"], capsys)
    assert "lost the bus connection (Connection reset by peer)" in line, line
    monkeypatch.setattr(command, "run", _raising(receive_failure(ValueError("bad frame"))))
    line = fail(["ecu"], capsys)
    assert line.startswith("espsim: error: CAN bus: Failed to receive: bad frame;"), line


def test_output_to_a_closed_pipe_is_quiet() -> None:
    """`espsim dbc --json | head -c0`: the reader has gone before espsim writes."""
    child = subprocess.Popen(
        [*ESPSIM, "dbc", "--json"], stdout=subprocess.PIPE, stderr=subprocess.PIPE
    )
    assert child.stdout is not None and child.stderr is not None
    child.stdout.close()  # before the child has imported anything
    err = child.stderr.read().decode()
    assert child.wait(timeout=60) == 0
    assert err == ""


def test_the_console_script_prints_one_line_and_exits_1(tmp_path: Path) -> None:
    bad = tmp_path / "car.toml"
    bad.write_bytes(b"\x00\x01binary")
    done = subprocess.run(
        [*ESPSIM, "analyze", "--vehicle", str(bad)], capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 1
    assert one_error_line(done.stderr).startswith(f"espsim: error: {bad}: binary data")
    assert done.stderr.count("\n") == 1


# -- parameter files ----------------------------------------------------------------------
BAD_FILES = {
    "binary": (b"\x7fELF\x02\x01\x01\x00\x00\x00", "binary data (a NUL byte"),
    "latin-1": ('description = "Fahrzeug für Tests"\n'.encode("latin-1"), "not UTF-8 text"),
    "utf-16": ('description = "x"\n'.encode("utf-16"), "is UTF-16 text"),
    "not toml": (b"this is = = not toml\n", "not valid TOML"),
    "too big": (b"# " + b"x" * (1 << 20) + b"\n", "larger than a parameter file may be"),
}
LOADERS = {
    "vehicle": ["analyze", "--vehicle"],
    "calibration": ["calibrate", "--calibration"],
    "scenario": ["run", "--lockstep", "--no-plot", "--scenario"],
}


@pytest.mark.parametrize("loader", LOADERS)
@pytest.mark.parametrize("kind", BAD_FILES)
def test_a_bad_parameter_file_is_named_with_what_is_wrong(
    loader: str, kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    content, problem = BAD_FILES[kind]
    path = tmp_path / "bad.toml"
    path.write_bytes(content)
    line = fail([*LOADERS[loader], str(path), *_out(loader, tmp_path)], capsys)
    assert line.startswith(f"espsim: error: {path}: ") and problem in line


@pytest.mark.parametrize("loader", LOADERS)
@pytest.mark.parametrize("kind", ["directory", "missing", "device"])
def test_a_parameter_path_that_is_no_file_is_named(
    loader: str, kind: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = {"directory": tmp_path, "missing": tmp_path / "no.toml", "device": Path("/dev/zero")}
    expected = {"directory": "is a directory", "missing": "no such", "device": "not a regular"}
    line = fail([*LOADERS[loader], str(path[kind]), *_out(loader, tmp_path)], capsys)
    assert str(path[kind]) in line and expected[kind] in line


def test_an_unreadable_parameter_file_says_permission_denied(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """chmod 000 (as root, which reads anyway, the open is made to fail as it would)."""
    path = tmp_path / "car.toml"
    path.write_text("x = 1\n")
    path.chmod(0)
    if os.geteuid() == 0:
        real_open = Path.open

        def denied(self: Path, *args: object, **kwargs: object):  # type: ignore[no-untyped-def]
            if self == path:
                raise PermissionError(13, "Permission denied", str(self))
            return real_open(self, *args, **kwargs)  # type: ignore[arg-type]

        monkeypatch.setattr(Path, "open", denied)
    line = fail(["analyze", "--vehicle", str(path)], capsys)
    assert f"{path}: cannot read: permission denied" in line


def test_the_fmu_map_and_tire_readers_name_bad_files(tmp_path: Path) -> None:
    from espsim.dbc.paramfile import read_toml
    from espsim.plant.tires import TirError
    from espsim.plant.tires.tir import read_tir

    utf16 = tmp_path / "map.toml"
    utf16.write_bytes("[inputs]\n".encode("utf-16"))
    with pytest.raises(EspsimError, match=r"map\.toml: is UTF-16"):
        read_toml(utf16)  # the reader of hil/fmi/fmu_map.py's load_map
    for path in (tmp_path, Path("/dev/zero")):
        with pytest.raises(TirError, match="not a regular file"):
            read_tir(path)


def _out(loader: str, tmp_path: Path) -> list[str]:
    return ["--out", str(tmp_path / "out")] if loader == "scenario" else []


# -- dump --file -----------------------------------------------------------------------------
LOG_FORMATS = (".log", ".asc", ".blf", ".csv", ".trc", ".db")
FRAMES = 200


@pytest.fixture(scope="module")
def good_logs(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A log of 200 frames in every format python-can writes here."""
    import can

    folder = tmp_path_factory.mktemp("logs")
    logs = {}
    for ext in LOG_FORMATS:
        path = folder / f"good{ext}"
        with can.Logger(str(path)) as writer:
            for i in range(FRAMES):
                data = bytes([i % 256] * 8)
                msg = can.Message(timestamp=i * 0.01, arbitration_id=0x100 + i % 5, data=data)
                writer.on_message_received(msg)
        logs[ext] = path
    return logs


@pytest.mark.parametrize("damage", ["truncated", "garbage", "empty"])
@pytest.mark.parametrize("ext", LOG_FORMATS)
def test_dump_of_a_damaged_log_names_the_file_or_shows_what_is_there(
    ext: str,
    damage: str,
    good_logs: dict[str, Path],
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    """Truncated, garbage or empty: exit 1 with one line naming the file and the frame where
    reading stopped, or (readers that stop quietly at a cut: asc, blf, trc) exit 0 with fewer
    frames than the whole log; never a traceback."""
    import random

    raw = good_logs[ext].read_bytes()
    rng = random.Random(7)
    content = {
        "truncated": raw[: len(raw) // 2 + 7],
        "garbage": bytes(rng.randrange(256) for _ in range(5000)),
        "empty": b"",
    }[damage]
    path = tmp_path / f"{damage}{ext}"
    path.write_bytes(content)
    capsys.readouterr()
    code = main(["dump", "--file", str(path), "--raw"])
    out, err = capsys.readouterr()
    assert "Traceback" not in err
    shown = len(out.splitlines())
    assert shown < FRAMES
    if code == 1:
        line = one_error_line(err)
        assert line.startswith(f"espsim: error: {path}: not a valid {ext} log ")
        assert f"at frame {shown + 1}" in line or (shown == 0 and "at its start" in line)
    else:
        assert code == 0 and damage != "garbage"


@pytest.mark.parametrize(
    ("name", "problem"),
    [("log.txt", "unknown log format '.txt'"), ("missing.log", "no such file"), ("", "directory")],
)
def test_dump_names_a_log_it_cannot_open(
    name: str, problem: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / name
    if name == "log.txt":
        path.write_text("(0.0) vcan0 0B0#00\n")
    line = fail(["dump", "--file", str(path)], capsys)
    assert str(path) in line and problem in line


def test_dump_count_zero_is_refused(capsys: pytest.CaptureFixture[str]) -> None:
    assert "-n/--count: 0 is outside 1–" in fail(["dump", "-n", "0", "--file", "x.log"], capsys, 2)


# -- espsim bus ------------------------------------------------------------------------------
@pytest.mark.parametrize(
    ("argv", "problem"),
    [
        (["--port", "-1"], "argument --port: -1 is outside 0–65535"),
        (["--port", "65536"], "argument --port: 65536 is outside 0–65535"),
        (["--bitrate", "-5"], "argument --bitrate: -5 is outside 10000–1000000 bit/s"),
        (["--error-rate", "1"], "argument --error-rate: 1 is outside [0, 1)"),
        (["--stats-interval", "1e-9"], "argument --stats-interval: 1e-9 is outside 0 or"),
    ],
)
def test_bus_options_out_of_range_are_usage_errors(
    argv: list[str], problem: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert problem in fail(["bus", *argv], capsys, 2)


def test_bus_refuses_ipv6_and_unknown_hosts(capsys: pytest.CaptureFixture[str]) -> None:
    """python-can's socketcand client connects over IPv4 only, so the server does too."""
    assert "::1 is an IPv6 address" in fail(["bus", "--host", "::1"], capsys)
    assert "not an IPv4 address or a known host" in fail(["bus", "--host", "no.invalid"], capsys)


def test_bus_on_a_port_in_use_says_so(capsys: pytest.CaptureFixture[str]) -> None:
    with socket.create_server(("127.0.0.1", 0)) as taken:
        port = taken.getsockname()[1]
        line = fail(["bus", "--port", str(port)], capsys)
    assert f"127.0.0.1:{port}: the port is in use" in line


@pytest.mark.skipif(os.geteuid() == 0, reason="root may bind ports below 1024")
def test_bus_on_a_privileged_port_says_it_needs_root(capsys: pytest.CaptureFixture[str]) -> None:
    line = fail(["bus", "--port", "80"], capsys)
    assert "below 1024, which needs root" in line


def test_the_privileged_port_message(monkeypatch: pytest.MonkeyPatch) -> None:
    """The message of EACCES (tested directly as well: these tests may run as root)."""
    import errno

    from espsim.hil.commands.bus import bind_problem

    text = bind_problem(PermissionError(errno.EACCES, "Permission denied"), 80)
    assert "port 80 is below 1024, which needs root" in text
