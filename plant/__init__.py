"""The plant: vehicle dynamics, tires, brake hydraulics and sensors."""

import espsim.dbc.pure_python  # noqa: F401  # first: ESPSIM_PURE_PYTHON acts on every import
