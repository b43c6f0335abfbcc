"""Compiled or pure Python: which of espsim's modules run as mypyc-compiled C extensions.

A normal install compiles the modules that run per frame and per step (``setup.py``); the
``.py`` sources are installed beside them. ``ESPSIM_PURE_PYTHON=1`` in the environment makes
every espsim module load from its source instead (for a debugger, a profiler, monkeypatching,
or to compare the two): each package's ``__init__`` imports this module first, which puts a
source-only finder in front of Python's import system. Never compiled itself.
"""

from __future__ import annotations

import importlib.machinery
import importlib.util
import os
import sys
from collections.abc import Sequence
from pathlib import Path
from types import ModuleType

NAMESPACE = "espsim"
PACKAGES = tuple(f"{NAMESPACE}.{top}" for top in ("dbc", "ecu", "plant", "hil"))
ENVIRONMENT_VARIABLE = "ESPSIM_PURE_PYTHON"
_SOURCE_ONLY = (importlib.machinery.SourceFileLoader, importlib.machinery.SOURCE_SUFFIXES)


class SourceFinder:
    """A meta-path finder that finds espsim's submodules as ``.py`` files only."""

    @classmethod
    def find_spec(
        cls, fullname: str, path: Sequence[str] | None = None, target: ModuleType | None = None
    ) -> importlib.machinery.ModuleSpec | None:
        if path is None or not _ours(fullname):
            return None
        for entry in path:
            spec = importlib.machinery.FileFinder(entry, _SOURCE_ONLY).find_spec(fullname, target)
            if spec is not None:
                return spec
        return None


def _ours(fullname: str) -> bool:
    """``fullname`` is a module of one of espsim's packages (or the package itself)."""
    return any(fullname == p or fullname.startswith(p + ".") for p in PACKAGES)


def pure_python_requested() -> bool:
    """True when ``ESPSIM_PURE_PYTHON`` asks for the sources (any value but empty or 0)."""
    return os.environ.get(ENVIRONMENT_VARIABLE, "").strip() not in ("", "0")


def compiled_modules() -> list[str]:
    """espsim modules loaded from compiled extensions in this process (dotted names)."""
    suffixes = tuple(importlib.machinery.EXTENSION_SUFFIXES)
    return sorted(
        name
        for name, module in list(sys.modules.items())
        if _ours(name) and str(getattr(module, "__file__", "") or "").endswith(suffixes)
    )


def installed_compiled_modules() -> list[str]:
    """espsim modules with a compiled extension installed beside their source."""
    suffixes = importlib.machinery.EXTENSION_SUFFIXES  # the longest, most specific first
    found = []
    for package in PACKAGES:
        spec = importlib.util.find_spec(package)
        if spec is None or not spec.submodule_search_locations:
            continue
        for root in spec.submodule_search_locations:
            for file in Path(root).rglob("*"):
                suffix = next((x for x in suffixes if file.name.endswith(x)), None)
                if suffix is not None:
                    parts = file.relative_to(root).with_name(file.name[: -len(suffix)]).parts
                    found.append(".".join((package, *parts)))
    return sorted(set(found))


def build_info() -> dict[str, object]:
    """What runs: compiled modules installed, whether the sources were forced."""
    installed = installed_compiled_modules()
    forced = pure_python_requested()
    return {
        "compiled": bool(installed) and not forced,
        "compiled_modules_installed": len(installed),
        "pure_python_forced": forced,
    }


def install() -> None:
    """Put :class:`SourceFinder` first when ``ESPSIM_PURE_PYTHON`` asks for it (idempotent)."""
    if pure_python_requested() and SourceFinder not in sys.meta_path:
        sys.meta_path.insert(0, SourceFinder)


install()
