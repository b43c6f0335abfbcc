"""The tire figure of ``espsim analyze --tires`` (matplotlib, headless Agg backend)."""

from __future__ import annotations

import math
from pathlib import Path

from espsim.plant.vehicle import Vehicle

LOAD_FACTORS = (0.5, 1.0, 1.5)
"""The three loads of the curves, times the front axle's static wheel load."""
ELLIPSE_ANGLES_DEG = (1.0, 2.0, 4.0, 6.0, 8.0, 12.0)
"""Slip angles of the combined-slip curves (κ swept from −1 to 1 at each)."""


def plot_tires(vehicle: Vehicle, out_dir: Path) -> Path:
    """Fx(κ) and Fy(α) at three loads, and the combined-slip friction ellipse (Fx against Fy
    for κ −1…1 at several slip angles) at the front static load; returns the PNG's path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from espsim.plant.tire_analysis import lateral, longitudinal, static_wheel_loads, wheel_tire

    tire = wheel_tire(vehicle)
    mu = vehicle.road.mu
    front, _ = static_wheel_loads(vehicle)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(1, 3, figsize=(17, 5.5), constrained_layout=True)
    kappas = [i / 200 for i in range(201)]
    angles = [30.0 * i / 300 for i in range(301)]
    for factor in LOAD_FACTORS:
        fz = factor * front
        label = f"Fz = {fz:.0f} N"
        axes[0].plot(kappas, [longitudinal(tire, fz, mu, k) for k in kappas], label=label)
        axes[1].plot(angles, [lateral(tire, fz, mu, math.radians(a)) for a in angles], label=label)
    sweep = [-1.0 + i / 200 for i in range(401)]
    for deg in ELLIPSE_ANGLES_DEG:
        points = [tire.evaluate(k, -math.tan(math.radians(deg)), front, mu) for k in sweep]
        axes[2].plot([p[1] for p in points], [p[0] for p in points], label=f"α = {deg:g}°")
    circle = [2 * math.pi * i / 200 for i in range(201)]
    axes[2].plot(
        [mu * front * math.cos(t) for t in circle],
        [mu * front * math.sin(t) for t in circle],
        ":",
        color="grey",
        label="μ·Fz",
    )
    axes[2].set_aspect("equal", adjustable="datalim")
    titles = (
        ("longitudinal force Fx (N), pure slip", "slip ratio κ"),
        ("lateral force Fy (N), pure slip", "slip angle α (deg)"),
        (f"combined slip at Fz = {front:.0f} N: Fx against Fy (N)", "Fy (N)"),
    )
    for ax, (title, xlabel) in zip(axes, titles, strict=True):
        ax.set_title(title)
        ax.set_xlabel(xlabel)
        ax.grid(True, linestyle=":", alpha=0.7)
        ax.legend(fontsize=8)
    axes[2].set_ylabel("Fx (N)")
    source = Path(vehicle.tire_model.source).name if vehicle.tire_model is not None else ""
    fig.suptitle(f"{vehicle.name}: Magic Formula tire {source} on μ = {mu:g}")
    path = out_dir / f"{vehicle.name}_tires.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
