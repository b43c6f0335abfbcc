"""Golden lockstep runs: digests of the bus log and the plant's true states of a few runs.

``tests/hil/data/golden_lockstep.json`` holds the digests recorded before the hil/ carve
(issue 12), regenerated since for deliberate changes (issue 13): exact sensor latency (the
sedan's delayed IMU signals: its three runs' logs changed, the ESP-off and split-μ true states
did not), then the wheel-speed sensors' minimum reading (0.1 km/h: the two sedan runs that
come near standstill changed their logs only; states and metrics did not), then motion in
every direction (no freeze at vx < 0.05 m/s, wheels may spin backwards; split-μ braking runs
10 s instead of 7 so the spinning car comes to rest): the ESP-off sine with dwell changed its
log and states from 5.28 s on (the spun car's wheels turn backwards; metrics unchanged) and
the split-μ run changed everything; the other three runs did not move. Then the engine ECU
(issue 13 §4): two new messages on the bus, EMS_EngineTorque (0x0A8) and ESP_EngineRequest
(0x098), so every run's frame count, log and metrics (frames per message) moved; the true
states did not (the drivetrain stays disengaged without a throttle input), and with the two
new identifiers left out each log had its old digest to the bit (checked once). Then the
valve-level HCU (ESP_BrakeRequest with a control flag per wheel instead of BrkReq_Active;
HCU_BrakePressure with the master-cylinder pressure, all five pressures in 0.25 bar steps):
the four runs without driver braking changed their logs only, their states and metrics did
not; split-μ braking, where the driver brakes, changed states and metrics (the ESP's targets
are max(measured master-cylinder pressure, its own) instead of the HCU taking max(true driver
pressure, request)). Then the magic-formula tires of the packaged vehicles (sedan and article:
MF 5.2 from their .tir files with slip relaxation and the sliding-direction correction, the
sedan's Cf, Cr and calibration from its tire file; the wheels start at their free-rolling
slip): every run's log, true states and metrics changed. Then the estimate errors in every
run's metrics (issue 14 §2): the metrics digests moved, logs and true states did not. Then the
front wheel-speed projection (issue 14: v_wheel·cos δ instead of v_wheel / cos δ in
``ecu/speed.py``): the ESP-off sine with dwell changed its log only (the ECU's speed signal),
the three steered ESP-on runs (sedan sine with dwell, article lane change and step steer)
changed log, states and metrics; split-μ braking (straight ahead) did not move. Then the
reference speed in the ESP function (issue 14 §2): the four ESP-on runs changed log, states and
metrics, the ESP-off run its log only. Then the ECU as a brake-system ECU (issue 14 §1, §2,
§4: shared estimators with the kinematic side slip, the ABS in the loop, the arbitration, the
reference speed's accelerometer offset): every run's log changed (the ESP-off run through the
side-slip signal), the ESP-on runs also their states and metrics. Then the ESC designed at the
friction limit (issue 14 §3: LQR on the car with its rear axle at the limit, side-slip term
beyond the bound, feedforward only added to the feedback, oversteer on the outer front first):
the four ESP-on runs changed log, states and metrics. Then the TCS in the loop and the
reference speed from the undriven wheels (issue 14 §5). Then the side slip's drift rule and
the friction estimate that drops while the car slides (issue 14 §2, mu jump). Then the split-μ
ABS (issue 14 §4: the front difference follows the heading predicted at the stop, the reapply
step to 70 % of the lock pressure, the ESC's pressure as a difference while the driver brakes;
the scenario runs 14 s instead of 10 so the car that keeps its heading comes to rest).
Then the ECU plug-ins (issue 15 §1): the run report names the ECU (``ecu_algorithm``), so every
metrics digest moved; with that key left out all five runs had their old digests (log, states
and metrics; checked once).
The engine inertia and torque converter (issue 14 §5, branch tcs3) moved no digest: no golden
run presses the accelerator, so the drivetrain stays disengaged.
Then E2E as AUTOSAR specifies it (issue 17 §4: the profile 2 check with INITIAL, SYNC and
NONEWDATA, and the E2E state machine; a message's data is used only in VALID, so the first
frame of each message, INITIAL with the state machine in INIT, is never used): the four ESP-on
runs changed their logs only, because the ECU's first cycle now runs without inputs (split-μ
braking: its first ESP_Status frame; the sine with dwell: the valve-control flags of wheels at
0 bar in ESP_BrakeRequest around 2.2 s); their true states and metrics did not move, nor did
anything of the ESP-off run. (ESP_Monitor's data ID for counter 3 changed too: a bit flip
between counters 1 and 3 kept its CRC; its frames are outside the digests.)
A change that moves a frame by one bit,
or a state by one ulp, fails ``tests/hil/test_golden.py``.
Regenerate only for a deliberate change of behaviour, and say so here:
``python tests/support/golden.py > tests/hil/data/golden_lockstep.json``.
"""

from __future__ import annotations

import hashlib
import json
import sys
import tempfile
from pathlib import Path

from espsim.ecu.calibration import load_calibration
from espsim.hil.loop.run import RunConfig, run_lockstep
from espsim.hil.report.metrics import metrics
from espsim.hil.report.trace import TRUTH_FIELDS
from espsim.hil.scenarios.scenario import load_scenario
from espsim.plant.vehicle import load_vehicle

# (scenario, vehicle, calibration, esp, bus, seed)
RUNS = [
    ("sine-with-dwell", "sedan", "sedan", True, "inproc", 0),
    ("sine-with-dwell", "sedan", "sedan", False, "virtual", 3),
    ("split-mu-braking", "sedan", "sedan", True, "inproc", 1),
    ("double-lane-change", "article", "article", True, "inproc", 2),
    ("step-steer", "article", "article", True, "virtual", 0),
]
# ESP_Monitor (0x1A8) carries the ECU's measured compute time: the one wall-clock signal
WALL_CLOCK_FRAME = " 1A8#"
WALL_CLOCK_METRICS = ("wall_time_s", "real_time_factor")


def digest(scenario: str, vehicle: str, calibration: str, esp: bool, bus: str, seed: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "run.log"
        cfg = RunConfig(
            load_scenario(scenario),
            load_vehicle(vehicle),
            load_calibration(calibration),
            esp=esp,
            seed=seed,
            bus=bus,
            log_path=log,
        )
        result = run_lockstep(cfg)
        lines = [x for x in log.read_text().splitlines() if WALL_CLOCK_FRAME not in x]
    if bus == "virtual":  # python-can's virtual bus: wall-clock times
        lines = [" ".join(x.split()[2:]) for x in lines]  # and its channel names are unique
    truth = hashlib.sha256()
    for name in TRUTH_FIELDS:
        truth.update(result.truth.array(name).tobytes())
    report = metrics(cfg, result)
    for key in WALL_CLOCK_METRICS:
        report.pop(key, None)
    report["ecu"].pop("cycle_ms", None)  # measured compute time
    report["ecu"].pop("deadline_overruns", None)  # from measured compute time
    report["ecu"].pop("missed_cycles", None)  # a stalled task: the wall clock (issue 17)
    report["ecu"].pop("longest_gap_ms", None)
    report["ecu"].pop("wall_overruns", None)  # measured compute time (issue 20)
    return {
        "run": [scenario, vehicle, calibration, esp, bus, seed],
        "frames": len(lines),
        "log": hashlib.sha256("\n".join(lines).encode()).hexdigest(),
        "truth": truth.hexdigest(),
        "metrics": hashlib.sha256(json.dumps(report, sort_keys=True).encode()).hexdigest(),
    }


def main() -> None:
    json.dump([digest(*run) for run in RUNS], sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
