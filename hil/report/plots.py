"""PNG figures (matplotlib, headless Agg backend)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np

from espsim.dbc.units import KPH_PER_MPS
from espsim.ecu.esp import EspState
from espsim.hil.report.trace import Trace, TruthTrace
from espsim.plant.vehicle import Vehicle


def plot_step_comparison(
    vehicle: Vehicle,
    speeds_kph: Sequence[float],
    out_dir: Path,
    delta_rad: float = 0.04,
    duration_s: float = 10.0,
) -> Path:
    """Seed-000 comparison: vy, r, ay, path, αf, αr over time, linear vs bilinear, per speed."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from espsim.plant.analysis import step_response

    out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 3, figsize=(16, 9), constrained_layout=True)
    panels = [
        ("vy", "lateral velocity vy (m/s)"),
        ("r", "yaw rate r (rad/s)"),
        ("ay", "lateral acceleration ay = v̇y + vx·r (m/s²)"),
        ("path", "path in the world frame"),
        ("alpha_f", "front slip angle αf (rad)"),
        ("alpha_r", "rear slip angle αr (rad)"),
    ]
    colors = ["tab:blue", "tab:red", "tab:green", "tab:purple", "tab:orange"]
    for k, kph in enumerate(speeds_kph):
        for model, style in (("linear", "-"), ("bilinear", "--")):
            res = step_response(vehicle, model, kph, delta_rad, duration_s)
            label = f"{kph:g} km/h, {model}"
            color = colors[k % len(colors)]
            for ax, (key, _title) in zip(axes.flat, panels, strict=True):
                if key == "path":
                    ax.plot(res.x, res.y, style, color=color, label=label)
                else:
                    ax.plot(res.t, getattr(res, key), style, color=color, label=label)
    for ax, (key, title) in zip(axes.flat, panels, strict=True):
        ax.set_title(title)
        ax.grid(True, linestyle=":", alpha=0.7)
        if key == "path":
            ax.set_xlabel("X (m)")
            ax.set_ylabel("Y (m)")
            ax.set_aspect("equal", adjustable="datalim")
        else:
            ax.set_xlabel("time (s)")
    axes.flat[0].legend(fontsize=8)
    fig.suptitle(
        f"{vehicle.name}: constant steer δ = {delta_rad:g} rad, linear (solid) vs bilinear "
        f"tires (dashed, αs = {vehicle.tires.saturation_slip_angle_deg:g}°)"
    )
    path = out_dir / f"{vehicle.name}_step_comparison.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


STATE_NAMES = tuple(state.name.capitalize() for state in EspState)


def plot_run(trace: Trace, truth: TruthTrace | None, title: str, path: Path) -> Path:
    """The run report: steering, yaw rate vs reference, side slip, ay, path, pressures, state."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(3, 3, figsize=(17, 11), constrained_layout=True)
    ax = axes.flat

    def line(i: int, message: str, signal: str, label: str, **kw: object) -> None:
        t, v = trace.signal(message, signal)
        if t.size:
            ax[i].plot(t - t0, v, label=label, **kw)

    t0 = trace.start
    line(0, "SAS_SteeringAngle", "SAS_SteeringWheelAngle", "steering-wheel angle (SAS)")
    ax[0].set_title("steering-wheel angle (deg)")
    line(1, "IMU_YawRateAccel", "IMU_YawRate", "yaw rate (IMU)")
    line(1, "ESP_Status", "ESP_YawRateRef", "reference (ESP)", linestyle="--")
    ax[1].set_title("yaw rate (deg/s)")
    line(2, "ESP_Status", "ESP_SideSlipAngle", "estimated (ESP)", linestyle="--")
    if truth is not None and len(truth):
        ax[2].plot(truth.array("t"), np.degrees(truth.array("beta")), label="true (plant)")
    ax[2].set_title("side-slip angle (deg)")
    line(3, "IMU_YawRateAccel", "IMU_LatAccel", "lateral (IMU)")
    line(3, "IMU_YawRateAccel", "IMU_LongAccel", "longitudinal (IMU)")
    ax[3].set_title("acceleration (m/s²)")
    if truth is not None and len(truth):
        ax[4].plot(truth.array("x"), truth.array("y"))
        ax[4].set_aspect("equal", adjustable="datalim")
        ax[4].set_xlabel("X (m)")
        ax[4].set_ylabel("Y (m)")
    ax[4].set_title("path (plant)")
    for w in ("FL", "FR", "RL", "RR"):
        line(5, "HCU_BrakePressure", f"HCU_Pressure{w}", w)
    line(5, "HCU_BrakePressure", "HCU_MasterCylinderPressure", "master cyl.", color="k", ls=":")
    ax[5].set_title("wheel pressures, measured (bar)")
    for w in ("FL", "FR", "RL", "RR"):
        line(6, "ESP_BrakeRequest", f"BrkReq_Pressure{w}", w)
    ax[6].set_title("ESP targets, controlled wheels (bar)")
    t, state = trace.signal("ESP_Status", "ESP_State")
    if t.size:
        ax[7].step(t - t0, state, where="post")
    ax[7].set_yticks(range(len(STATE_NAMES)), STATE_NAMES)
    ax[7].set_title("ESP state")
    line(8, "ESP_Status", "ESP_VehicleSpeed", "estimated (ESP)")
    if truth is not None and len(truth):
        ax[8].plot(
            truth.array("t"), truth.array("vx") * KPH_PER_MPS, label="true (plant)", linestyle=":"
        )
    ax[8].set_title("vehicle speed (km/h)")
    for i, a in enumerate(ax):
        a.grid(True, linestyle=":", alpha=0.7)
        if i != 4:
            a.set_xlabel("time (s)")
        if a.get_legend_handles_labels()[0]:
            a.legend(fontsize=8)
    fig.suptitle(title)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
