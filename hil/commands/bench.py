"""``espsim bench``: real-time factor, ECU compute, latency, jitter, loss, bus throughput."""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from typing import Any

TARGETS = {
    "lockstep real-time factor (sine with dwell, one core)": ">= 50x",
    "ECU 10 ms task compute, p99": "<= 1 ms",
    "reaction latency over the bus server, p99": "<= 2 ms",
    "periodic transmit jitter, p99": "<= 1 ms",
    "frame loss at 4 500 frames/s": "0",
    "bus server, 2 clients, 8-byte frames": ">= 100 000 frames/s",
}


DESCRIPTION = (
    "Benchmarks, each as median and p99 over repeated runs: lockstep real-time "
    "factor (with its breakdown and a no-CAN baseline), ECU cycle compute time, reaction "
    "latency, transmit jitter and frame loss over the bus server with separate processes, "
    "and bus-server throughput against offered load beside python-can's virtual bus."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim bench``."""
    parser.add_argument("--quick", action="store_true", help="short version (about 1 min)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.hil.bench import benchmarks as bench

    quick = args.quick
    steps: list[tuple[str, Callable[[], Any]]] = [
        ("lockstep", lambda: bench.lockstep(2 if quick else 5)),
        ("processes", lambda: bench.processes(3.0 if quick else 10.0, 1 if quick else 3)),
        (
            "bus_server",
            lambda: bench.bus_server(
                20_000 if quick else 100_000, [1000.0, 4500.0, 10_000.0, 50_000.0]
            ),
        ),
        ("loss_at_4500_fps", lambda: bench.loss_at_capacity(5.0 if quick else 60.0)),
    ]
    from espsim.dbc.pure_python import build_info

    report: dict[str, Any] = {"quick": quick, "build": build_info()}
    for name, step in steps:
        print(f"espsim bench: {name} ...", file=sys.stderr, flush=True)
        report[name] = step()
    report["targets"] = summary(report)
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        print_table(report)
    return 0


def summary(r: dict[str, Any]) -> list[dict[str, Any]]:
    lock, proc, srv = r["lockstep"], r["processes"], r["bus_server"]
    fastest = [
        x["frames_per_s"]
        for x in srv["bus_server_2_clients"]
        if x["offered_frames_per_s"] == "as fast as possible"
    ]
    rows: list[tuple[Any, str, Callable[[Any], bool], str]] = [
        (lock["real_time_factor_inproc"]["median"], ">= 50", lambda v: v >= 50, "x"),
        (lock["ecu_cycle_ms"]["p99"], "<= 1", lambda v: v <= 1.0, "ms"),
        (proc.get("reaction_latency_ms", {}).get("p99"), "<= 2", lambda v: v <= 2.0, "ms"),
        (proc.get("transmit_jitter_p99_worst_ms"), "<= 1", lambda v: v <= 1.0, "ms"),
        (r["loss_at_4500_fps"]["lost"], "0", lambda v: v == 0, "frames"),
        (fastest[0] if fastest else None, ">= 100000", lambda v: v >= 100_000, "frames/s"),
    ]
    out = []
    for (value, target, ok, unit), name in zip(rows, TARGETS, strict=True):
        out.append(
            {
                "figure": name,
                "measured": value,
                "unit": unit,
                "target": target,
                "met": None if value is None else bool(ok(value)),
            }
        )
    return out


def print_table(r: dict[str, Any]) -> None:
    build = r["build"]
    print(
        f"build: {build['compiled_modules_installed']} modules compiled with mypyc"
        if build["compiled"]
        else "build: pure Python" + (" (ESPSIM_PURE_PYTHON)" if build["pure_python_forced"] else "")
    )
    print(f"{'figure':<55} {'measured':>14}  {'target':<20} met")
    for row in r["targets"]:
        v = row["measured"]
        text = "-" if v is None else (f"{v:,.3f}" if isinstance(v, float) else f"{v:,}")
        print(
            f"{row['figure']:<55} {text:>10} {row['unit']:<6} {row['target']:<20} "
            f"{'yes' if row['met'] else 'no' if row['met'] is not None else '-'}"
        )
    lock = r["lockstep"]
    print()
    print(
        "lockstep real-time factor (median / p99 of runs): "
        + ", ".join(
            f"{k.removeprefix('real_time_factor_')} {v['median']:.1f}x"
            for k, v in lock.items()
            if k.startswith("real_time_factor_")
        )
    )
    print(f"no-CAN direct calls / CAN lockstep: {lock['bus_cost_ratio']:.2f}")
    kf, fp = lock["ecu_cycle_ms"], lock["ecu_cycle_ms_filterpy_kf"]
    print(
        f"ECU cycle, Kalman filter in plain floats: median {kf['median']:.3f} ms, p99 "
        f"{kf['p99']:.3f} ms; run by filterpy: median {fp['median']:.3f} ms, p99 {fp['p99']:.3f} ms"
    )
    if "compiled_speedup" in lock:
        pure = lock["ecu_cycle_ms_pure_python"]
        print(
            f"compiled / pure Python: {lock['compiled_speedup']:.2f}x the real-time factor; "
            f"pure-Python ECU cycle median {pure['median']:.3f} ms, p99 {pure['p99']:.3f} ms"
        )
    b = lock["breakdown_s_per_simulated_s"]
    print(
        f"per simulated second, {lock['breakdown_build']}: "
        + ", ".join(f"{k} {v * 1000:.1f} ms" for k, v in b.items())
    )
    print()
    for x in r["bus_server"]["bus_server_2_clients"]:
        fps = x["frames_per_s"]
        print(
            f"bus server, offered {x['offered_frames_per_s']}: received {x['received']} of "
            f"{x['sent']}, {fps:,.0f} frames/s, latency median "
            f"{x['latency_ms']['median']:.3f} ms, p99 {x['latency_ms']['p99']:.3f} ms"
            if fps
            else f"bus server, offered {x['offered_frames_per_s']}: {x}"
        )
    v = r["bus_server"]["python_can_virtual_baseline"]
    print(
        f"python-can virtual bus (in-process baseline): {v['frames_per_s']:,.0f} frames/s, "
        f"latency median {v['latency_ms_median']:.3f} ms, p99 {v['latency_ms_p99']:.3f} ms"
    )
    p = r["processes"]
    if "error" in p:
        print(f"processes: {p['error']}")
        return
    print()
    print(
        f"real time, {p['runs']} runs of {p['seconds_per_run']:g} s: reaction latency p99 per run "
        + ", ".join(f"{x:.2f}" for x in p["reaction_latency_p99_per_run_ms"])
        + " ms; worst transmit jitter p99 per run "
        + ", ".join(f"{x:.2f}" for x in p["transmit_jitter_p99_worst_per_run_ms"])
        + f" ms; frames lost {sum(p['frames_lost'].values())}"
    )
    for name, j in p["transmit_jitter_ms"].items():
        print(f"  {name:<20} jitter median {j['median']:.3f} ms, p99 {j['p99']:.3f} ms")
