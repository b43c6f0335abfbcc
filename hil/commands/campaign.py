"""``espsim campaign FILE.toml``: a sweep over a matrix of run parameters, on the local cores
or a Dask cluster, resumable, with a results table and plots."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any

from espsim.hil.commands.options import Range, ranged

if TYPE_CHECKING:
    from espsim.hil.campaign.executors import Executor
    from espsim.hil.campaign.spec import Campaign, RunSpec

DESCRIPTION = (
    "Run every combination of a campaign file's parameter matrix (scenario fields, vehicle, "
    "calibration, ECU, mu, seed, fault, ESP on/off) as a lockstep run, on all local cores or "
    "a Dask cluster. Each row is written to DIR/results.csv as its run completes; rerunning "
    "the same command resumes (only the runs not recorded run). Exit 0 when every run is "
    "recorded without error, 1 when some run raised or a worker died, 130 on Ctrl-C."
)
WORKERS_RANGE = Range(1, 1024, integer=True)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options of ``espsim campaign``."""
    parser.add_argument("file", type=Path, metavar="FILE.toml", help="the campaign file")
    parser.add_argument(
        "--workers",
        metavar="N",
        **ranged(
            WORKERS_RANGE,
            "local worker processes (default: every core; 1: in this process); with --dask "
            "local: the LocalCluster's",
        ),
    )
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        help="run on the Dask scheduler at ADDRESS (tcp://host:8786), or 'local' for a "
        "LocalCluster on this machine (needs espsim[dask])",
    )
    parser.add_argument(
        "--dry-run", action="store_true", help="print the runs (index, id, seed, parameters)"
    )
    parser.add_argument(
        "--out", type=Path, metavar="DIR", help="results folder (default: campaign-<name>)"
    )
    parser.add_argument(
        "--retry-errors",
        action="store_true",
        help="run again the runs recorded with an error (default: they count as done)",
    )
    parser.add_argument(
        "--plot",
        nargs=2,
        metavar=("X", "Y"),
        help="the parameters of the pass/fail heatmap's axes (default: the file's plot key)",
    )
    parser.add_argument("--no-plot", action="store_true", help="write no plots")
    parser.add_argument("--json", action="store_true", help="print the summary as one JSON object")
    parser.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from espsim.dbc.errors import ParameterError
    from espsim.hil.campaign.spec import load_campaign

    campaign = load_campaign(args.file)
    runs = campaign.runs()
    if args.dry_run:
        print_runs(runs, args.json)
        return 0
    plot = tuple(args.plot) if args.plot else campaign.plot
    if args.plot:
        names = set(runs[0].params) if runs else set()
        for name in args.plot:
            if name not in names:
                raise ParameterError("--plot", "", f"{name!r} is not a parameter of the runs")
    out: Path = args.out or Path(f"campaign-{campaign.name}")
    executor, label = make_executor(args)
    return run_and_report(campaign, runs, executor, label, out, args, plot)


def make_executor(args: argparse.Namespace) -> tuple[Executor, str]:
    """The executor the options ask for and how the summary names it."""
    from espsim.dbc.errors import ParameterError
    from espsim.hil.campaign.executors import LocalPool

    if args.dask is not None:
        from espsim.hil.campaign.dask_pool import LOCAL, DaskExecutor

        if args.workers is not None and args.dask != LOCAL:
            raise ParameterError(
                "--workers", "", "is for the local pool or --dask local, not a scheduler's"
            )
        workers = None if args.workers is None else int(args.workers)
        executor = DaskExecutor(args.dask, workers=workers)
        if args.dask == LOCAL:
            return executor, f"a Dask LocalCluster of {executor.workers} workers"
        return executor, f"Dask at {args.dask}"
    pool = LocalPool(None if args.workers is None else int(args.workers))
    return pool, f"{pool.workers} local worker{'s' if pool.workers != 1 else ''}"


def run_and_report(
    campaign: Campaign,
    runs: list[RunSpec],
    executor: Executor,
    label: str,
    out: Path,
    args: argparse.Namespace,
    plot: Any,
) -> int:
    from espsim.hil.campaign.results import CSV_NAME, PARQUET_NAME, ResultsWriter, write_parquet
    from espsim.hil.campaign.runner import run_campaign, summarise, summary_lines

    csv_path = out / CSV_NAME
    with ResultsWriter(csv_path, retry_errors=args.retry_errors) as writer:
        outcome = run_campaign(runs, executor, writer, label=campaign.name)
        complete = outcome.interrupted is None and outcome.lost is None
        if complete:
            writer.sort()
    # the Parquet copy mirrors the CSV whenever the command ends (interrupted too)
    parquet = write_parquet(outcome.rows, out / PARQUET_NAME) if outcome.rows else None
    plots = make_plots(outcome.rows, out, plot) if complete and not args.no_plot else []
    summary = summarise(
        campaign.name,
        runs,
        outcome,
        executor=label,
        results=csv_path,
        parquet=parquet,
        plots=plots,
    )
    if args.json:
        print(json.dumps(summary, indent=2))
    else:
        print("\n".join(summary_lines(summary)))
    for note in outcome.notes:
        print(f"espsim: {note}", file=sys.stderr)
    again = f"rerun the same command to resume ({summary['missing']} runs to go)"
    if outcome.interrupted:
        print(f"espsim: interrupted by {outcome.interrupted}; {again}", file=sys.stderr)
        return outcome.exit_code
    if outcome.lost:
        print(f"espsim: error: {outcome.lost}", file=sys.stderr)
        return 1
    if summary["errors"]:
        print(
            f"espsim: {summary['errors']} runs raised an error (the error column of "
            f"{csv_path}); --retry-errors runs them again",
            file=sys.stderr,
        )
        return 1
    return 0


def make_plots(rows: list[dict[str, object]], out: Path, plot: Any) -> list[Path]:
    """The campaign's plots, if this build has them (:mod:`espsim.hil.campaign.plots`)."""
    try:
        from espsim.hil.campaign.plots import plot_campaign
    except ModuleNotFoundError as exc:
        if exc.name != "espsim.hil.campaign.plots":
            raise
        print("espsim: plots: not available in this build of espsim", file=sys.stderr)
        return []
    x, y = plot if plot else (None, None)
    return list(plot_campaign(rows, out, x, y))


def print_runs(runs: list[RunSpec], as_json: bool) -> None:
    """``--dry-run``: one line per run (or a JSON list)."""
    if as_json:
        print(json.dumps([_run_dict(r) for r in runs], indent=2))
        return
    for r in runs:
        params = " ".join(f"{k}={_text(v)}" for k, v in r.params.items())
        print(f"{r.index:5d}  {r.run_id}  {r.seed:10d}  {params}")
    print(f"{len(runs)} runs")


def _run_dict(r: RunSpec) -> dict[str, object]:
    return {"index": r.index, "run_id": r.run_id, "seed": r.seed, "params": r.params}


def _text(value: object) -> str:
    return json.dumps(value) if isinstance(value, bool) else str(value)
