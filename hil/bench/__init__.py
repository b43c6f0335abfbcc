"""Benchmarks and their targets (``espsim bench``); not part of the test suite."""
