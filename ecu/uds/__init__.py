"""espsim's UDS (ISO 14229-1) diagnostic server: :class:`UdsServer` over an ECU seen through
:class:`~espsim.ecu.uds.view.EcuDiagnostics` (:func:`~espsim.ecu.uds.adapter.ecu_diagnostics`
for espsim's ECU node)."""

from espsim.ecu.uds.config import UdsConfig
from espsim.ecu.uds.server import UdsServer
from espsim.ecu.uds.view import EcuDiagnostics, LiveValues

__all__ = ["EcuDiagnostics", "LiveValues", "UdsConfig", "UdsServer"]
