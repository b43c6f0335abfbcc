"""Benchmarks behind ``espsim bench``: real-time factor, ECU compute, latency, jitter, loss and
bus-server throughput. Not part of the test suite (these machines are noisy)."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import statistics
import struct
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from espsim.dbc import Codec
from espsim.dbc.pure_python import ENVIRONMENT_VARIABLE, build_info
from espsim.ecu.calibration import load_calibration
from espsim.ecu.esp import EspFunction, EspInputs, InputHealth
from espsim.hil.loop.lockstep import virtual_buses
from espsim.hil.loop.processes import ESPSIM_COMMAND
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.scenarios.scenario import load_scenario
from espsim.plant.node import PlantNode
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

ESPSIM = ESPSIM_COMMAND


def stats(values: list[float], scale: float = 1.0) -> dict[str, float | None]:
    """median, p99 and max of ``values`` × ``scale``."""
    if not values:
        return {"median": None, "p99": None, "max": None, "n": 0}
    ordered = sorted(values)
    p99 = ordered[min(len(ordered) - 1, math.ceil(0.99 * len(ordered)) - 1)]
    return {
        "median": statistics.median(ordered) * scale,
        "p99": p99 * scale,
        "max": ordered[-1] * scale,
        "n": len(ordered),
    }


def _swd_config(bus: str) -> RunConfig:
    return RunConfig(
        load_scenario("sine-with-dwell"), load_vehicle("sedan"), load_calibration("sedan"), bus=bus
    )


# -- 1. lockstep --------------------------------------------------------------------------
def breakdown(bus: str = "inproc") -> dict[str, float]:
    """Seconds per simulated second in plant physics, ECU algorithm, codec and bus."""
    from espsim.dbc.receive import Receiver
    from espsim.dbc.transmit import Transmitter

    totals = dict.fromkeys(("plant", "ecu", "codec_encode", "codec_receive", "total"), 0.0)
    cfg = _swd_config(bus)
    patches = [
        (PlantSimulation, "step", "plant"),
        (EspFunction, "step", "ecu"),
        (Transmitter, "encode", "codec_encode"),
        (Receiver, "receive", "codec_receive"),
    ]
    originals = [(cls, name, getattr(cls, name)) for cls, name, _ in patches]
    try:
        for cls, name, key in patches:
            original = getattr(cls, name)

            def make(original: Callable[..., Any], key: str) -> Callable[..., Any]:
                def wrapper(*args: Any, **kwargs: Any) -> Any:
                    start = time.perf_counter()
                    try:
                        return original(*args, **kwargs)
                    finally:
                        totals[key] += time.perf_counter() - start

                return wrapper

            setattr(cls, name, make(original, key))
        result = run_lockstep(cfg)
    finally:
        for cls, name, original in originals:
            setattr(cls, name, original)
    totals["total"] = result.wall_s
    totals["bus_and_rest"] = totals["total"] - sum(
        totals[k] for k in ("plant", "ecu", "codec_encode", "codec_receive")
    )
    return {k: v / result.simulated_s for k, v in totals.items()}


def direct_loop(seconds: float = 6.0) -> float:
    """Real-time factor of plant + ESP function called directly: no codec, no bus."""
    vehicle = load_vehicle("sedan")
    cal = load_calibration("sedan")
    sim = PlantSimulation(vehicle, load_scenario("sine-with-dwell").driver(vehicle))
    esp = EspFunction(cal)
    with virtual_buses(1, kind="inproc") as (bus,):
        sensors = PlantNode(bus, Codec(), sim, seed=0)  # its sensor models, not its bus
    health = InputHealth(0.0, 0.03)
    start = time.perf_counter()
    for k in range(round(seconds / 0.01)):
        now = k * 0.01
        sim.advance_to(now)
        sas = sensors.frame_values("SAS_SteeringAngle", now)
        imu = sensors.frame_values("IMU_YawRateAccel", now)
        wss = sensors.frame_values("WSS_WheelSpeeds", now)
        hcu = sensors.frame_values("HCU_BrakePressure", now)
        out = esp.step(
            now,
            EspInputs(
                sas["SAS_SteeringWheelAngle"],
                sas["SAS_SteeringWheelSpeed"],
                imu["IMU_YawRate"],
                imu["IMU_LatAccel"],
                imu["IMU_LongAccel"],
                tuple(wss[f"WSS_Speed{w}"] for w in ("FL", "FR", "RL", "RR")),  # type: ignore[arg-type]
                tuple(hcu[f"HCU_Pressure{w}"] for w in ("FL", "FR", "RL", "RR")),  # type: ignore[arg-type]
                health,
                health,
                health,
                health,
            ),
        )
        sim.request(now, out.request_active, out.pressures_bar)
    return seconds / (time.perf_counter() - start)


def _lockstep_runs(cfg: RunConfig, repeats: int) -> tuple[list[float], list[float], list[float]]:
    """``repeats`` lockstep runs after one warm-up run: real-time factors of the loop, factors
    with set-up and evaluation, and every ECU cycle's compute time (s). (A process's first run
    is ≈ 25 % slower: caches, first calls; it is what ``espsim run --lockstep`` reports.)"""
    run_lockstep(cfg)
    factors, end_to_end, cycles = [], [], []
    for _ in range(repeats):
        start = time.perf_counter()
        result = run_lockstep(cfg)
        total = time.perf_counter() - start
        factors.append(result.simulated_s / result.wall_s)
        end_to_end.append(result.simulated_s / total)
        cycles.extend(result.ecu_cycle_times_s)
    return factors, end_to_end, cycles


def lockstep(repeats: int) -> dict[str, Any]:
    out: dict[str, Any] = {}
    factors, end_to_end, cycles = _lockstep_runs(_swd_config("inproc"), repeats)
    out["real_time_factor_inproc"] = stats(factors)
    out["real_time_factor_virtual"] = stats(_lockstep_runs(_swd_config("virtual"), repeats)[0])
    out["real_time_factor_inproc_with_setup_and_evaluation"] = stats(end_to_end)
    cfg = _swd_config("inproc")
    estimator = dataclasses.replace(cfg.calibration.estimator, kind="kf-filterpy")
    cfg = dataclasses.replace(
        cfg, calibration=dataclasses.replace(cfg.calibration, estimator=estimator)
    )
    filterpy_factors, _, filterpy_cycles = _lockstep_runs(cfg, repeats)
    out["real_time_factor_inproc_filterpy_kf"] = stats(filterpy_factors)
    direct = [direct_loop() for _ in range(repeats)]
    out["real_time_factor_direct_calls"] = stats(direct)
    out["bus_cost_ratio"] = statistics.median(direct) / out["real_time_factor_inproc"]["median"]
    out["ecu_cycle_ms"] = stats(cycles, 1000.0)
    out["ecu_cycle_ms_filterpy_kf"] = stats(filterpy_cycles, 1000.0)
    if build_info()["compiled"]:
        # compiled methods call each other directly: they can be timed only as sources
        pure = _in_pure_python(f"pure_python_lockstep({repeats})")
        out["real_time_factor_inproc_pure_python"] = pure["real_time_factor_inproc"]
        out["compiled_speedup"] = (
            out["real_time_factor_inproc"]["median"] / pure["real_time_factor_inproc"]["median"]
        )
        out["ecu_cycle_ms_pure_python"] = pure["ecu_cycle_ms"]
        out["breakdown_s_per_simulated_s"] = pure["breakdown_s_per_simulated_s"]
        out["breakdown_build"] = "pure Python (the compiled loop cannot be timed method by method)"
    else:
        out["breakdown_s_per_simulated_s"] = breakdown()
        out["breakdown_build"] = "pure Python"
    return out


def pure_python_lockstep(repeats: int) -> dict[str, Any]:
    """The lockstep factor, ECU cycle times and breakdown of this process's build."""
    factors, _, cycles = _lockstep_runs(_swd_config("inproc"), repeats)
    return {
        "real_time_factor_inproc": stats(factors),
        "ecu_cycle_ms": stats(cycles, 1000.0),
        "breakdown_s_per_simulated_s": breakdown(),
    }


