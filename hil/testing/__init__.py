"""The SIL rig for tests: the plant + ECU pair, faults, frame helpers, the pytest plugin."""
