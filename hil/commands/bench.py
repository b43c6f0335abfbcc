"""``espsim bench``: real-time factor, ECU compute, latency, jitter, loss, bus throughput."""

from __future__ import annotations

import argparse
import json
import sys
from typing import TYPE_CHECKING, cast

from espsim.hil.commands.options import add_ecu_argument

if TYPE_CHECKING:
    from espsim.hil.bench.report import BenchReport
    from espsim.hil.bench.stats import Stats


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
    add_ecu_argument(parser)
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.ecu.plugins import ECUS, validate
    from espsim.hil.bench.suite import run_benchmarks

    validate(ECUS, args.ecu)

    def progress(name: str) -> None:
        print(f"espsim bench: {name} ...", file=sys.stderr, flush=True)

    report = run_benchmarks(args.quick, progress, args.ecu)
    if args.json:
        print(json.dumps(report, indent=2, default=str))
    else:
        print_table(report)
    return 0


def print_table(r: BenchReport) -> None:
    """The targets' table, then the figures behind them."""
    build = r["build"]
    print(
        f"build: {build['compiled_modules_installed']} modules compiled with mypyc"
        if build["compiled"]
        else "build: pure Python" + (" (ESPSIM_PURE_PYTHON)" if build["pure_python_forced"] else "")
    )
    print(f"ECU: {r.get('ecu', 'espsim')}")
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
            f"{k.removeprefix('real_time_factor_')} {cast('Stats', v)['median']:.1f}x"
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
    base = r["bus_server"]["python_can_virtual_baseline"]
    print(
        f"python-can virtual bus (in-process baseline): {base['frames_per_s']:,.0f} frames/s, "
        f"latency median {base['latency_ms_median']:.3f} ms, p99 {base['latency_ms_p99']:.3f} ms"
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
    floor = p.get("timer_floor")
    if floor is not None:
        lateness = floor["lateness_ms"]
        print(
            f"timer floor, a bare {floor['sleep_ms']:g} ms sleep loop in a process of its own "
            f"during the runs: lateness median {_ms(lateness['median'])} ms, p99 "
            f"{_ms(lateness['p99'])} ms (p99 per run "
            + ", ".join(_ms(x, 2) for x in floor["lateness_p99_per_run_ms"])
            + " ms)"
        )
    above = p.get("transmit_jitter_p99_above_floor_ms", {})
    for name, j in p["transmit_jitter_ms"].items():
        beside = above.get(name)
        print(
            f"  {name:<20} jitter median {j['median']:.3f} ms, p99 {j['p99']:.3f} ms"
            + ("" if beside is None else f", {beside:+.3f} ms against the floor's p99")
        )


def _ms(value: float | None, digits: int = 3) -> str:
    """``value`` with ``digits`` decimals, or "-" when it was not measured."""
    return "-" if value is None else f"{value:.{digits}f}"
