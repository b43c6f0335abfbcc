"""The ``four-wheel`` model: planar body (vx, vy, r), four spinning wheels, world pose.

Per wheel: slip angle (front wheels steered by δ), longitudinal slip, load from the static
split plus longitudinal (m·ax·h/L) and lateral (m·ay·h/t_w) transfer (summing to m·g also when a
wheel lifts: :meth:`FourWheel.loads`) and the tire forces: with ``magic-formula`` MF 5.2
combined slip from the vehicle's ``.tir`` file with slip relaxation
(:class:`~espsim.plant.tires.wheel.WheelTire`), otherwise a pure-slip force in each direction
(longitudinal: slip stiffness × load; lateral: bilinear or a one-term Magic Formula) on the
friction circle √(Fx² + Fy²) ≤ μ·Fz. The accelerations of the previous step set the load
transfer (a 1 ms lag instead of an algebraic loop).

Integration is semi-implicit Euler at a fixed step: body velocities first, then the pose from
the new velocities. Each wheel's spin is integrated linearly implicitly (the tire's slip
stiffness enters the denominator), so a wheel at low speed or under a locking brake stays
stable at 1 ms. With an engaged driveline (``Inputs.driveline``) the driven wheels are solved
together with its inertia through the open differentials (one linear equation for the torque
it passes on). The brake is a friction torque: it opposes the wheel's spin, stops a wheel at
zero instead of reversing it, and holds a wheel at rest while the other torques on it are
smaller than the brake's. Slips divide by max(|v|, 0.5 m/s), so standstill is finite.

The car moves in any direction: vx < 0 (rolling backwards, β beyond ±90°) and a full spin are
ordinary states, wheels may spin backwards, and nothing freezes: a braked car comes to rest
because its locked tires' forces oppose every sliding velocity (below 0.5 m/s they act like a
stiff damper). Rolling resistance and drag oppose the direction of travel. On a road with
grade or bank (:class:`~plant.models.state.Inputs`), gravity's in-plane components act on the
body and its normal component sets the loads; ``ax``/``ay`` of the state are the specific
force (tires and resistance over mass), what an accelerometer reads.
"""

from __future__ import annotations

import math
from math import atan, atan2, cos, exp, hypot, sin
from typing import NamedTuple

from espsim.dbc.units import GRAVITY
from espsim.plant.models.state import Driveline, Inputs, VehicleState, Wheels, new_state
from espsim.plant.models.tires import bilinear_lateral, pacejka_lateral
from espsim.plant.tires.wheel import WheelTire, reference_load_n
from espsim.plant.vehicle import Vehicle

V_EPS = 0.5
"""m/s: the smallest speed slips are divided by."""
V_RELAX = 3.0
"""m/s: below this speed the slip lag of the magic-formula tires fades out (its weight falls
with the speed, to 1/6 at the 0.5 m/s floor): a relaxation length turns a slow tire into a
lightly damped spring (a braked car on a bank rang at ±0.3 m/s² for 4 s; a car braked to rest
from reversing overshot to +0.4 m/s), so near standstill the tires act on their present slip,
as MF-Tyre's low-speed damping does."""
V_ROLL = 0.05
"""m/s: below this speed rolling resistance fades linearly to zero (it opposes motion, it
never drives the car backwards)."""


_WheelRow = tuple[float, float, float, float, float, float]
"""fz, fx, fy, alpha, kappa, mu of one wheel."""


class WheelForces(NamedTuple):
    """Per-wheel loads and tire forces (wheel frame) of one evaluation, FL FR RL RR."""

    fz: Wheels
    fx: Wheels
    fy: Wheels
    slip_angle: Wheels
    slip_ratio: Wheels
    mu: Wheels


def _lift(front: float, rear: float, lat_f: float, lat_r: float) -> tuple[float, float]:
    """Lateral transfer per wheel (N) of each axle once an inner wheel lifts: an axle carries
    at most its own load (``front``/``rear`` per wheel), the excess moves to the other axle
    (equal tracks), and beyond both the car is on two wheels (the roll moment unbalanced)."""
    excess = 0.0
    if abs(lat_f) > front:
        excess += abs(lat_f) - front
        lat_f = math.copysign(front, lat_f)
    if abs(lat_r) > rear:
        excess += abs(lat_r) - rear
        lat_r = math.copysign(rear, lat_r)
    direction = 1.0 if (lat_f + lat_r) >= 0.0 else -1.0
    room_f, room_r = front - abs(lat_f), rear - abs(lat_r)
    move = min(excess, room_f)
    lat_f += direction * move
    lat_r += direction * min(excess - move, room_r)
    return lat_f, lat_r


