"""Plug-ins by name: the ECU algorithm (``--ecu NAME``) and the components a calibration names
(``[controller] yaw_controller``, ``[estimator] side_slip``).

A name is looked up, in this order, as

1. a packaged one (:data:`ECUS`, :data:`YAW_CONTROLLERS`, :data:`SIDE_SLIP_ESTIMATORS`);
2. an entry point of the kind's group (``espsim.ecus``, ``espsim.yaw_controllers``,
   ``espsim.side_slip_estimators``) of an installed distribution, e.g. in its
   ``pyproject.toml``: ``[project.entry-points."espsim.ecus"] my-esp = "my_pkg.esp:MyEsp"``;
3. ``module:attribute`` (``attribute`` may be dotted) importable from ``sys.path``.

Where a caller holds the object itself (a class in a test), it is used as given. The
interfaces the objects implement are in :mod:`espsim.ecu.interface`.
"""

from __future__ import annotations

import importlib
from collections.abc import Mapping
from dataclasses import dataclass
from importlib.metadata import entry_points
from typing import Any

from espsim.dbc.errors import EspsimError


class PluginError(EspsimError, LookupError):
    """A plug-in name that resolves to nothing usable; the message says which and why."""


@dataclass(frozen=True)
class PluginKind:
    """One kind of plug-in: what it is called in messages, its entry-point group and its
    packaged names (``module:attribute``; None: the built-in default that needs no object)."""

    what: str
    group: str
    packaged: Mapping[str, str | None]

    def names(self) -> list[str]:
        """Packaged names, then the installed entry points' names."""
        extra = sorted(ep.name for ep in entry_points(group=self.group))
        return list(self.packaged) + [n for n in extra if n not in self.packaged]


ECUS = PluginKind(
    "ECU",
    "espsim.ecus",
    {"espsim": "espsim.ecu.esp:EspFunction", "pd": "espsim.ecu.pd:pd_ecu"},
)
"""ECU algorithms: called as ``factory(calibration, enabled=...)`` (see
:class:`~espsim.ecu.interface.EcuAlgorithm`)."""
YAW_CONTROLLERS = PluginKind(
    "yaw controller",
    "espsim.yaw_controllers",
    {"lqr": "espsim.ecu.control:lqr_controller", "pd": "espsim.ecu.pd:PdYawController"},
)
"""ESC yaw controllers: called as ``factory(calibration, model)`` (see
:class:`~espsim.ecu.interface.YawControl`)."""
SIDE_SLIP_ESTIMATORS = PluginKind(
    "side-slip estimator",
    "espsim.side_slip_estimators",
    {"kinematic": "espsim.ecu.side_slip:SideSlipEstimator", "filter": None},
)
"""Side-slip estimators: called as ``factory(model)`` (see
:class:`~espsim.ecu.interface.SideSlipEstimate`); ``filter`` is the state filter's own vy."""


def reference(obj: object) -> str:
    """``module:qualname`` of a class or function, for a child process to load it again; a
    clear error where that cannot work (defined inside a function, or in ``__main__``)."""
    module = getattr(obj, "__module__", None)
    qualname = getattr(obj, "__qualname__", None)
    if not module or not qualname or "<locals>" in qualname or module == "__main__":
        raise PluginError(
            f"{obj!r} cannot be loaded by another process: define it at the top level of an "
            "importable module and name it as module:Class"
        )
    return f"{module}:{qualname}"


def load(kind: PluginKind, name: str | object) -> Any:
    """The object ``name`` stands for (None for a built-in default such as ``filter``);
    :class:`PluginError` naming the name, the kind and the cause when it cannot be loaded."""
    if not isinstance(name, str):
        if not callable(name):
            raise PluginError(f"{kind.what} {name!r} is not a class or function")
        return name
    if name in kind.packaged:
        target = kind.packaged[name]
        return None if target is None else _import(kind, name, target)
    for ep in entry_points(group=kind.group, name=name):
        try:
            return _callable(kind, name, ep.load())
        except PluginError:
            raise
        except Exception as exc:
            raise PluginError(
                f"{kind.what} {name!r} (entry point {ep.value} in group {kind.group}) failed "
                f"to load: {type(exc).__name__}: {exc}"
            ) from exc
    if ":" in name:
        return _import(kind, name, name)
    raise PluginError(
        f"unknown {kind.what} {name!r}: give one of {', '.join(kind.names())} (packaged or "
        f"installed in the entry-point group {kind.group}) or module:Class"
    )


def validate(kind: PluginKind, name: str | object) -> None:
    """:class:`PluginError` unless ``name`` loads; packaged names are not imported (their
    modules may be heavy: the ECU's import scipy)."""
    if isinstance(name, str) and name in kind.packaged:
        return
    load(kind, name)


def check_name(kind: PluginKind) -> Any:
    """A parameter-file check (:func:`espsim.dbc.paramfile.param`) that the name loads
    (packaged names are not imported here: that waits until the ECU is built)."""

    def check(value: str) -> str | None:
        try:
            validate(kind, value)
        except PluginError as exc:
            return f"does not name a {kind.what}: {exc}"
        return None

    return check


def _import(kind: PluginKind, name: str, target: str) -> Any:
    module_name, _, attribute = target.partition(":")
    if not module_name or not attribute:
        raise PluginError(f"{kind.what} {name!r}: write module:Class (both parts)")
    try:
        obj: Any = importlib.import_module(module_name)
    except Exception as exc:
        raise PluginError(
            f"{kind.what} {name!r}: cannot import module {module_name!r}: "
            f"{type(exc).__name__}: {exc}"
        ) from exc
    for part in attribute.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise PluginError(
                f"{kind.what} {name!r}: module {module_name!r} has no attribute {attribute!r}"
            ) from None
    return _callable(kind, name, obj)


def _callable(kind: PluginKind, name: str, obj: Any) -> Any:
    if not callable(obj):
        raise PluginError(f"{kind.what} {name!r} is {obj!r}, not a class or function")
    return obj
