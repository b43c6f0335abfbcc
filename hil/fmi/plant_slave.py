"""espsim's plant as an FMI 2.0 co-simulation slave (pythonfmu): :class:`PlantSimulation` of a
vehicle driven by the FMU's inputs instead of a scenario.

``espsim export-fmu --plant OUT.fmu`` packs a subclass of :class:`PlantSlave` (see
:mod:`espsim.hil.fmi.export`). The FMU runs where Python with espsim is installed (pythonfmu's
binary calls the Python that loads it: fmpy's, say).

Parameters: ``vehicle`` (packaged name or TOML file), ``initial_speed_kph``, ``mu`` (road
friction; < 0: the vehicle's own), ``engine_engaged`` (the drivetrain in gear: ``throttle_pct``
drives and lifting off drags; off: the car coasts).

Inputs (held over a communication step): ``steering_wheel_deg``, ``driver_brake_bar`` (the
master cylinder), ``throttle_pct``, the ESP's brake request per wheel ``esp_control_XX`` and
``esp_target_XX_bar`` (XX: FL FR RL RR; the hydraulic unit builds the wheel pressures as on the
bus) and ``torque_reduction_pct``.

Outputs, true values without sensor noise or quantisation, in the DBC's units where the
signal exists: ``yaw_rate_deg_s``, ``lat_accel_mps2``, ``long_accel_mps2``,
``wheel_speed_XX_kph``, ``wheel_pressure_XX_bar``, ``master_cylinder_bar``,
``steering_wheel_deg_applied``, ``speed_mps`` (vx), ``lateral_velocity_mps``,
``side_slip_deg``, ``x_m``, ``y_m``, ``heading_deg``.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Real, String
from pythonfmu.default_experiment import DefaultExperiment

from espsim.dbc.units import KPH_PER_MPS
from espsim.plant.driver import DriverInput, road_default
from espsim.plant.simulation import PlantSimulation
from espsim.plant.vehicle import load_vehicle

WHEELS = ("FL", "FR", "RL", "RR")
INPUTS = (
    "steering_wheel_deg",
    "driver_brake_bar",
    "throttle_pct",
    *(f"esp_target_{w}_bar" for w in WHEELS),
    "torque_reduction_pct",
)
OUTPUTS = (
    "yaw_rate_deg_s",
    "lat_accel_mps2",
    "long_accel_mps2",
    *(f"wheel_speed_{w}_kph" for w in WHEELS),
    *(f"wheel_pressure_{w}_bar" for w in WHEELS),
    "master_cylinder_bar",
    "steering_wheel_deg_applied",
    "speed_mps",
    "lateral_velocity_mps",
    "side_slip_deg",
    "x_m",
    "y_m",
    "heading_deg",
)
_FIXED = {"causality": Fmi2Causality.parameter, "variability": Fmi2Variability.fixed}
_DISCRETE_IN = {"causality": Fmi2Causality.input, "variability": Fmi2Variability.discrete}


class PlantSlave(Fmi2Slave):  # type: ignore[misc]  # pythonfmu is untyped
    """The plant; subclasses set the parameters' defaults (``VEHICLE``, ...)."""

    VEHICLE = "sedan"
    """A packaged vehicle's name, or a TOML file in the FMU's resources folder."""
    INITIAL_SPEED_KPH = 80.0
    MU = -1.0
    ENGINE_ENGAGED = False

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.author = "espsim"
        self.description = "espsim's vehicle plant: body, tires, drivetrain, hydraulic unit"
        self.default_experiment = DefaultExperiment(0.0, 10.0, 0.001)
        self.vehicle = self.VEHICLE
        self.initial_speed_kph = self.INITIAL_SPEED_KPH
        self.mu = self.MU
        self.engine_engaged = self.ENGINE_ENGAGED
        self.register_variable(String("vehicle", **_FIXED))
        self.register_variable(Real("initial_speed_kph", **_FIXED))
        self.register_variable(Real("mu", **_FIXED))
        self.register_variable(Boolean("engine_engaged", **_FIXED))
        for name in INPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.input))
        for w in WHEELS:
            setattr(self, f"esp_control_{w}", False)
            self.register_variable(Boolean(f"esp_control_{w}", **_DISCRETE_IN))
        for name in OUTPUTS:
            setattr(self, name, 0.0)
            self.register_variable(Real(name, causality=Fmi2Causality.output))
        self.sim: PlantSimulation | None = None

    def exit_initialization_mode(self) -> None:
        packed = Path(self.resources or ".") / str(self.vehicle)
        vehicle = load_vehicle(packed if packed.suffix == ".toml" else str(self.vehicle))
        mu = float(self.mu)
        driver = DriverInput(
            "fmu",
            float(self.initial_speed_kph) / KPH_PER_MPS,
            math.inf,
            steering_wheel_deg=lambda t: float(self.steering_wheel_deg),
            brake_bar=lambda t: max(0.0, float(self.driver_brake_bar)),
            mu=road_default if mu < 0 else (lambda t: (mu, mu, mu, mu)),
            throttle_pct=(lambda t: float(self.throttle_pct)) if self.engine_engaged else None,
        )
        self.sim = PlantSimulation(vehicle, driver)
        self._publish()

    def do_step(self, current_time: float, step_size: float) -> bool:
        sim = self.sim
        if sim is None:
            return False
        controlled = tuple(bool(getattr(self, f"esp_control_{w}")) for w in WHEELS)
        targets = tuple(float(getattr(self, f"esp_target_{w}_bar")) for w in WHEELS)
        sim.request(sim.t, controlled, targets)  # type: ignore[arg-type]
        reduction = float(self.torque_reduction_pct)
        sim.engine_request(sim.t, reduction > 0.0, reduction)
        sim.advance_to(current_time + step_size)
        self._publish()
        return True

    def _publish(self) -> None:
        sim = self.sim
        assert sim is not None
        s = sim.state
        radius = sim.vehicle.body.wheel_radius_m * KPH_PER_MPS
        self.yaw_rate_deg_s = math.degrees(s.r)
        self.lat_accel_mps2 = s.ay
        self.long_accel_mps2 = s.ax
        for i, w in enumerate(WHEELS):
            setattr(self, f"wheel_speed_{w}_kph", abs(s.omega[i]) * radius)
            setattr(self, f"wheel_pressure_{w}_bar", sim.pressures[i])
        self.master_cylinder_bar = sim.master_cylinder_bar()
        self.steering_wheel_deg_applied = sim.steering_wheel_deg()
        self.speed_mps = s.vx
        self.lateral_velocity_mps = s.vy
        self.side_slip_deg = math.degrees(s.side_slip)
        self.x_m, self.y_m, self.heading_deg = s.x, s.y, math.degrees(s.psi)