def gravity_in_plane(grade: float, bank: float, psi: float) -> tuple[float, float]:
    """Gravity's components along the body's x and y axes on a plane road, m/s².

    The road is the plane z = grade·X + bank·Y (slopes as rise over run); world X, Y and the
    heading ψ (rad) are taken in the plane, with X along its steepest rise in the X–Z plane.
    Exact for any slope: along X the component is −g·sin(atan(grade)).
    """
    m = math.sqrt(1.0 + grade * grade)
    n = math.sqrt(1.0 + grade * grade + bank * bank)
    g1 = -GRAVITY * grade / m  # along the in-plane X direction
    g2 = -GRAVITY * bank / (n * m)  # along the in-plane direction across it
    c, s = cos(psi), sin(psi)
    return c * g1 + s * g2, c * g2 - s * g1


def normal_share(grade: float, bank: float) -> float:
    """The share of the car's weight the road carries normal to itself (1 on a flat road)."""
    return 1.0 / math.sqrt(1.0 + grade * grade + bank * bank)


class FourWheel:
    """Four wheels with their tires and load transfer; the default model for SIL runs."""

    name = "four-wheel"

    def __init__(self, vehicle: Vehicle) -> None:
        body, tires, brakes, res = vehicle.body, vehicle.tires, vehicle.brakes, vehicle.resistance
        self.vehicle = vehicle
        m = self.mass = body.mass_kg
        self.iz = body.yaw_inertia_kgm2
        a, b = body.cg_to_front_axle_m, body.cg_to_rear_axle_m
        length = a + b
        t = body.track_width_m / 2.0
        self.positions = ((a, t), (a, -t), (-b, t), (-b, -t))
        self.radius = body.wheel_radius_m
        self.inertia = body.wheel_inertia_kgm2
        fz_front = m * GRAVITY * b / length / 2.0
        fz_rear = m * GRAVITY * a / length / 2.0
        self.static_fz = (fz_front, fz_front, fz_rear, fz_rear)
        # cornering stiffness per wheel per newton of load (stiffness grows with load)
        cf = tires.front_axle_cornering_stiffness_n_per_rad / 2.0 / fz_front
        cr = tires.rear_axle_cornering_stiffness_n_per_rad / 2.0 / fz_rear
        self.cornering_per_load = (cf, cf, cr, cr)
        self.slip_per_load = tires.longitudinal_stiffness_per_load
        self.pacejka = tires.lateral_model == "pacejka"
        self.alpha_sat = math.radians(tires.saturation_slip_angle_deg)
        self.shape = tires.pacejka_shape
        self.curvature = tires.pacejka_curvature
        gf, gr = brakes.front_torque_gain_nm_per_bar, brakes.rear_torque_gain_nm_per_bar
        self.torque_per_bar = (gf, gf, gr, gr)
        self.long_transfer = m * body.cg_height_m / length / 2.0  # per wheel, per m/s²
        lat = m * body.cg_height_m / body.track_width_m  # total, per m/s²
        share = body.roll_stiffness_front_share
        self.lat_transfer = (lat * share, lat * (1.0 - share))
        self.rolling = res.rolling_resistance_coefficient * m * GRAVITY
        self.drag = 0.5 * res.air_density_kg_m3 * res.drag_area_m2
        mu = vehicle.road.mu
        self.default_mu: Wheels = (mu, mu, mu, mu)
        # magic-formula: one tire object per wheel (right-hand tires mirrored) and the slip lag
        self.magic = tires.lateral_model == "magic-formula"
        self.wheel_tires: list[WheelTire] = []
        if self.magic:
            if vehicle.tire_model is None:
                raise ValueError(f"{vehicle.name}: magic-formula needs the tire of tires.tir_file")
            ref = reference_load_n(m)  # the road's μ is the peak at the mean static load
            left = WheelTire(vehicle.tire_model, False, ref)
            right = WheelTire(vehicle.tire_model, True, ref)
            self.wheel_tires = [left, right, left, right]
        self.sigma_kappa = tires.relaxation_length_longitudinal_m
        self.sigma_alpha = tires.relaxation_length_lateral_m

    def initial_state(self, speed_mps: float) -> VehicleState:
        """Driving straight at ``speed_mps`` on the default road, each wheel rolling freely:
        at the slip where its tire gives no longitudinal force (a Magic Formula tire's shifts
        put that a little off κ = 0)."""
        if not self.magic:
            w = speed_mps / self.radius
            return VehicleState(speed_mps, 0.0, 0.0, 0.0, 0.0, 0.0, (w, w, w, w))
        slips = [self.free_rolling_slip(i) for i in range(4)]
        spin = [speed_mps * (1.0 + k) / self.radius for k in slips]
        lagged = (*slips, 0.0, 0.0, 0.0, 0.0)
        return VehicleState(
            speed_mps,
            0.0,
            0.0,
            0.0,
            0.0,
            0.0,
            (spin[0], spin[1], spin[2], spin[3]),
            0.0,
            0.0,
            lagged,
        )

    def free_rolling_slip(self, wheel: int) -> float:
        """The slip ratio at which wheel ``wheel``'s tire gives Fx = 0 at its static load
        (Newton's method from κ = 0), for a magic-formula tire; 0 otherwise."""
        if not self.magic:
            return 0.0
        tire, fz, mu = self.wheel_tires[wheel], self.static_fz[wheel], self.default_mu[wheel]
        kappa = 0.0
        for _ in range(8):
            fx, _, slope = tire.evaluate(kappa, 0.0, fz, mu)
            if slope <= 0.0 or abs(fx) < 1e-9:
                break
            kappa -= fx / slope
        return kappa

    # -- tire forces -----------------------------------------------------------------------
    def loads(self, ax: float, ay: float, normal: float = 1.0) -> Wheels:
        """Wheel loads with longitudinal and lateral transfer, N: never negative, and always
        summing to m·g·``normal`` (the road's :func:`normal_share`). A wheel that would carry
        less than nothing lifts: the axle's lateral transfer stops at its whole load (inner
        wheel 0) and the rest of the roll moment goes to the other axle; an axle lifted by
        braking or accelerating gives its load to the other one. Until a wheel lifts, the plain
        transfer terms (bit for bit as before)."""
        f0, _, r0, _ = self.static_fz
        if normal != 1.0:
            f0, r0 = f0 * normal, r0 * normal
        lon = self.long_transfer * ax
        front = f0 - lon  # per wheel of the axle
        rear = r0 + lon
        if front < 0.0:  # the front axle lifts (hard acceleration): all on the rear
            rear, front = rear + front, 0.0
        elif rear < 0.0:  # the rear axle lifts (hard braking): all on the front
            front, rear = front + rear, 0.0
        lat_f = self.lat_transfer[0] * ay
        lat_r = self.lat_transfer[1] * ay
        if abs(lat_f) > front or abs(lat_r) > rear:
            lat_f, lat_r = _lift(front, rear, lat_f, lat_r)
        return front - lat_f, front + lat_f, rear - lat_r, rear + lat_r

    def forces(self, s: VehicleState, u: Inputs) -> WheelForces:
        """Loads, slips and tire forces (wheel frame) at state ``s`` — for checks and plots."""
        rows: list[_WheelRow] = []
        self._wheel_pass(s, u, 0.0, rows)
        return WheelForces(*(tuple(c) for c in zip(*rows, strict=True)))

    def _wheel_pass(
        self, s: VehicleState, u: Inputs, dt: float, rows: list[_WheelRow] | None = None
    ) -> tuple[float, float, float, list[float], tuple[float, ...]]:
        """One pass over the wheels: tire forces, their sum on the body and the spin after
        ``dt``. Returns (Fx, Fy, Mz on the body, new wheel speeds, the magic-formula tires'
        lagged slips for the next state: κ' ×4 then tan α' ×4, empty for the other curves);
        with ``rows``, appends each wheel's (fz, fx, fy, alpha, kappa, mu).
        """
        vx, vy, r = s.vx, s.vy, s.r
        delta = u.steer_rad
        cd, sd = cos(delta), sin(delta)
        mus = u.mu or self.default_mu
        if u.grade != 0.0 or u.bank != 0.0:
            fzs = self.loads(s.ax, s.ay, normal_share(u.grade, u.bank))
        else:
            fzs = self.loads(s.ax, s.ay)
        radius, inertia = self.radius, self.inertia
        pacejka, sat = self.pacejka, self.alpha_sat
        shape, curvature = self.shape, self.curvature
        slip_per_load, cornering = self.slip_per_load, self.cornering_per_load
        torque_per_bar, brake_bar, omega = self.torque_per_bar, u.brake_bar, s.omega
        drive = u.drive_nm
        line = u.driveline
        coupled = line is not None
        shares = line.shares if line is not None else drive
        free_spin = [0.0, 0.0, 0.0, 0.0]  # coupled: each driven wheel's spin without drive
        per_nm = [0.0, 0.0, 0.0, 0.0]  # ... and its spin per N·m of drive (0: held)
        magic, wheel_tires = self.magic, self.wheel_tires
        sigma_k, sigma_a = self.sigma_kappa, self.sigma_alpha
        lagged = s.tire_slip
        lag = magic and len(lagged) == 8 and (sigma_k > 0.0 or sigma_a > 0.0)
        relaxed = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
        fx_body = fy_body = mz = 0.0
        omega_new = [0.0, 0.0, 0.0, 0.0]
        for i, (xi, yi) in enumerate(self.positions):
            # -- tire forces --
            vxi = vx - r * yi
            vyi = vy + r * xi
            if i < 2:
                vxw = vxi * cd + vyi * sd
                vyw = vyi * cd - vxi * sd
            else:
                vxw, vyw = vxi, vyi
            vden = abs(vxw)
            if vden < V_EPS:
                vden = V_EPS
            kappa = (omega[i] * radius - vxw) / vden
            fz = fzs[i]
            if magic:  # (the slip angle itself only for the rows)
                # slip lag over the distance rolled (exact for constant slip: no overshoot)
                tan_alpha = vyw / vden
                if lag:
                    fade = vden / V_RELAX if vden < V_RELAX else 1.0
                    lag_k = fade * exp(-vden * dt / sigma_k) if sigma_k > 0.0 else 0.0
                    lag_a = fade * exp(-vden * dt / sigma_a) if sigma_a > 0.0 else 0.0
                    kappa = kappa + (lagged[i] - kappa) * lag_k
                    tan_alpha = tan_alpha + (lagged[i + 4] - tan_alpha) * lag_a
                else:
                    lag_k = 0.0
                alpha = -atan(tan_alpha) if rows is not None else 0.0
                relaxed[i], relaxed[i + 4] = kappa, tan_alpha
                fx, fy, dfx = wheel_tires[i].evaluate(kappa, tan_alpha, fz, mus[i])
                dfx *= 1.0 - lag_k  # ∂κ'/∂κ of this step
            else:
                alpha = atan2(-vyw, vden)
                limit = mus[i] * fz
                c_alpha = cornering[i] * fz
                if pacejka:
                    fy0 = pacejka_lateral(alpha, c_alpha, limit, shape, curvature)
                else:
                    fy0 = bilinear_lateral(alpha, c_alpha, sat)
                c_kappa = slip_per_load * fz
                fx0 = c_kappa * kappa
                mag = hypot(fx0, fy0)
                if mag > limit:
                    scale = limit / mag
                    fx, fy = fx0 * scale, fy0 * scale
                    dfx = c_kappa * scale * (fy0 / mag) ** 2
                else:
                    fx, fy, dfx = fx0, fy0, c_kappa
            if rows is not None:
                rows.append((fz, fx, fy, alpha, kappa, mus[i]))
            # -- body forces and wheel spin --
            if i < 2:
                bx = fx * cd - fy * sd
                by = fx * sd + fy * cd
            else:
                bx, by = fx, fy
            fx_body += bx
            fy_body += by
            mz += xi * by - yi * bx
            brake = torque_per_bar[i] * brake_bar[i]
            # J ω̇ = T_drive − Fx·R ∓ T_brake ; ∂(ω̇)/∂ω = −R² (dFx/dκ) / (J·vden)
            net = drive[i] - fx * radius
            w0 = omega[i]
            if w0 > 0.0 or (w0 == 0.0 and net > brake):
                rate = (net - brake) / inertia  # spinning (or breaking away) forwards
            elif w0 < 0.0 or net < -brake:
                rate = (net + brake) / inertia  # spinning (or breaking away) backwards
            else:
                continue  # at rest, held by the brake: ω stays 0
            stiff = radius * radius * dfx / (inertia * vden)
            if coupled and shares[i] > 0.0:  # solved with the driveline below
                free_spin[i] = w0 + dt * (rate - drive[i] / inertia) / (1.0 + dt * stiff)
                per_nm[i] = dt / (inertia * (1.0 + dt * stiff))
                continue
            w = w0 + dt * rate / (1.0 + dt * stiff)
            if brake > 0.0 and w * w0 < 0.0:
                w = 0.0  # the brake stops the wheel; it never reverses it
            omega_new[i] = w
        if line is not None and dt > 0.0:  # (dt 0: the forces only)
            self._driveline(line, omega, free_spin, per_nm, brake_bar, dt, omega_new)
        return fx_body, fy_body, mz, omega_new, tuple(relaxed) if magic else ()

    def _driveline(
        self,
        line: Driveline,
        omega: Wheels,
        free_spin: list[float],
        per_nm: list[float],
        brake_bar: Wheels,
        dt: float,
        omega_new: list[float],
    ) -> None:
        """The driven wheels' new spins (into ``omega_new``) with the driveline's inertia J_d,
        linearly implicit: ω_i' = free_i + per_nm_i·g_i·T for the torque T the driveline
        passes on, and (J_d/dt + c)(ω_d' − ω_d) = T_in − T with ω_d' = Σ g_i·ω_i'."""
        g = line.shares
        weight = line.inertia_kgm2 / dt + line.damping_nm_s_per_rad
        free = compliance = before = 0.0
        for i in range(4):
            if g[i] > 0.0:
                free += g[i] * free_spin[i]
                compliance += g[i] * g[i] * per_nm[i]
                before += g[i] * omega[i]
        passed = (line.torque_nm - weight * (free - before)) / (1.0 + weight * compliance)
        torque_per_bar = self.torque_per_bar
        for i in range(4):
            if g[i] > 0.0:
                w = free_spin[i] + per_nm[i] * g[i] * passed
                w0 = omega[i]
                if brake_bar[i] > 0.0 and torque_per_bar[i] > 0.0 and w * w0 < 0.0:
                    w = 0.0  # the brake stops the wheel; it never reverses it
                omega_new[i] = w

    # -- integration -----------------------------------------------------------------------
    def step(self, s: VehicleState, u: Inputs, dt: float) -> VehicleState:
        """Advance by ``dt`` seconds (semi-implicit Euler; wheels linearly implicit)."""
        fx_body, fy_body, mz, omega_new, tire_slip = self._wheel_pass(s, u, dt)
        vx, vy, r = s.vx, s.vy, s.r
        resist = 0.0
        if vx > V_ROLL:  # (bit for bit the forward-only model's resistance above V_ROLL)
            resist = self.rolling + self.drag * vx * vx
        elif vx != 0.0:
            resist = self.rolling * max(-1.0, vx / V_ROLL) + self.drag * vx * abs(vx)
        ax = (fx_body - resist) / self.mass
        ay = fy_body / self.mass
        gx = gy = 0.0
        if u.grade != 0.0 or u.bank != 0.0:
            gx, gy = gravity_in_plane(u.grade, u.bank, s.psi)
        vx_n = vx + dt * (ax + gx + vy * r)
        vy_n = vy + dt * (ay + gy - vx * r)
        r_n = r + dt * (mz + u.yaw_moment_nm) / self.iz
        psi_n = s.psi + dt * r_n
        c, sn = cos(psi_n), sin(psi_n)
        x_n = s.x + dt * (vx_n * c - vy_n * sn)
        y_n = s.y + dt * (vx_n * sn + vy_n * c)
        o = omega_new
        wheels = (o[0], o[1], o[2], o[3])
        return new_state(vx_n, vy_n, r_n, x_n, y_n, psi_n, wheels, ax, ay, tire_slip)
