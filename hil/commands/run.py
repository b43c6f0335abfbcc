"""``espsim run``: run a scenario with the plant and the ECU, then report."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from espsim.hil.report.metrics import RunReport

from espsim.dbc.limits import (
    MAX_LOCKSTEP_DURATION_S,
    MAX_REALTIME_DURATION_S,
    MAX_TRACE_DURATION_S,
    MIN_RUN_DURATION_S,
)
from espsim.hil.commands.options import (
    Range,
    add_auth_argument,
    add_bus_arguments,
    add_ecu_argument,
    add_no_esp_argument,
    add_scenario_arguments,
    ranged,
)
from espsim.hil.fmi.options import add_fmu_arguments, ecu_fmu_from_args

RUN_DURATION_RANGE = Range(MIN_RUN_DURATION_S, MAX_LOCKSTEP_DURATION_S, "s")
"""``espsim run --duration``: the longest of its modes; each mode checks its own limit."""

DESCRIPTION = (
    "Run a scenario: by default the bus server, the plant process and the ECU "
    "process, in real time; --lockstep runs the same nodes in one process on a stepped "
    "clock. Writes the bus log, the metrics (JSON) and a PNG report to --out."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim run``."""
    add_scenario_arguments(
        parser,
        duration_range=RUN_DURATION_RANGE,
        duration_help=f"simulated seconds (default: the scenario's; real time at most "
        f"{MAX_REALTIME_DURATION_S:g} s; --lockstep at most {MAX_TRACE_DURATION_S:g} s, a soak "
        f"scenario {MAX_LOCKSTEP_DURATION_S:g} s)",
    )
    add_no_esp_argument(
        parser,
        "ESP switched off: in lockstep the ECU runs in state Off, in real time the plant "
        "runs without an ECU process",
    )
    add_ecu_argument(parser, external=True)
    add_fmu_arguments(parser)
    parser.add_argument(
        "--ecu-command",
        metavar="CMD",
        help="run your ECU: start CMD (split like a shell line) once the bus is up; the "
        "argument {bus} becomes python-can's bus arguments (-i ... -c ... --bus-kwargs ...), "
        "and CAN_INTERFACE, CAN_CHANNEL, CAN_CONFIG name the bus too; real time only",
    )
    parser.add_argument(
        "--ecu-wait",
        default=30.0,
        metavar="S",
        **ranged(
            Range(0.1, 600.0, "s"),
            "with --ecu external or --ecu-command: how long to wait for the ECU's first "
            "ESP_BrakeRequest (default: %(default)g s)",
        ),
    )
    parser.add_argument(
        "--lockstep", action="store_true", help="one process, stepped clock: fast and deterministic"
    )
    parser.add_argument(
        "--lockstep-bus",
        choices=("inproc", "virtual"),
        default="inproc",
        help="the in-process bus of --lockstep: espsim's copy-free one (default: "
        "%(default)s) or python-can's virtual bus",
    )
    parser.add_argument(
        "--out",
        type=Path,
        default=Path("out"),
        metavar="DIR",
        help="output folder for log, metrics and report (default: %(default)s)",
    )
    parser.add_argument(
        "--log",
        type=Path,
        metavar="FILE",
        help="bus log; the extension picks the format: .log (candump -L), .asc, "
        ".blf, .mf4, .csv, ... (default: DIR/<scenario>.log)",
    )
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG report")
    parser.add_argument("--json", action="store_true", help="print the metrics as JSON")
    add_auth_argument(parser, "the ECU authenticates, the HCU and the EMS verify")
    add_bus_arguments(parser, group_title="bus (default: start the built-in bus server)")
    parser.set_defaults(func=run)


def build_config(args: argparse.Namespace) -> Any:
    from espsim.dbc.errors import ParameterError
    from espsim.hil.loop.external import check_command
    from espsim.hil.loop.rig import resolve
    from espsim.hil.loop.run import RunConfig

    setup = resolve(
        args.scenario,
        args.vehicle,
        args.calibration,
        mu=args.mu,
        ecu=args.ecu,
        ecu_fmu=ecu_fmu_from_args(args),
        auth_key=getattr(args, "auth_key", None),
    )
    duration = args.duration if args.duration is not None else setup.scenario.duration_s
    lockstep = getattr(args, "lockstep", False)
    limit = MAX_REALTIME_DURATION_S
    if lockstep:
        limit = MAX_LOCKSTEP_DURATION_S if setup.scenario.kind.streaming else MAX_TRACE_DURATION_S
    if duration > limit:
        where = "--duration" if args.duration is not None else str(setup.scenario.path)
        if not lockstep:
            why = "a real-time run lasts"
        elif setup.scenario.kind.streaming:
            why = "--lockstep runs"
        else:  # its trace is kept in memory
            why = f"--lockstep runs {setup.scenario.name!r} (it keeps its whole trace)"
        raise ParameterError(where, "", f"{duration:g} s: {why} at most {limit:g} s")
    out: Path = args.out
    log = args.log if args.log is not None else out / f"{setup.scenario.name}.log"
    return RunConfig(
        setup.scenario,
        setup.vehicle,
        setup.calibration,
        esp=not args.no_esp,
        seed=args.seed,
        ecu=setup.ecu,
        ecu_fmu=setup.ecu_fmu,
        auth_key=setup.auth_key,
        duration_s=args.duration,
        log_path=log,
        scenario_ref=args.scenario,
        vehicle_ref=args.vehicle,
        # the child ECU loads what the user named, or the default named like the vehicle
        calibration_ref=args.calibration or setup.calibration.name,
        bus=getattr(args, "lockstep_bus", "inproc"),
        ecu_command=tuple(check_command(args.ecu_command)) if args.ecu_command else None,
        ecu_wait_s=args.ecu_wait,
    )


