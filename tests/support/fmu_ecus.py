"""The yaw law of ``fmu/yaw_law.py`` as an espsim ECU plug-in (``fmu_ecus:YawLawEcu``), to
compare with the same law built into an FMU, and the helpers that build that FMU: FMI 2.0
(pythonfmu, ``examples/fmu/yaw_law_fmu.py``) and FMI 3.0 (pythonfmu3, ``fmu3/yaw_law_fmu3.py``
here); the same map file fits both."""

from __future__ import annotations

import sys
from pathlib import Path

from espsim.ecu.calibration import Calibration
from espsim.ecu.esp import EspInputs, EspOutputs, EspState

FMU_SOURCES = Path(__file__).parents[2] / "examples" / "fmu"
sys.path.insert(0, str(FMU_SOURCES))  # yaw_law, as the FMU's resources folder holds it

from yaw_law import law  # noqa: E402

YAW_LAW_MAP = FMU_SOURCES / "yaw_law.toml"
FMU3_SOURCES = Path(__file__).parent / "fmu3"


class YawLawEcu:
    """The law on espsim's decoded inputs: what the FMU computes from its mapped inputs."""

    def __init__(self, calibration: Calibration, *, enabled: bool = True) -> None:
        self.enabled = enabled

    def step(self, now: float, inputs: EspInputs) -> EspOutputs:
        wheels = inputs.wheel_speeds_mps
        speed = None
        if wheels is not None and wheels[2] is not None and wheels[3] is not None:
            speed = 0.5 * (wheels[2] + wheels[3])
        state, controlled, targets, ref = law(
            inputs.steering_wheel_rad, inputs.yaw_rate_rad_s, speed
        )
        return EspOutputs(
            state=EspState(state),
            warning_lamp=False,
            request_active=any(controlled),
            pressures_bar=targets,
            side_slip_rad=0.0,
            yaw_rate_ref_rad_s=ref,
            yaw_moment_nm=0.0,
            speed_mps=speed or 0.0,
            active_dtcs=0,
            torque_reduction_pct=0.0,
            controlled=controlled,
            targets_bar=targets,
        )


def build_yaw_law_fmu(dest: Path) -> Path:
    """The FMU of ``fmu/yaw_law_fmu.py`` (with ``yaw_law.py``) built into ``dest``."""
    from pythonfmu.builder import FmuBuilder

    return Path(
        FmuBuilder.build_FMU(
            FMU_SOURCES / "yaw_law_fmu.py",
            dest=dest,
            project_files=[FMU_SOURCES / "yaw_law.py"],
        )
    )


def build_yaw_law_fmu3(dest: Path) -> Path:
    """The FMI 3.0 FMU of ``fmu3/yaw_law_fmu3.py`` (with ``yaw_law.py``) built into ``dest``."""
    from pythonfmu3.builder import FmuBuilder

    return Path(
        FmuBuilder.build_FMU(
            FMU3_SOURCES / "yaw_law_fmu3.py",
            dest=dest,
            project_files=[FMU_SOURCES / "yaw_law.py"],
        )
    )
