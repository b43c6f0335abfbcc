"""The ESP ECU: input validation, state estimation, reference model, controller, allocation."""

import espsim.dbc.pure_python  # noqa: F401  # first: ESPSIM_PURE_PYTHON acts on every import