def run(args: argparse.Namespace) -> int:
    """SIGINT, SIGTERM and SIGHUP stop the run alike: what ran so far is reported and kept,
    the exit code is 128 + the signal (:mod:`espsim.hil.loop.interrupt`)."""
    from espsim.hil.loop.interrupt import RunInterrupted, StopSignals

    with StopSignals().installed() as signals:
        try:
            return _run(args, signals)
        except RunInterrupted as exc:  # before the run was under way: nothing to report
            print(f"espsim: interrupted by {exc.name}", file=sys.stderr)
            return exc.exit_code


def _run(args: argparse.Namespace, signals: Any) -> int:
    import signal

    from espsim.hil.loop.run import run_lockstep
    from espsim.hil.report.metrics import metrics
    from espsim.hil.report.outputs import check_outputs

    check_external(args)
    cfg = build_config(args)
    out: Path = args.out
    check_outputs(out, cfg.log_path)  # before anything starts
    if args.lockstep:
        result = run_lockstep(cfg, signals)
    else:
        from espsim.hil.loop.processes import run_processes

        result = run_processes(cfg, check_process_bus(bus_config(args)), signals)
    report = metrics(cfg, result)
    report["log"] = str(cfg.log_path)
    if result.interrupted:
        report["interrupted"] = result.interrupted
    errors = [result.error] if result.error else []
    json_path = out / f"{cfg.scenario.name}.json"
    if not args.no_plot:
        verdict = report["verdict"] or "-"
        title = (
            f"{cfg.scenario.description} — {cfg.vehicle.name}, μ {report['mu']:g}, "
            f"ESP {'on' if cfg.esp else 'off'}, {result.mode}: {verdict}"
        )
        png = out / f"{cfg.scenario.name}.png"
        try:
            report["report"] = str(plot_report(result, title, png))
        except OSError as exc:  # a full disk: the metrics are still written if they can be
            errors.append(f"{png}: cannot write the report: {exc.strerror or exc}")
    if errors:
        report["error"] = "; ".join(errors)
    report["metrics_file"] = str(json_path)
    try:
        json_path.write_text(json.dumps(report, indent=2) + "\n")
    except OSError as exc:
        errors.append(f"{json_path}: cannot write the metrics: {exc.strerror or exc}")
    if args.json:
        print(json.dumps(report, indent=2))
    else:
        print_summary(report)
    for error in errors:
        print(f"espsim: error: {error}", file=sys.stderr)
    if result.interrupted:
        print(f"espsim: interrupted by {result.interrupted}", file=sys.stderr)
        return 128 + signal.Signals[result.interrupted].value
    if errors:
        return 1
    return 0 if report["ecu"]["fault"] is None else 1


def plot_report(result: Any, title: str, png: Path) -> Path:
    """The PNG report: the whole trace's, or a streaming run's (downsampled, event windows)."""
    from espsim.hil.report.stream import StreamTrace

    if isinstance(result.trace, StreamTrace):
        from espsim.hil.report.stream_plots import plot_stream

        return plot_stream(result.trace, title, png)
    from espsim.hil.report.plots import plot_run

    return plot_run(result.trace, result.truth, title, png)


def check_process_bus(config: dict[str, Any] | None) -> dict[str, Any] | None:
    """A bus the run's processes can share, checked before they start: not python-can's
    in-process ``virtual`` bus, and a socketcand server that answers (at once, not after
    python-can's 10 s of retries)."""
    from espsim.dbc.errors import ParameterError
    from espsim.hil.bus.opening import probe_socketcand

    if config is None:
        return None
    if config.get("interface") == "virtual":
        raise ParameterError(
            "-i virtual",
            "",
            "python-can's virtual bus lives inside one process, so the plant and ECU "
            "processes cannot share it; drop -i (espsim run starts its bus server), name "
            "another bus (-i socketcand ..., -i socketcan -c vcan0) or use --lockstep",
        )
    if config.get("interface") == "socketcand" and "host" in config:
        probe_socketcand(str(config["host"]), int(config.get("port", 29536)))
    return config


