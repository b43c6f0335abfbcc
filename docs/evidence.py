"""Regenerate the README's evidence tables (issue 14 §7): every packaged scenario with the ESP
(ESC + ABS + TCS) on and off, and the FMVSS 126 series with the feedforward off and on.

Runs ``espsim run --lockstep ... --json`` and ``espsim series --json`` as a user would, so the
tables show what the command line gives. Usage (about 3 minutes on two cores)::

    python docs/evidence.py scenarios    # markdown table on stdout
    python docs/evidence.py series       # the FMVSS table, feedforward 0 and 1
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from espsim.ecu.calibration import CALIBRATION_DIR

CASES: list[tuple[str, list[str], tuple[str, ...]]] = [
    # (label, extra arguments, metrics to show)
    ("sine-with-dwell (6.5 A)", [], ("yaw_rate_ratio_1s", "lateral_displacement_m")),
    ("sine-with-dwell-right", ["--scenario", "sine-with-dwell-right"], ("yaw_rate_ratio_1s",)),
    ("step-steer", ["--scenario", "step-steer"], ("yaw_rate_overshoot_pct",)),
    (
        "slowly-increasing-steer",
        ["--scenario", "slowly-increasing-steer"],
        ("reference_amplitude_deg", "max_lat_accel_m_s2"),
    ),
    (
        "double-lane-change",
        ["--scenario", "double-lane-change"],
        ("max_lane_excursion_m", "max_lateral_error_m"),
    ),
    (
        "straight-braking μ 0.9",
        ["--scenario", "straight-braking"],
        ("stopping_distance_m", "stopping_distance_limit_m", "over_slip_s"),
    ),
    (
        "straight-braking μ 0.5",
        ["--scenario", "straight-braking", "--mu", "0.5"],
        ("stopping_distance_m", "stopping_distance_limit_m", "over_slip_s"),
    ),
    (
        "straight-braking μ 0.3",
        ["--scenario", "straight-braking", "--mu", "0.3"],
        ("stopping_distance_m", "stopping_distance_limit_m", "over_slip_s"),
    ),
    (
        "split-mu-braking",
        ["--scenario", "split-mu-braking"],
        ("stopped", "stopping_distance_m", "max_heading_deviation_deg"),
    ),
    (
        "braking-in-turn",
        ["--scenario", "braking-in-turn"],
        ("yaw_rate_ratio", "heading_deviation_deg", "max_side_slip_after_deg"),
    ),
    (
        "launch (μ 0.2)",
        ["--scenario", "launch"],
        ("driven_slip_max_after_0_5s", "final_speed_kph"),
    ),
    (
        "launch-split-mu",
        ["--scenario", "launch-split-mu"],
        ("driven_slip_max_after_0_5s", "final_speed_kph"),
    ),
    (
        "ramp-and-hold (article)",
        ["--scenario", "ramp-and-hold", "--vehicle", "article"],
        ("max_side_slip_deg", "lateral_displacement_m", "yaw_moment_pinned_s"),
    ),
    ("mu-jump", ["--scenario", "mu-jump"], ("max_side_slip_after_deg",)),
]


def _run(args: list[str], out: Path) -> dict[str, object]:
    cmd = ["espsim", "run", "--lockstep", "--no-plot", "--json", "--out", str(out), *args]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if not done.stdout.strip():
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr}")
    report: dict[str, object] = json.loads(done.stdout)
    return report


def _fmt(value: object) -> str:
    if isinstance(value, bool) or value is None:
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:.2f}"
    return str(value)


def scenarios() -> None:
    print("| scenario | shown | ESP on | verdict | ESP off | verdict |")
    print("|---|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for label, args, keys in CASES:
            on = _run(args, Path(tmp))
            off = _run([*args, "--no-esp"], Path(tmp))
            shown = ", ".join(k for k in keys)
            values = []
            for report in (on, off):
                m = report["metrics"]
                assert isinstance(m, dict)
                values.append(" / ".join(_fmt(m.get(k)) for k in keys))
                values.append(_fmt(report.get("verdict")))
            print(f"| {label} | {shown} | " + " | ".join(values) + " |", flush=True)


def _series(args: list[str]) -> dict[str, Any]:
    """``espsim series --json ARGS``'s report."""
    cmd = ["espsim", "series", "--json", *args]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if not done.stdout.strip():
        raise SystemExit(f"{' '.join(cmd)} failed:\n{done.stderr}")
    report: dict[str, Any] = json.loads(done.stdout)
    return report