def _in_pure_python(call: str) -> Any:
    """``<call>`` of this module evaluated in a child process that imports espsim's sources."""
    env = {**os.environ, ENVIRONMENT_VARIABLE: "1"}
    code = f"import json; from hil import bench; print(json.dumps(bench.{call}))"
    result = subprocess.run(
        [sys.executable, *ESPSIM_COMMAND[1:-2], "-c", code],
        env=env,
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        raise RuntimeError(f"pure-Python benchmark {call} failed: {result.stderr.strip()}")
    return json.loads(result.stdout.strip().splitlines()[-1])


# -- 2. processes over the bus server -----------------------------------------------------
def processes(seconds: float, repeats: int = 1) -> dict[str, Any]:
    """``repeats`` runs of ``espsim run`` in real time; latency, jitter and loss from their
    recorded bus logs (bus-server timestamps), pooled over the runs and per run."""
    runs = []
    for _ in range(repeats):
        run = _process_run(seconds)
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
    }


def _process_run(seconds: float) -> dict[str, Any]:
    """One ``espsim run``: sensor-to-brake-request latencies (s), per-message deviations from
    the DBC cycle (s), frames lost, and its JSON report."""
    from espsim.hil.report.trace import Trace

    out_dir = Path(_tmpdir()) / "run"
    result = subprocess.run(
        [*ESPSIM, "run", "--duration", str(seconds), "--out", str(out_dir), "--json", "--no-plot"],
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
    for spec in codec.network.messages:
        t = trace.times(spec.name)
        if t.size > 2 and spec.cycle_time_s:
            deviations[spec.name] = np.abs(np.diff(t) - spec.cycle_time_s).tolist()
    imu = trace.times("IMU_YawRateAccel")
    brake = trace.times("ESP_BrakeRequest")
    before = np.searchsorted(imu, brake) - 1  # the IMU frame each brake request followed
    after_one = before >= 0
    latencies = (brake[after_one] - imu[before[after_one]]).tolist()
    lost = {k: v["lost"] + v["missing"] for k, v in report["frames"].items()}
    return {"latencies": latencies, "deviations": deviations, "lost": lost, "report": report}


_TMP: list[Any] = []


def _tmpdir() -> str:
    import tempfile

    tmp = tempfile.TemporaryDirectory(prefix="espsim-bench-")
    _TMP.append(tmp)
    return tmp.name


# -- 3. bus server throughput and latency -------------------------------------------------
_CLIENT = r"""
import logging, sys, time, struct, can
class Count(logging.Handler):  # python-can warns for every read that cuts a frame line
    n = 0
    def emit(self, record): Count.n += 1
_log = logging.getLogger("can.interfaces.socketcand.socketcand")
_log.addHandler(Count()); _log.propagate = False
role, port, n, rate = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
bus = can.Bus(interface="socketcand", channel="bench", host="127.0.0.1", port=port,
              tcp_tune=True)
print("ready", flush=True)
sys.stdin.readline()
if role == "send":
    start = time.perf_counter()
    for i in range(n):
        if rate > 0:
            due = start + i / rate
            while time.perf_counter() < due:
                pass
        bus.send(can.Message(arbitration_id=0x0C0, is_extended_id=False,
                             data=struct.pack("<d", time.time())))
    time.sleep(0.5)
else:
    lat, got, first = [], 0, None
    deadline = time.time() + 10 + (n / rate if rate > 0 else 5)
    while got < n and time.time() < deadline:
        msg = bus.recv(0.5)
        if msg is None:
            continue
        now = time.time()
        first = first or now
        got += 1
        lat.append(now - struct.unpack("<d", bytes(msg.data))[0])
    lat.sort()
    span = (now - first) if got > 1 else 0.0
    print(got, span, lat[len(lat) // 2] if lat else -1,
          lat[min(len(lat) - 1, int(0.99 * len(lat)))] if lat else -1, Count.n, flush=True)
bus.shutdown()
"""


@contextmanager
def _server() -> Iterator[int]:
    """An ``espsim bus`` process on a free port; yields the port."""
    server = subprocess.Popen(
        [*ESPSIM, "bus", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    assert server.stdout is not None
    try:
        yield int(server.stdout.readline().strip().rsplit(":", 1)[1])
    finally:
        server.terminate()
        server.wait(10)


def _pair(
    port: int, count: int, rate: float, timeout: float
) -> tuple[int, float, float, float, int]:
    """A sender and a receiver process: (received, span s, latency p50 s, latency p99 s,
    reads that cut a frame line, which python-can's client buffers and completes)."""
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", _CLIENT, role, str(port), str(count), str(rate)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        for role in ("recv", "send")
    ]
    for p in procs:
        assert p.stdout is not None
        p.stdout.readline()
    for p in procs:
        assert p.stdin is not None
        p.stdin.write("go\n")
        p.stdin.flush()
    out = procs[0].communicate(timeout=timeout)[0].split()
    procs[1].wait(60)
    return int(out[0]), float(out[1]), float(out[2]), float(out[3]), int(out[4])


def bus_server(n: int, rates: list[float]) -> dict[str, Any]:
    results = []
    with _server() as port:
        for rate in [0.0, *rates]:
            count = n if rate == 0 else int(min(n, rate * 5))
            got, span, p50, p99, partial = _pair(port, count, rate, timeout=120)
            results.append(
                {
                    "offered_frames_per_s": rate or "as fast as possible",
                    "sent": count,
                    "received": got,
                    "lost": count - got,
                    "frames_per_s": got / span if span > 0 else None,
                    "latency_ms": {"median": p50 * 1000, "p99": p99 * 1000},
                    "partial_reads": partial,
                }
            )
    return {"bus_server_2_clients": results, "python_can_virtual_baseline": _virtual(n)}


def _virtual(n: int) -> dict[str, float]:
    """Frames per second and latency through python-can's virtual bus, two threads."""
    import threading

    import can

    a = can.Bus(interface="virtual", channel="bench-virtual")
    b = can.Bus(interface="virtual", channel="bench-virtual")
    lat: list[float] = []

    def rx() -> None:
        while len(lat) < n:
            msg = b.recv(1.0)
            if msg is None:
                return
            lat.append(time.perf_counter() - struct.unpack("<d", bytes(msg.data))[0])

    thread = threading.Thread(target=rx)
    thread.start()
    start = time.perf_counter()
    for _ in range(n):
        a.send(
            can.Message(
                arbitration_id=0x0C0,
                is_extended_id=False,
                data=struct.pack("<d", time.perf_counter()),
            )
        )
    thread.join(30)
    elapsed = time.perf_counter() - start
    a.shutdown()
    b.shutdown()
    s = stats(lat, 1000.0)
    return {
        "frames_per_s": len(lat) / elapsed,
        "latency_ms_median": s["median"] or 0.0,
        "latency_ms_p99": s["p99"] or 0.0,
    }


def loss_at_capacity(seconds: float) -> dict[str, Any]:
    """4 500 frames/s through the bus server for ``seconds``: frames lost."""
    count = int(4500 * seconds)
    with _server() as port:
        got, _, _, p99, partial = _pair(port, count, 4500.0, timeout=seconds + 120)
    return {
        "seconds": seconds,
        "sent": count,
        "received": got,
        "lost": count - got,
        "latency_ms_p99": p99 * 1000,
        "partial_reads": partial,
    }
