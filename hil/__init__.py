"""Everything that runs espsim: the command line, and later bus server, processes, scenarios,
logs, reports and the pytest plugin."""

import espsim.dbc.pure_python  # noqa: F401  # first: ESPSIM_PURE_PYTHON acts on every import
