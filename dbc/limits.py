"""The limits that keep every run's memory and time bounded, in one place.

The command-line options (``hil/commands/options.py`` :class:`Range`) and the parameter-file
checks (``dbc/paramfile.py``) read them; the README's "Errors, exits and limits" table lists
them. Each is a ceiling on what a user can ask for, not a typical value.
"""

from __future__ import annotations

MAX_PARAMETER_FILE_BYTES = 1 << 20
"""bytes: a parameter file (TOML) larger than 1 MiB is refused before it is read (the
packaged ones are under 10 kB; ``/dev/zero`` or a log given by mistake would never end)."""

MAX_PARAMETER_MAGNITUDE = 1e8
"""A number in a parameter file whose magnitude exceeds this is refused whatever its key (the
largest packaged value is a cornering stiffness of 1.8e5 N/rad); keys with a physical bound
check tighter ranges of their own."""

MAX_LOCKSTEP_DURATION_S = 28800.0
"""s of simulated time of one lockstep run (``espsim run --lockstep``, ``run_lockstep``): a
working day (8 h). Only a streaming scenario (the ``soak`` kind) may run that long: its run
keeps bounded state (measured: the 8 h soak's figures are in the README's "Long runs and
soak"); the others keep their whole trace, see :data:`MAX_TRACE_DURATION_S`."""

MAX_TRACE_DURATION_S = 600.0
"""s of simulated time of a lockstep run that keeps its whole trace in memory (every kind but
``soak``; a scenario's ``duration_s``, ``espsim series``): measured peak RSS 136 MB at 60 s,
218 MB at 300 s, so ≈ 0.33 MB per simulated s, ≈ 0.3 GB at 600 s."""

MAX_REALTIME_DURATION_S = 3600.0
"""s of one real-time run (``espsim run``, ``espsim plant``): an hour of wall-clock time, the
truth trace and the bus log of it."""

MAX_NODE_DURATION_S = 86400.0
"""s of ``espsim ecu --duration`` and ``espsim dump --duration``: a day."""

MIN_RUN_DURATION_S = 0.05
"""s: the shortest run, five ECU cycles (shorter runs have no cycle to report)."""

MAX_SCHEDULE_POINTS = 1000
"""Speeds of the ECU's LQR gain table at most (one Riccati solution each, ≈ 0.4 ms; the
packaged calibrations use 66)."""

MIN_SERIES_A = 1.5
MAX_SERIES_A = 20.0
"""``espsim series --max-a``: the series starts at 1.5 A and steps by 0.5 A, so 20 A is at
most 38 amplitudes × 2 directions × ESP off and on = 152 lockstep runs (FMVSS 126 stops at
6.5 A or 270°, whichever is greater)."""

MASS_RANGE_KG = (100.0, 50000.0)
"""kg: a vehicle's (and an ECU calibration's nominal) mass, from a light quadricycle to a
loaded heavy truck."""

CG_HEIGHT_RANGE_M = (0.0, 3.0)
"""m: the CG above the ground; besides, it must stay below the track width (static stability
factor t/2h above 0.5: a car with a higher CG tips over at under 0.5 g)."""

SCHEDULE_SPEED_RANGE_MPS = (0.1, 100.0)
"""m/s: the speeds of the ECU's LQR gain table (100 m/s = 360 km/h)."""


def cg_height_problem(cg_height_m: float, track_width_m: float) -> str | None:
    """Why a CG height is impossible beside its track width (see :data:`CG_HEIGHT_RANGE_M`),
    or None."""
    if cg_height_m < track_width_m:
        return None
    return (
        f"{cg_height_m!r} m is not below the track width ({track_width_m!r} m): the car would "
        f"tip over at {track_width_m / (2 * cg_height_m):.2f} g; a car's CG is under half of it"
    )
