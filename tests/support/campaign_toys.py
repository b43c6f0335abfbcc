"""Picklable run functions for executor tests: module-level, importable by a Dask worker
(which needs ``tests/support`` on its PYTHONPATH)."""

from __future__ import annotations

import os
import random
import time

from espsim.hil.campaign.spec import RunSpec


def toy_row(run: RunSpec) -> dict[str, object]:
    """A row that depends only on the run: a seeded draw and the parameters."""
    started = time.perf_counter()
    rng = random.Random(run.seed)
    delay = float(run.params.get("sleep_s", 0.0))  # type: ignore[arg-type]
    if delay:
        time.sleep(delay)
    draw = rng.random()
    return {
        "run_id": run.run_id,
        "index": run.index,
        "seed": run.seed,
        **run.params,
        "verdict": "pass" if draw < 0.5 else "fail",
        "error": "",
        "wall_s": time.perf_counter() - started,
        "worker": os.getpid(),
        "m.draw": draw,
    }


def toy_raises(run: RunSpec) -> dict[str, object]:
    """Raises for odd indices (a broken run function), a row otherwise."""
    if run.index % 2:
        raise ValueError(f"run {run.run_id} is odd")
    return toy_row(run)
