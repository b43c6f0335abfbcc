"""The plant without a bus: model, hydraulics and driver, stepped at a fixed dt. Pure.

The node (:mod:`plant.node`) wraps this for CAN; tests, analysis and benchmarks can use it
directly. Time only moves through :meth:`PlantSimulation.advance_to`.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from espsim.plant.driver import DriverInput
from espsim.plant.drivetrain import Drivetrain
from espsim.plant.ems import TorqueRequestWatchdog
from espsim.plant.hydraulics import Controlled, HydraulicUnit, Phases, RequestWatchdog
from espsim.plant.models import DEFAULT_MODEL, Inputs, VehicleModel, VehicleState, make_model
from espsim.plant.models.state import ZERO4, Driveline, Wheels, new_inputs
from espsim.plant.vehicle import Vehicle

DEFAULT_DT = 0.001
"""s: the plant's fixed integration step."""

StepHook = Callable[[float, VehicleState, Inputs], None]


class PlantSimulation:
    """One car driven by ``driver`` on its road; ESP brake requests enter through ``request``.

    The driver's ``brake_bar`` profile is the master-cylinder pressure; the
    :class:`~plant.hydraulics.HydraulicUnit` turns it and the ESP's request into the four
    wheel pressures.
    """

    def __init__(
        self,
        vehicle: Vehicle,
        driver: DriverInput,
        model: str | VehicleModel = DEFAULT_MODEL,
        dt: float = DEFAULT_DT,
    ) -> None:
        if not dt > 0:
            raise ValueError(f"dt must be > 0 s, got {dt!r}")
        self.vehicle = vehicle
        self.driver = driver
        self.model = make_model(model, vehicle) if isinstance(model, str) else model
        self.dt = dt
        self.t = 0.0
        self.steps = 0
        self.state = self.model.initial_state(driver.initial_speed_mps)
        self.pressures: Wheels = ZERO4
        self.hcu = HydraulicUnit(vehicle.hydraulics, dt)
        self.watchdog = RequestWatchdog(vehicle.hydraulics.request_timeout_s)
        self.engine = Drivetrain(vehicle.drivetrain)
        self.engine.select_gear(self.state.omega)
        if not self.engaged:
            self.engine.speed = self.engine.idle  # in neutral the engine idles
        self.torque_request = TorqueRequestWatchdog(vehicle.drivetrain.request_timeout_s)
        self.inputs = Inputs()
        self.on_step: StepHook | None = None
        self._ratio = vehicle.body.steering_ratio
        self._swa = self._swa_before = self._driver_angle(0.0)

    # -- inputs ----------------------------------------------------------------------------
    def request(self, now: float, controlled: Controlled, targets: Wheels) -> None:
        """A valid ESP brake request arrived at ``now``: which wheels the ESP controls and their
        target pressures (bar; ignored where not controlled)."""
        self.watchdog.accept(now, controlled, targets)

    def master_cylinder_bar(self) -> float:
        """The driver's master-cylinder pressure applied in the last step, bar."""
        return self.hcu.master_bar

    def valve_phases(self) -> Phases:
        """Each wheel's valve phase now (``plant.hydraulics.PHASE_NAMES`` indexes)."""
        return self.hcu.phases()

    def engine_request(self, now: float, active: bool, reduction_pct: float) -> None:
        """A valid ESP torque-reduction request arrived at ``now`` (% of the driver's torque)."""
        self.torque_request.accept(now, active, reduction_pct)

    @property
    def engaged(self) -> bool:
        """True when the driver uses the accelerator, so the drivetrain is in gear."""
        driver = self.driver
        return driver.throttle_pct is not None or driver.pedal_follower is not None

    def steering_wheel_deg(self) -> float:
        """The driver's steering-wheel angle applied in the last step, deg."""
        return self._swa

    def steering_wheel_rate(self) -> float:
        """Steering-wheel angular speed of the last step, deg/s."""
        return (self._swa - self._swa_before) / self.dt

    def _driver_angle(self, t: float) -> float:
        follower = self.driver.follower
        if follower is not None:
            return follower(t, self.state)
        return self.driver.steering_wheel_deg(t)

    # -- time ------------------------------------------------------------------------------
    def advance_to(self, t_end: float) -> None:
        """Step until the plant time reaches ``t_end`` (to within a micro-step)."""
        while self.t + 0.5 * self.dt <= t_end:
            self.step()

    def step(self) -> None:
        """One fixed step: inputs at the current time, then model and hydraulics."""
        t, dt, driver = self.t, self.dt, self.driver
        controlled, targets = self.watchdog.command(t)
        self.pressures = self.hcu.step(driver.brake_bar(t), controlled, targets)
        self._swa_before, self._swa = self._swa, self._driver_angle(t)
        delta = math.radians(self._swa) / self._ratio
        pedal: float | None = None  # None: disengaged (no pedal in the scenario), no drag
        if driver.pedal_follower is not None:
            pedal = driver.pedal_follower(t, self.state)
        elif driver.throttle_pct is not None:
            pedal = driver.throttle_pct(t)
        drive = ZERO4
        line: Driveline | None = None
        if pedal is not None:
            reduction = self.torque_request.reduction(t)
            line = self.engine.step(pedal, reduction, self.state.omega, dt)
            g, torque = line.shares, line.torque_nm
            drive = (g[0] * torque, g[1] * torque, g[2] * torque, g[3] * torque)
        self.inputs = inputs = new_inputs(
            delta, 0.0, self.pressures, driver.mu(t), drive, driver.grade, driver.bank, line
        )
        self.state = self.model.step(self.state, inputs, dt)
        self.steps += 1
        self.t = self.steps * dt  # no drift from summing dt
        if self.on_step is not None:
            self.on_step(self.t, self.state, inputs)
