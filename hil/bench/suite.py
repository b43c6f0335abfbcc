"""All of ``espsim bench``'s benchmarks in one run, at full or quick length, and their verdicts."""

from __future__ import annotations

from collections.abc import Callable

from espsim.hil.bench.report import BenchReport, Measurements


def run_benchmarks(
    quick: bool, progress: Callable[[str], None], ecu: str = "espsim"
) -> BenchReport:
    """Every benchmark (``quick``: shorter, about 1 min; else a few minutes), then the targets;
    ``progress`` is told each benchmark's name before it starts; ``ecu`` is the ECU algorithm
    of the lockstep and process runs (a plug-in name)."""
    from espsim.dbc.pure_python import build_info
    from espsim.hil.bench.bus_server import bus_server, loss_at_capacity
    from espsim.hil.bench.lockstep import lockstep
    from espsim.hil.bench.processes import processes
    from espsim.hil.bench.targets import summary

    build = build_info()
    progress("lockstep")
    lock = lockstep(2 if quick else 5, ecu)
    progress("processes")
    proc = processes(3.0 if quick else 10.0, 1 if quick else 3, ecu)
    progress("bus_server")
    srv = bus_server(20_000 if quick else 100_000, [1000.0, 4500.0, 10_000.0, 50_000.0])
    progress("loss_at_4500_fps")
    loss = loss_at_capacity(5.0 if quick else 60.0)
    measured: Measurements = {
        "quick": quick,
        "ecu": ecu,
        "build": build,
        "lockstep": lock,
        "processes": proc,
        "bus_server": srv,
        "loss_at_4500_fps": loss,
    }
    return {**measured, "targets": summary(measured)}
