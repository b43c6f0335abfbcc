"""The yaw law of ``examples/fmu/yaw_law.py`` as an FMI 3.0 co-simulation FMU (built with
pythonfmu3 by ``fmu_ecus.build_yaw_law_fmu3``): the variables of ``yaw_law_fmu.py`` (FMI 2.0)
with the FMI 3.0 types Float64, Int32 and Boolean, so the same map file fits both; one more
parameter, ``stop_at``, makes its step ask to terminate the simulation from then on."""

from __future__ import annotations

from typing import Any

from pythonfmu3 import (
    Boolean,
    Float64,
    Fmi3Causality,
    Fmi3Slave,
    Fmi3StepResult,
    Fmi3Variability,
    Int32,
)
from yaw_law import law

IN, OUT, DISCRETE = Fmi3Causality.input, Fmi3Causality.output, Fmi3Variability.discrete


class YawLaw3(Fmi3Slave):  # type: ignore[misc]
    """Inputs in SI units and validity flags; outputs per wheel and the status."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.time = 0.0
        self.swa_rad = self.yaw_rad_s = self.v_rl = self.v_rr = 0.0
        self.sas_ok = self.imu_ok = self.wss_ok = False
        self.sas_valid = self.yaw_valid = 0
        self.p_fl = self.p_fr = self.p_rl = self.p_rr = self.r_ref = self.speed = 0.0
        self.c_fl = self.c_fr = self.c_rl = self.c_rr = False
        self.state = 0
        self.fail_at = self.stop_at = -1.0
        self.register_variable(
            Float64(
                "time",
                causality=Fmi3Causality.independent,
                variability=Fmi3Variability.continuous,
            )
        )
        for name in ("swa_rad", "yaw_rad_s", "v_rl", "v_rr"):
            self.register_variable(Float64(name, causality=IN))
        for name in ("sas_ok", "imu_ok", "wss_ok"):
            self.register_variable(Boolean(name, causality=IN, variability=DISCRETE))
        for name in ("sas_valid", "yaw_valid"):
            self.register_variable(Int32(name, causality=IN, variability=DISCRETE))
        for name in ("p_fl", "p_fr", "p_rl", "p_rr", "r_ref", "speed"):
            self.register_variable(Float64(name, causality=OUT))
        for name in ("c_fl", "c_fr", "c_rl", "c_rr"):
            self.register_variable(Boolean(name, causality=OUT, variability=DISCRETE))
        self.register_variable(Int32("state", causality=OUT, variability=DISCRETE))
        for name in ("fail_at", "stop_at"):
            self.register_variable(
                Float64(
                    name,
                    causality=Fmi3Causality.parameter,
                    variability=Fmi3Variability.tunable,
                )
            )

    def do_step(self, current_time: float, step_size: float) -> bool | Fmi3StepResult:
        if 0 <= self.fail_at <= current_time:
            raise RuntimeError(f"test FMU fails at {current_time:.2f} s")
        if 0 <= self.stop_at <= current_time:
            return Fmi3StepResult(terminateSimulation=True)
        swa = self.swa_rad if self.sas_ok and self.sas_valid == 1 else None
        yaw = self.yaw_rad_s if self.imu_ok and self.yaw_valid == 1 else None
        speed = 0.5 * (self.v_rl + self.v_rr) if self.wss_ok else None
        self.state, c, p, self.r_ref = law(swa, yaw, speed)
        self.c_fl, self.c_fr, self.c_rl, self.c_rr = c
        self.p_fl, self.p_fr, self.p_rl, self.p_rr = p
        self.speed = speed or 0.0
        self.time = current_time + step_size
        return True
