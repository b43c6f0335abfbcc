"""The virtual CAN bus: the socketcand server, the in-process bus, the gateway, opening buses."""
