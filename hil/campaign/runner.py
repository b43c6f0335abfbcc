"""Running a campaign: the runs not yet recorded, on an executor, each row written as it
completes, a progress bar, a stop signal handled, and the summary.

SIGINT, SIGTERM and SIGHUP stop a campaign alike (:mod:`espsim.hil.loop.interrupt`): the rows
written so far are kept, the workers are stopped, and the same command resumes.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, TypedDict

from espsim.hil.campaign.results import ResultsWriter

if TYPE_CHECKING:
    from espsim.hil.campaign.executors import Executor, Row
    from espsim.hil.campaign.spec import RunSpec


class Summary(TypedDict):
    """What ``espsim campaign --json`` prints."""

    campaign: str
    runs: int
    """Runs in the campaign (after filters)."""
    done: int
    """Runs recorded in the results (this time and before)."""
    skipped: int
    """Runs recorded before this invocation, not run again."""
    ran: int
    """Runs completed by this invocation."""
    passed: int
    failed: int
    no_verdict: int
    """Runs without error whose scenario gives no pass/fail verdict."""
    errors: int
    missing: int
    """Runs not recorded (an interrupted campaign): rerunning the command does them."""
    runs_per_minute: float | None
    wall_s: float
    executor: str
    results: str
    parquet: str | None
    plots: list[str]
    interrupted: str | None
    """The signal that stopped it, or ``worker lost``; None when it ran to its end."""


@dataclass
class Outcome:
    """The rows of a campaign's runs (in run order) and how the invocation ended."""

    rows: list[Row]
    skipped: int
    ran: int
    wall_s: float
    interrupted: str | None = None
    lost: str | None = None
    """What :class:`~espsim.hil.campaign.executors.WorkerLostError` said, if a worker died."""
    exit_code: int = 0
    notes: list[str] = field(default_factory=list)


def run_campaign(
    runs: Sequence[RunSpec],
    executor: Executor,
    writer: ResultsWriter,
    fn: Callable[[RunSpec], Row] | None = None,
    *,
    progress: bool | None = None,
    label: str = "campaign",
) -> Outcome:
    """Run the runs of ``runs`` that ``writer`` has no row for; ``progress``: a tqdm bar on
    stderr (None: when stderr is a terminal). Stop signals end it cleanly (exit 128 + the
    signal); the executor is always closed."""
    from tqdm import tqdm

    from espsim.hil.campaign.execute import execute_run
    from espsim.hil.campaign.executors import WorkerLostError
    from espsim.hil.loop.interrupt import RunInterrupted, StopSignals

    fn = fn or execute_run
    done = {str(r["run_id"]) for r in writer.rows}
    todo = [r for r in runs if r.run_id not in done]
    outcome = Outcome([], len(runs) - len(todo), 0, 0.0)
    disable = None if progress is None else not progress
    bar = tqdm(
        total=len(runs),
        initial=outcome.skipped,
        desc=label,
        unit="run",
        file=sys.stderr,
        disable=disable,
        dynamic_ncols=True,
    )
    start = time.perf_counter()
    with StopSignals().installed() as signals:
        try:
            with signals.armed():
                for row in executor.imap(fn, todo):
                    writer.write(row)
                    outcome.ran += 1
                    bar.update(1)
        except RunInterrupted as exc:
            outcome.interrupted, outcome.exit_code = exc.name, exc.exit_code
        except WorkerLostError as exc:
            outcome.lost, outcome.exit_code = str(exc), 1
        finally:
            executor.close()
            bar.close()
    outcome.wall_s = time.perf_counter() - start
    ids = {r.run_id: r.index for r in runs}
    outcome.rows = sorted(
        (r for r in writer.rows if str(r["run_id"]) in ids), key=lambda r: ids[str(r["run_id"])]
    )
    others = len(writer.rows) - len(outcome.rows)
    if others:
        outcome.notes.append(f"{others} rows of runs not in this campaign kept in {writer.path}")
    return outcome


def summarise(
    name: str,
    runs: Sequence[RunSpec],
    outcome: Outcome,
    *,
    executor: str,
    results: Path,
    parquet: Path | None = None,
    plots: Sequence[Path] = (),
) -> Summary:
    rows = outcome.rows
    errors = sum(1 for r in rows if r.get("error"))
    clean = [r for r in rows if not r.get("error")]
    minutes = outcome.wall_s / 60.0
    return {
        "campaign": name,
        "runs": len(runs),
        "done": len(rows),
        "skipped": outcome.skipped,
        "ran": outcome.ran,
        "passed": sum(1 for r in clean if r.get("verdict") == "pass"),
        "failed": sum(1 for r in clean if r.get("verdict") == "fail"),
        "no_verdict": sum(1 for r in clean if r.get("verdict") not in ("pass", "fail")),
        "errors": errors,
        "missing": len(runs) - len(rows),
        "runs_per_minute": outcome.ran / minutes if outcome.ran and minutes > 0 else None,
        "wall_s": outcome.wall_s,
        "executor": executor,
        "results": str(results),
        "parquet": None if parquet is None else str(parquet),
        "plots": [str(p) for p in plots],
        "interrupted": outcome.interrupted or ("worker lost" if outcome.lost else None),
    }


def summary_lines(summary: Summary) -> list[str]:
    """The summary as ``espsim campaign`` prints it."""
    rate = summary["runs_per_minute"]
    lines = [
        f"campaign {summary['campaign']}: {summary['done']} of {summary['runs']} runs done "
        f"({summary['ran']} now, {summary['skipped']} skipped as already done) on "
        f"{summary['executor']}",
        f"passed {summary['passed']}, failed {summary['failed']}, no verdict "
        f"{summary['no_verdict']}, errors {summary['errors']}; "
        + (f"{rate:.1f} runs per minute" if rate is not None else "no runs now"),
        f"results: {summary['results']}"
        + (f" and {summary['parquet']}" if summary["parquet"] else ""),
    ]
    lines += [f"plot: {p}" for p in summary["plots"]]
    return lines