def check_external(args: argparse.Namespace) -> None:
    """``--ecu external`` and ``--ecu-command``: real time, with the ESP on, one ECU; with
    ``--ecu-command`` the ECU is named ``external``."""
    from espsim.dbc.errors import ParameterError
    from espsim.hil.loop.rig import DEFAULT_ECU, EXTERNAL_ECU

    command = args.ecu_command is not None
    if command and args.ecu not in (DEFAULT_ECU, EXTERNAL_ECU):
        raise ParameterError("--ecu-command", "", f"your command is the ECU; drop --ecu {args.ecu}")
    if not command and args.ecu != EXTERNAL_ECU:
        return
    option = "--ecu-command" if command else "--ecu external"
    if args.lockstep:
        raise ParameterError(
            option,
            "",
            "--lockstep steps every node in this process on a simulated clock; an external "
            "ECU runs in its own process on the wall clock (drop --lockstep)",
        )
    if args.no_esp:
        raise ParameterError(option, "", "--no-esp runs the car without an ECU (drop one)")
    if not args.ecu_wait > 0:
        raise ParameterError("--ecu-wait", "", f"{args.ecu_wait!r} must be > 0 s")
    args.ecu = EXTERNAL_ECU


def bus_config(args: argparse.Namespace) -> dict[str, Any] | None:
    """python-can bus settings given on the command line, or None (start the bus server)."""
    from espsim.dbc.errors import ParameterError

    for option, key in (("--timing", "timing"), ("--filter", "can_filters")):
        if getattr(args, key, None) is not None:
            raise ParameterError(
                option,
                "",
                "espsim run cannot pass it to its processes; start espsim plant and "
                "espsim ecu with it yourself",
            )
    keys = ("interface", "channel", "bitrate", "fd", "data_bitrate")
    given = {k: getattr(args, k) for k in keys if getattr(args, k, None) is not None}
    extra = getattr(args, "bus_kwargs", None) or {}
    if not given and not extra:
        return None
    return {**given, **extra}


def print_summary(report: RunReport) -> None:
    w = sys.stdout.write
    w(f"scenario   {report['scenario']} ({report['maneuver']}), {report['mode']}\n")
    w(
        f"vehicle    {report['vehicle']}, mu {report['mu']:g}; ESP "
        f"{'on, calibration ' + report['calibration'] if report['esp'] else 'off'}"
        f", ECU {report['ecu_algorithm']}\n"
    )
    w(f"verdict    {report['verdict'] or '-'}\n\n")
    for key, value in report["metrics"].items():
        text = f"{value:.4g}" if isinstance(value, float) else str(value)
        w(f"  {key:<32} {text}\n")
    w("\n")
    w(f"  {'message':<20} {'sent':>7} {'received':>9} {'lost':>6} {'missing':>8}\n")
    for name, f in report["frames"].items():
        w(f"  {name:<20} {f['sent']:>7} {f['received']:>9} {f['lost']:>6} {f['missing']:>8}\n")
    ecu = report["ecu"]
    if ecu["cycle_ms"] and ecu["cycle_ms"]["median"] is not None:
        c = ecu["cycle_ms"]
        w(
            f"\n  ECU cycle {c['median']:.3f} ms median, {c['p99']:.3f} ms p99, "
            f"{ecu['deadline_overruns']} deadline overruns"
            + (
                f", {ecu['missed_cycles']} missed cycles (longest gap "
                f"{ecu.get('longest_gap_ms', 0.0):.0f} ms)"
                if ecu.get("missed_cycles")
                else ""
            )
            + (
                f", {ecu['wall_overruns']} over the period on the wall clock (virtual time "
                "counts in lockstep)"
                if report["mode"] == "lockstep" and ecu.get("wall_overruns")
                else ""
            )
            + "\n"
        )
    if ecu["dtcs"]:
        w("  DTCs: " + ", ".join(f"{d['code']} {d['text']}" for d in ecu["dtcs"]) + "\n")
    if ecu["fault"]:
        w(f"  ECU FAULT: {ecu['fault']}\n")
    for name, counts in report.get("authentication", {}).items():
        w(f"  authentication {name}: {counts['ok']} ok, {counts['rejected']} rejected")
        shown = ", ".join(
            f"{n} {k}" for k, n in counts.items() if n and k not in ("ok", "rejected")
        )
        w(f" ({shown})\n" if shown else "\n")
    rtf = report["real_time_factor"]
    w(
        f"\n  {report['simulated_time_s']:.2f} s simulated in {report['wall_time_s']:.2f} s wall"
        f" ({rtf:.1f}x real time)\n"
        if rtf
        else "\n"
    )
    w(f"  log {report['log']}\n  metrics {report['metrics_file']}\n")
    if "report" in report:
        w(f"  report {report['report']}\n")
