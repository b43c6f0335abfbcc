"""The PNG report of a streaming run (a soak): the whole run downsampled, and the windows
around its events (matplotlib, headless Agg backend)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from espsim.hil.report.envelope import Window
from espsim.hil.report.plots import STATE_NAMES
from espsim.hil.report.stream import StreamTrace

WHOLE_RUN = (
    ("ESP_Status", "ESP_VehicleSpeed", "vehicle speed (km/h), ESP"),
    ("IMU_YawRateAccel", "IMU_YawRate", "yaw rate (deg/s), IMU"),
    ("SAS_SteeringAngle", "SAS_SteeringWheelAngle", "steering-wheel angle (deg)"),
    ("HCU_BrakePressure", "HCU_MasterCylinderPressure", "master-cylinder pressure (bar)"),
    ("ESP_Status", "ESP_SideSlipAngle", "side-slip angle (deg), ESP"),
    ("ESP_Status", "ESP_State", "ESP state"),
)
"""(message, signal, title) of the whole-run panels: min…max band and mean per bucket."""
WINDOW_SIGNALS = (
    ("IMU_YawRateAccel", "IMU_YawRate", "yaw rate (IMU)"),
    ("ESP_Status", "ESP_YawRateRef", "reference (ESP)"),
    ("SAS_SteeringAngle", "SAS_SteeringWheelAngle", "steering / 10"),
)
"""What each event window shows (deg/s; the steering-wheel angle scaled by 1/10)."""
MAX_WINDOWS = 8
"""Event windows drawn at most (the first and the latest kept ones)."""


def plot_stream(trace: StreamTrace, title: str, path: Path) -> Path:
    """The report of a streaming run: six whole-run envelopes, then up to
    :data:`MAX_WINDOWS` event windows at full resolution. Times in h from the run's start."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path.parent.mkdir(parents=True, exist_ok=True)
    windows = trace.windows.kept()
    if len(windows) > MAX_WINDOWS:
        half = MAX_WINDOWS // 2
        windows = [*windows[:half], *windows[-half:]]
    rows = 2 + (len(windows) + 3) // 4
    fig = plt.figure(figsize=(18, 4 * rows), constrained_layout=True)
    grid = fig.add_gridspec(rows, 12)
    t0 = trace.start
    for k, (message, signal, label) in enumerate(WHOLE_RUN):
        ax = fig.add_subplot(grid[k // 3, 4 * (k % 3) : 4 * (k % 3) + 4])
        t, lo, hi, mean = trace.envelope(message, signal)
        hours = (t - t0) / 3600.0
        ax.fill_between(hours, lo, hi, alpha=0.35, step="mid", label="min…max")
        ax.plot(hours, mean, linewidth=0.8, label="mean")
        if message == "ESP_Status" and signal == "ESP_VehicleSpeed" and trace.truth is not None:
            tt, _, _, true_mean = trace.envelope(message, "true_speed_kph")
            ax.plot((tt - t0) / 3600.0, true_mean, ":", linewidth=0.8, label="true (plant)")
        if signal == "ESP_State":
            ax.set_yticks(range(len(STATE_NAMES)), STATE_NAMES)
        for start, end, _ in trace.faults:
            end_h = (min(end, trace.last_s) - t0) / 3600.0
            ax.axvspan((start - t0) / 3600.0, end_h, color="r", alpha=0.15)
        ax.set_title(label)
        ax.set_xlabel("time (h); red: faults")
        ax.grid(True, linestyle=":", alpha=0.7)
        if k == 0:
            ax.legend(fontsize=8)
    for k, window in enumerate(windows):
        ax = fig.add_subplot(grid[2 + k // 4, 3 * (k % 4) : 3 * (k % 4) + 3])
        _window_panel(ax, trace, window, t0)
    fig.suptitle(
        f"{title}\n{trace.windows.events} events, {len(trace.windows.kept())} windows kept "
        f"({len(windows)} shown)"
    )
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def _window_panel(ax: Any, trace: StreamTrace, window: Window, t0: float) -> None:
    for message, signal, label in WINDOW_SIGNALS:
        t, values = window.samples(message)
        if t.size == 0:
            continue
        v = values[:, trace.columns[message].index(signal)]
        if signal == "SAS_SteeringWheelAngle":
            v = v / 10.0
        ax.plot(t - window.at_s, v, linewidth=0.9, label=label)
    ax.axvline(0.0, color="k", linestyle="--", linewidth=0.8)
    at = window.at_s - t0
    ax.set_title(f"{window.label} at {at:.1f} s", fontsize=9)
    ax.set_xlabel("s from the event")
    ax.grid(True, linestyle=":", alpha=0.7)
    if ax.get_legend_handles_labels()[0]:
        ax.legend(fontsize=7)
