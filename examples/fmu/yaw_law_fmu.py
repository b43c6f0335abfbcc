"""The yaw law of ``yaw_law.py`` as a co-simulation FMU. Build it with pythonfmu (the extra
espsim[fmi] installs it)::

    pythonfmu build -f examples/fmu/yaw_law_fmu.py examples/fmu/yaw_law.py -d build/fmu

which writes build/fmu/YawLaw.fmu; run it as the ECU with its map::

    espsim run --lockstep --ecu-fmu build/fmu/YawLaw.fmu --fmu-map examples/fmu/yaw_law.toml
"""

from __future__ import annotations

from typing import Any

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from yaw_law import law

IN, OUT, DISCRETE = Fmi2Causality.input, Fmi2Causality.output, Fmi2Variability.discrete


class YawLaw(Fmi2Slave):  # type: ignore[misc]
    """Inputs in SI units and validity flags; outputs per wheel and the status."""

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.swa_rad = self.yaw_rad_s = self.v_rl = self.v_rr = 0.0
        self.sas_ok = self.imu_ok = self.wss_ok = False
        self.sas_valid = self.yaw_valid = 0
        self.p_fl = self.p_fr = self.p_rl = self.p_rr = self.r_ref = self.speed = 0.0
        self.c_fl = self.c_fr = self.c_rl = self.c_rr = False
        self.state = 0
        self.fail_at = -1.0
        for name in ("swa_rad", "yaw_rad_s", "v_rl", "v_rr"):
            self.register_variable(Real(name, causality=IN))
        for name in ("sas_ok", "imu_ok", "wss_ok"):
            self.register_variable(Boolean(name, causality=IN, variability=DISCRETE))
        for name in ("sas_valid", "yaw_valid"):
            self.register_variable(Integer(name, causality=IN, variability=DISCRETE))
        for name in ("p_fl", "p_fr", "p_rl", "p_rr", "r_ref", "speed"):
            self.register_variable(Real(name, causality=OUT))
        for name in ("c_fl", "c_fr", "c_rl", "c_rr"):
            self.register_variable(Boolean(name, causality=OUT, variability=DISCRETE))
        self.register_variable(Integer("state", causality=OUT, variability=DISCRETE))
        self.register_variable(
            Real(
                "fail_at",
                causality=Fmi2Causality.parameter,
                variability=Fmi2Variability.tunable,
            )
        )

    def do_step(self, current_time: float, step_size: float) -> bool:
        if 0 <= self.fail_at <= current_time:
            raise RuntimeError(f"test FMU fails at {current_time:.2f} s")
        swa = self.swa_rad if self.sas_ok and self.sas_valid == 1 else None
        yaw = self.yaw_rad_s if self.imu_ok and self.yaw_valid == 1 else None
        speed = 0.5 * (self.v_rl + self.v_rr) if self.wss_ok else None
        self.state, c, p, self.r_ref = law(swa, yaw, speed)
        self.c_fl, self.c_fr, self.c_rl, self.c_rr = c
        self.p_fl, self.p_fr, self.p_rl, self.p_rr = p
        self.speed = speed or 0.0
        return True