def _cell(r: dict[str, Any]) -> str:
    """One series run: yaw-rate ratios, lateral displacement, verdict."""
    return (
        f"{r['yaw_rate_ratio_1s']:.2f} / {r['yaw_rate_ratio_1_75s']:.2f}, "
        f"{r['lateral_displacement_m']:.2f} m, {r['verdict']}"
    )


def _esp_on(runs: list[dict[str, Any]], off: dict[str, Any]) -> dict[str, Any]:
    """The ESP-on run at ``off``'s amplitude and direction."""
    key = (off["amplitude_a"], off["direction"])
    return next(r for r in runs if r["esp"] and (r["amplitude_a"], r["direction"]) == key)


def series() -> None:
    base = (CALIBRATION_DIR / "sedan.toml").read_text()
    with tempfile.TemporaryDirectory() as tmp:
        results = {}
        for gain in (0.0, 1.0):
            cal = Path(tmp) / f"sedan-ff{gain:g}.toml"
            text = re.sub(r"(?m)^feedforward_gain = .*$", f"feedforward_gain = {gain}", base)
            cal.write_text(text)
            results[gain] = _series(["--calibration", str(cal)])
    print(
        "| amplitude | first steer | ESP off: ratio +1 s / +1.75 s, displacement, verdict "
        "| ESP on, feedforward 0 | ESP on, feedforward 1 |"
    )
    print("|---|---|---|---|---|")
    runs0, runs1 = results[0.0]["runs"], results[1.0]["runs"]
    for r0 in (r for r in runs0 if not r["esp"]):
        cells = [_cell(r) for r in (r0, _esp_on(runs0, r0), _esp_on(runs1, r0))]
        print(
            f"| {r0['amplitude_a']:.1f} A ({r0['amplitude_deg']:.0f}°) | {r0['direction']} | "
            + " | ".join(cells)
            + " |"
        )
    for gain, result in results.items():
        on = [r for r in result["runs"] if r["esp"]]
        off = [r for r in result["runs"] if not r["esp"]]
        print(
            f"\nfeedforward {gain:g}: ESP on passes {sum(r['verdict'] == 'pass' for r in on)} "
            f"of {len(on)}, ESP off fails {sum(r['verdict'] == 'fail' for r in off)} of {len(off)}"
        )


def ecus() -> None:
    """The series on the sedan with the packaged ECUs side by side (left first)."""
    results = {ecu: _series(["--ecu", ecu]) for ecu in ("espsim", "pd")}
    print(
        "| amplitude | ESP off: ratio +1 s / +1.75 s, displacement, verdict "
        "| `--ecu espsim` (LQR) | `--ecu pd` |"
    )
    print("|---|---|---|---|")
    runs = {ecu: r["runs"] for ecu, r in results.items()}
    for off in (r for r in runs["espsim"] if not r["esp"] and r["direction"] == "left"):
        cells = [_cell(off)] + [_cell(_esp_on(runs[ecu], off)) for ecu in ("espsim", "pd")]
        print(
            f"| {off['amplitude_a']:.1f} A ({off['amplitude_deg']:.0f}°) | "
            + " | ".join(cells)
            + " |"
        )
    for ecu, result in results.items():
        on = [r for r in result["runs"] if r["esp"]]
        print(
            f"\n--ecu {ecu}: ESP on passes {sum(r['verdict'] == 'pass' for r in on)} of {len(on)}"
        )


if __name__ == "__main__":
    commands = {"scenarios": scenarios, "series": series, "ecus": ecus}
    commands[sys.argv[1] if len(sys.argv) > 1 else "scenarios"]()
