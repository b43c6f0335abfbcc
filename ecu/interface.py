"""The interfaces a user's ECU algorithm and components implement (espsim's own do).

**ECU algorithm** (``--ecu NAME``, ``@pytest.mark.sil(ecu=...)``): a class or function called
once per run as ``factory(calibration, enabled=True)`` that returns an object with
``step(now, inputs) -> EspOutputs``. The node (:class:`espsim.ecu.node.EcuNode`) calls ``step``
every 10 ms cycle with the time (s) and the cycle's decoded inputs in SI units
(:class:`~espsim.ecu.esp.EspInputs`: angles in rad, speeds in m/s, accelerations in m/s²,
pressures in bar; a value is None while its message is not usable), and turns the returned
:class:`~espsim.ecu.esp.EspOutputs` into ``ESP_BrakeRequest`` (``controlled`` and
``targets_bar`` per wheel FL FR RL RR), ``ESP_EngineRequest`` (``torque_reduction_pct``),
``ESP_Status`` and ``ESP_Monitor``, with counters and CRCs. ``enabled`` False is the
``--no-esp`` switch (the algorithm should report ``EspState.OFF`` and request nothing).

Optional: a ``dtcs`` attribute (:class:`~espsim.ecu.diagnostics.DtcMemory`) makes the run's
report and ``Sil.expect_dtc`` show its trouble codes (and UDS read and clear them); an
``actuator_test`` attribute (:class:`~espsim.ecu.esp.ActuatorTest` or None, as
:class:`~espsim.ecu.esp.EspFunction` has) lets the UDS actuator test
(:mod:`espsim.ecu.uds.routines`) request its pressure. UDS ECUReset makes a new algorithm as
``type(algorithm)(algorithm.cal, enabled=algorithm.enabled)`` where it has those attributes.

If ``step`` raises, or returns something that is not an ``EspOutputs``, the node logs the
traceback and enters ``Fault`` for the rest of the run: zero requests, warning lamp on.

**Components** named in the calibration file: ``[controller] yaw_controller`` is called as
``factory(calibration, model)`` and returns a :class:`YawControl`; ``[estimator] side_slip``
is called as ``factory(model)`` and returns a :class:`SideSlipEstimate` (``model``: the
nominal :class:`~espsim.ecu.model.Bicycle`). Names follow :mod:`espsim.ecu.plugins`.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Protocol

from espsim.ecu.calibration import Calibration
from espsim.ecu.control import Command
from espsim.ecu.model import Bicycle
from espsim.ecu.reference import Target

if TYPE_CHECKING:  # esp.py imports this module (through esc.py)
    from espsim.ecu.esp import EspInputs, EspOutputs


class EcuAlgorithm(Protocol):
    """One ECU algorithm with its state between cycles."""

    def step(self, now: float, inputs: EspInputs) -> EspOutputs:
        """One 10 ms cycle at ``now`` (s)."""
        ...


class EcuFactory(Protocol):
    """What ``--ecu NAME`` names: makes the algorithm of one run."""

    def __call__(self, calibration: Calibration, *, enabled: bool = True) -> EcuAlgorithm: ...


class YawControl(Protocol):
    """The ESC's yaw-moment controller (``[controller] yaw_controller``)."""

    intervening: bool
    """True while the controller intervenes (its hysteresis state)."""

    def reset(self) -> None:
        """End any intervention (degraded, ESP off)."""
        ...

    def step(
        self,
        now: float,
        vx: float,
        vy: float,
        r: float,
        beta: float,
        ref: Target,
        allowed: bool,
        may_enter: bool = True,
    ) -> Command:
        """The yaw moment for the estimates (m/s, rad/s, rad) against the reference."""
        ...


class YawControlFactory(Protocol):
    def __call__(self, calibration: Calibration, model: Bicycle) -> YawControl: ...


class SideSlipEstimate(Protocol):
    """A side-slip estimator (``[estimator] side_slip``)."""

    vy: float
    """lateral velocity of the last cycle, m/s"""
    weight: float
    """0…1; 1 while the car slides (the friction estimate then trusts |a|)"""

    def step(
        self, dt: float, vx: float, delta: float, yaw_rate: float, ay: float, mu: float = 1.0
    ) -> float:
        """One cycle of ``dt`` s from vx (m/s), road-wheel angle δ (rad), yaw rate (rad/s), ay
        (m/s²) and the friction estimate: β, rad."""
        ...


class SideSlipFactory(Protocol):
    def __call__(self, model: Bicycle) -> SideSlipEstimate: ...
