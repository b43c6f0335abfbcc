"""The environment of a child process that must find the same Python modules as this one."""

from __future__ import annotations

import os
import sys


def plugin_environment(ecu: str) -> dict[str, str] | None:
    """The environment of an ECU process that loads ``module:Class``: this process's
    ``sys.path`` appended to ``PYTHONPATH``, so the child finds the module where this process
    found it (a test's module, say). None (inherit) for other names."""
    if ":" not in ecu:
        return None
    env = dict(os.environ)
    paths = [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p]
    paths += [p for p in sys.path if p and os.path.isdir(p) and p not in paths]
    env["PYTHONPATH"] = os.pathsep.join(paths)
    return env
