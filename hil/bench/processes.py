"""Real-time benchmark over the bus server with separate processes: repeated ``espsim run``s,
their reaction latency, transmit jitter and frame loss from the recorded bus logs (bus-server
timestamps), beside the machine's own timer floor measured during each run."""

from __future__ import annotations

import json
import subprocess
import tempfile
from pathlib import Path
from typing import Any, TypedDict, final

import numpy as np

from espsim.dbc import Codec
from espsim.hil.bench.report import ProcessesError, ProcessesReport
from espsim.hil.bench.stats import stats
from espsim.hil.bench.timer_floor import lateness_in_window, sleep_loop, timer_floor
from espsim.hil.loop.processes import ESPSIM_COMMAND

ESPSIM = ESPSIM_COMMAND


@final
class ProcessRun(TypedDict):
    """One ``espsim run``: sensor-to-brake-request latencies (s), each message's deviations from
    its DBC cycle (s), frames lost per message, the run's JSON report, and the lateness (s) of
    the sleep loop's wake-ups between the run's first and last frame."""

    latencies: list[float]
    deviations: dict[str, list[float]]
    lost: dict[str, int]
    report: Any  # ``espsim run --json``, parsed
    floor_lateness: list[float]


def processes(
    seconds: float, repeats: int = 1, ecu: str = "espsim"
) -> ProcessesReport | ProcessesError:
    """``repeats`` runs of ``espsim run`` in real time; latency, jitter and loss from their
    recorded bus logs (bus-server timestamps), pooled over the runs and per run; the timer
    floor (a 1 ms sleep loop in a process of its own during each run) and each message's
    jitter p99 above the floor's p99 (ms)."""
    runs: list[ProcessRun] = []
    for _ in range(repeats):
        run = _process_run(seconds, ecu)
        if "error" in run:
            return run
        runs.append(run)
    latencies = [x for r in runs for x in r["latencies"]]
    jitter = {}
    for name in runs[0]["deviations"]:
        pooled = [x for r in runs for x in r["deviations"][name]]
        jitter[name] = stats(pooled, 1000.0)
    worst_per_run = [
        max(stats(d, 1000.0)["p99"] or 0.0 for d in r["deviations"].values()) for r in runs
    ]
    lost: dict[str, int] = {}
    for r in runs:
        for name, n in r["lost"].items():
            lost[name] = lost.get(name, 0) + n
    floor = timer_floor([r["floor_lateness"] for r in runs])
    return {
        "runs": repeats,
        "seconds_per_run": seconds,
        "reaction_latency_ms": stats(latencies, 1000.0),
        "reaction_latency_p99_per_run_ms": [stats(r["latencies"], 1000.0)["p99"] for r in runs],
        "transmit_jitter_ms": jitter,
        "transmit_jitter_p99_worst_ms": max(
            (j["p99"] for j in jitter.values() if j["p99"] is not None), default=None
        ),
        "transmit_jitter_p99_worst_per_run_ms": worst_per_run,
        "frames_lost": lost,
        "ecu_cycle_ms": [r["report"]["ecu"]["cycle_ms"] for r in runs],
        "deadline_overruns": sum(r["report"]["ecu"]["deadline_overruns"] or 0 for r in runs),
        "real_time_factor": [r["report"]["real_time_factor"] for r in runs],
        "timer_floor": floor,
        "transmit_jitter_p99_above_floor_ms": {
            name: above_floor(j["p99"], floor["lateness_ms"]["p99"]) for name, j in jitter.items()
        },
    }


def above_floor(jitter_p99_ms: float | None, floor_p99_ms: float | None) -> float | None:
    """A message's jitter p99 minus the timer floor's p99 (ms); None without either."""
    if jitter_p99_ms is None or floor_p99_ms is None:
        return None
    return jitter_p99_ms - floor_p99_ms


def _process_run(seconds: float, ecu: str) -> ProcessRun | ProcessesError:
    """One ``espsim run`` with the sleep loop running beside it."""
    from espsim.hil.report.trace import Trace

    out_dir = Path(_tmpdir()) / "run"
    with sleep_loop() as floor:
        result = subprocess.run(
            [
                *ESPSIM,
                "run",
                "--duration",
                str(seconds),
                "--out",
                str(out_dir),
                "--json",
                "--no-plot",
                "--ecu",
                ecu,
            ],
            capture_output=True,
            text=True,
            timeout=seconds + 120,
            check=False,
        )
    if result.returncode != 0:
        return {"error": result.stderr.strip().splitlines()[-1:]}
    report = json.loads(result.stdout)
    import can

    codec = Codec()
    trace = Trace(codec)
    with can.LogReader(report["log"]) as reader:
        trace.extend(reader)
    deviations = {}
    window = [np.inf, -np.inf]
    for spec in codec.network.messages:
        t = trace.times(spec.name)
        if t.size:
            window = [min(window[0], t[0]), max(window[1], t[-1])]
        if t.size > 2 and spec.cycle_time_s:
            deviations[spec.name] = np.abs(np.diff(t) - spec.cycle_time_s).tolist()
    imu = trace.times("IMU_YawRateAccel")
    brake = trace.times("ESP_BrakeRequest")
    before = np.searchsorted(imu, brake) - 1  # the IMU frame each brake request followed
    after_one = before >= 0
    latencies = (brake[after_one] - imu[before[after_one]]).tolist()
    lost = {k: v["lost"] + v["missing"] for k, v in report["frames"].items()}
    return {
        "latencies": latencies,
        "deviations": deviations,
        "lost": lost,
        "report": report,
        "floor_lateness": lateness_in_window(floor, float(window[0]), float(window[1])),
    }


_TMP: list[tempfile.TemporaryDirectory[str]] = []


def _tmpdir() -> str:
    tmp = tempfile.TemporaryDirectory(prefix="espsim-bench-")
    _TMP.append(tmp)
    return tmp.name
