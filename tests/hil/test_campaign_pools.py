"""Campaigns on worker processes: the same rows in this process, on the local pool and on a
Dask LocalCluster; ``espsim campaign`` stopped by SIGINT and by a worker killed with SIGKILL,
then run again: every run recorded exactly once; ``espsim series --workers 2`` gives the
table of one worker."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from campaign_files import by_id, campaign_file, finish, rows_at_least, start_campaign

from espsim.hil.campaign.execute import execute_run
from espsim.hil.campaign.executors import LocalPool
from espsim.hil.campaign.results import read_rows
from espsim.hil.campaign.spec import load_campaign
from espsim.hil.cli import main

pytestmark = pytest.mark.processes


def test_the_same_rows_in_process_on_the_pool_and_on_a_local_cluster(tmp_path: Path) -> None:
    runs = load_campaign(campaign_file(tmp_path, amplitudes=1, duration_s=2.0)).runs()
    assert len(runs) == 4
    serial = list(LocalPool(1).imap(execute_run, runs))
    with LocalPool(2) as pool:
        pooled = list(pool.imap(execute_run, runs))
    assert by_id(pooled) == by_id(serial)
    assert len({row["worker"] for row in pooled}) == 2
    assert all(row["error"] == "" and row["verdict"] for row in serial)
    pytest.importorskip("distributed", reason="the extra espsim[dask] is not installed")
    from espsim.hil.campaign.dask_pool import DaskExecutor

    cluster = DaskExecutor("local", workers=2)
    try:
        on_dask = list(cluster.imap(execute_run, runs))
    finally:
        cluster.close()
    assert by_id(on_dask) == by_id(serial)


def test_sigint_stops_the_campaign_and_the_same_command_resumes(tmp_path: Path) -> None:
    path, out = campaign_file(tmp_path, amplitudes=4), tmp_path / "out"
    runs = load_campaign(path).runs()
    child = start_campaign(path, out, "first", "--workers", "2")
    try:
        rows_at_least(out, 2, child)
        os.killpg(child.pid, signal.SIGINT)  # as Ctrl-C in a terminal: the whole group
    finally:
        code = finish(child)
    err = (out / "first.err").read_text()
    first = read_rows(out / "results.csv")
    assert code == 130, err
    assert "interrupted by SIGINT; rerun the same command to resume" in err
    assert 2 <= len(first) < len(runs)
    pq = pytest.importorskip("pyarrow.parquet")
    copied = pq.read_table(out / "results.parquet").column("run_id").to_pylist()
    assert sorted(copied) == sorted(str(r["run_id"]) for r in first)  # the rows so far too
    again = start_campaign(path, out, "again", "--workers", "2", "--json")
    assert finish(again) == 0, (out / "again.err").read_text()
    summary = json.loads((out / "again.out").read_text())
    assert (summary["skipped"], summary["ran"]) == (len(first), len(runs) - len(first))
    ids = [str(r["run_id"]) for r in read_rows(out / "results.csv")]
    assert ids == [r.run_id for r in runs]  # every run exactly once, in run order


def test_a_killed_worker_ends_the_campaign_and_a_rerun_does_the_rest(tmp_path: Path) -> None:
    path, out = campaign_file(tmp_path, amplitudes=4), tmp_path / "out"
    runs = load_campaign(path).runs()
    child = start_campaign(path, out, "first", "--workers", "2")
    try:
        rows = rows_at_least(out, 2, child)
        pid = int(str(rows[0]["worker"]).rsplit(":", 1)[1])  # a pool worker (host:pid)
        assert pid != child.pid
        os.kill(pid, signal.SIGKILL)
    finally:
        code = finish(child)
    err = (out / "first.err").read_text()
    first = read_rows(out / "results.csv")
    assert code == 1, err
    assert "espsim: error: a worker process died" in err and "rerun the same command" in err
    assert len(first) < len(runs)
    assert main(["campaign", str(path), "--out", str(out), "--workers", "2", "--no-plot"]) == 0
    ids = [str(r["run_id"]) for r in read_rows(out / "results.csv")]
    assert ids == [r.run_id for r in runs]  # every run exactly once


def test_the_series_on_two_workers_is_the_series_on_one(
    capsys: pytest.CaptureFixture[str],
) -> None:
    assert main(["series", "--max-a", "2", "--workers", "1", "--json"]) == 0
    one = json.loads(capsys.readouterr().out)
    assert main(["series", "--max-a", "2", "--workers", "2", "--json"]) == 0
    two = json.loads(capsys.readouterr().out)
    assert two == one
    assert len(one["runs"]) == 8
