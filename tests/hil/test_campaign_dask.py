"""The campaign's Dask executor: a LocalCluster, a scheduler and workers started as separate
processes (``dask scheduler``, ``dask worker``) on 127.0.0.1, a worker killed mid-campaign, a
lost scheduler, a run function that raises, and the message without the extra."""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from campaign_files import by_id, campaign_file, finish, rows_at_least, start_campaign
from campaign_toys import toy_raises, toy_row
from waiting import Lines, wait_until

from espsim.hil.campaign.executors import MissingExtra
from espsim.hil.campaign.results import read_rows
from espsim.hil.campaign.spec import RunSpec, load_campaign
from espsim.hil.cli import main

SUPPORT = Path(__file__).resolve().parents[1] / "support"
VOLATILE = ("wall_s", "worker")  # what may differ between executors


def runs(n: int, sleep_s: float = 0.0) -> list[RunSpec]:
    return [
        RunSpec(f"r{i:03d}", i, 7000 + 31 * i, {"amplitude": i % 3, "sleep_s": sleep_s})
        for i in range(n)
    ]


def stable(row: dict[str, object]) -> dict[str, object]:
    return {k: v for k, v in row.items() if k not in VOLATILE}


@pytest.fixture(scope="module")
def dask_pool() -> object:
    pytest.importorskip("distributed", reason="the extra espsim[dask] is not installed")
    from espsim.hil.campaign import dask_pool

    return dask_pool


def test_without_the_extra_the_message_names_it(monkeypatch: pytest.MonkeyPatch) -> None:
    from espsim.hil.campaign.dask_pool import DaskExecutor

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed: ImportError
    with pytest.raises(MissingExtra, match=r"pip install 'espsim\[dask\]'"):
        DaskExecutor("local")


def test_an_unreachable_scheduler_is_one_clear_error(dask_pool: object) -> None:
    from espsim.hil.campaign.dask_pool import DaskError, DaskExecutor

    with socket.socket() as sock:  # a port that nothing listens on
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    with pytest.raises(
        DaskError, match=rf"cannot reach the Dask scheduler at 'tcp://127.0.0.1:{port}'"
    ):
        DaskExecutor(f"tcp://127.0.0.1:{port}", connect_timeout_s=2)


@pytest.fixture(scope="module")
def local_executor(dask_pool: object) -> Iterator[object]:
    from espsim.hil.campaign.dask_pool import DaskExecutor

    executor = DaskExecutor("local", workers=2, retries=0)
    yield executor
    executor.close()


@pytest.mark.processes
def test_local_cluster_gives_the_serial_rows_on_loopback_workers(local_executor: object) -> None:
    from espsim.hil.campaign.dask_pool import DaskExecutor

    assert isinstance(local_executor, DaskExecutor)
    info = local_executor.client.scheduler_info()
    addresses = [info["address"], *info["workers"]]
    assert len(info["workers"]) == 2
    assert all(a.startswith("tcp://127.0.0.1:") for a in addresses), addresses
    matrix = runs(8, sleep_s=0.2)
    rows = list(local_executor.imap(toy_row, matrix))
    assert sorted(map(stable, rows), key=lambda r: str(r["run_id"])) == [
        stable(toy_row(run)) for run in matrix
    ]
    assert len({row["worker"] for row in rows}) == 2  # both worker processes ran some
    assert os.getpid() not in {row["worker"] for row in rows}


@pytest.mark.processes
def test_a_run_function_that_raises_costs_only_its_rows(local_executor: object) -> None:
    from espsim.hil.campaign.dask_pool import DaskError, DaskExecutor

    assert isinstance(local_executor, DaskExecutor)
    got: list[dict[str, object]] = []
    with pytest.raises(DaskError, match=r"3 of 6 runs got no row .*r00[135]: ValueError") as err:
        got.extend(local_executor.imap(toy_raises, runs(6)))
    assert "run the same command again" in str(err.value)
    assert sorted(str(row["run_id"]) for row in got) == ["r000", "r002", "r004"]


# ---- a scheduler and workers as separate processes -----------------------------------------


class Cluster:
    """``dask scheduler`` and ``dask worker`` processes on 127.0.0.1, each in its own session
    (so a kill of its group also ends the worker process under a nanny)."""

    def __init__(self, tmp_path: Path) -> None:
        self.tmp_path = tmp_path
        self.procs: list[subprocess.Popen[str]] = []
        self.env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(SUPPORT), *sys.path]))

    def start(self, *args: str) -> Lines:
        proc = subprocess.Popen(
            [sys.executable, "-m", "dask", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=self.env,
            cwd=self.tmp_path,
            start_new_session=True,
        )
        self.procs.append(proc)
        assert proc.stdout is not None
        return Lines(proc.stdout)

    def scheduler(self) -> tuple[str, subprocess.Popen[str]]:
        lines = self.start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard")
        line = lines.wait_for(lambda s: "Scheduler at:" in s, 60, "the scheduler's address")
        return line.split("Scheduler at:")[1].strip(), self.procs[-1]

    def worker(self, address: str, name: str) -> None:
        self.start(
            "worker",
            address,
            "--host",
            "127.0.0.1",
            "--nworkers",
            "1",
            "--nthreads",
            "1",
            "--no-dashboard",
            "--name",
            name,
            "--local-directory",
            str(self.tmp_path / name),
        )

    def stop(self) -> None:
        for proc in self.procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGKILL)
        for proc in self.procs:
            proc.wait(timeout=30)


@contextlib.contextmanager
def cluster(tmp_path: Path, workers: int = 2) -> Iterator[tuple[object, Cluster]]:
    from espsim.hil.campaign.dask_pool import DaskExecutor

    procs = Cluster(tmp_path)
    try:
        address, _ = procs.scheduler()
        assert address.startswith("tcp://127.0.0.1:"), address
        for k in range(workers):
            procs.worker(address, f"w{k}")
        executor = DaskExecutor(address, retries=0, connect_timeout_s=60)
        try:
            executor.client.wait_for_workers(workers, timeout=60)
            yield executor, procs
        finally:
            executor.close()
    finally:
        procs.stop()


@pytest.mark.processes
def test_separate_scheduler_and_workers_give_the_serial_rows(
    dask_pool: object, tmp_path: Path
) -> None:
    with cluster(tmp_path) as (executor, _):
        matrix = runs(8, sleep_s=0.2)
        rows = list(executor.imap(toy_row, matrix))  # type: ignore[attr-defined]
    assert sorted(map(stable, rows), key=lambda r: str(r["run_id"])) == [
        stable(toy_row(run)) for run in matrix
    ]
    assert len({row["worker"] for row in rows}) == 2


@pytest.mark.processes
def test_a_worker_killed_mid_campaign_loses_no_run(dask_pool: object, tmp_path: Path) -> None:
    with cluster(tmp_path) as (executor, _):
        pids: dict[str, int] = executor.client.run(os.getpid)  # type: ignore[attr-defined]
        assert len(pids) == 2
        address, victim = min(pids.items())
        matrix = runs(12, sleep_s=0.3)
        rows: list[dict[str, object]] = []
        busy: list[object] = []
        deadline = time.monotonic() + 120
        for row in executor.imap(toy_row, matrix):  # type: ignore[attr-defined]
            rows.append(row)
            if len(rows) == 2:
                busy = list(executor.client.processing()[address])  # type: ignore[attr-defined]
                os.kill(victim, signal.SIGKILL)  # the worker process, not its nanny
            assert time.monotonic() < deadline, "the campaign did not finish in 120 s"
    assert busy, "the killed worker had no task to lose"
    ids = [str(row["run_id"]) for row in rows]
    assert sorted(ids) == [run.run_id for run in matrix]  # every run exactly once
    wait_until(lambda: not _alive(victim), 10, f"worker process {victim} gone")


@pytest.mark.processes
def test_a_lost_scheduler_ends_the_campaign_after_the_rows_so_far(
    dask_pool: object, tmp_path: Path
) -> None:
    from espsim.hil.campaign.dask_pool import DaskError

    with cluster(tmp_path) as (executor, procs):
        scheduler = procs.procs[0]
        rows: list[dict[str, object]] = []
        lost = r"lost the Dask scheduler at tcp://127\.0\.0\.1:\d+ after"

        def take() -> None:
            for row in executor.imap(toy_row, runs(20, sleep_s=0.3)):  # type: ignore[attr-defined]
                rows.append(row)
                if len(rows) == 3:
                    os.killpg(scheduler.pid, signal.SIGKILL)

        with pytest.raises(DaskError, match=lost):
            take()
    assert 3 <= len(rows) < 20
    assert len({row["run_id"] for row in rows}) == len(rows)


@pytest.mark.processes
def test_the_command_on_a_cluster_resumes_after_sigint_with_the_pools_rows(
    dask_pool: object, tmp_path: Path
) -> None:
    path, out = campaign_file(tmp_path, amplitudes=3), tmp_path / "dask"
    planned = [run.run_id for run in load_campaign(path).runs()]
    with cluster(tmp_path) as (executor, _):
        address = executor.address  # type: ignore[attr-defined]
        child = start_campaign(path, out, "first", "--dask", address)
        try:
            rows_at_least(out, 2, child)
            os.killpg(child.pid, signal.SIGINT)
        finally:
            code = finish(child)
        assert code == 130, (out / "first.err").read_text()
        first = read_rows(out / "results.csv")
        assert 2 <= len(first) < len(planned)
        assert main(["campaign", str(path), "--out", str(out), "--dask", address, "--no-plot"]) == 0
    on_dask = read_rows(out / "results.csv")
    assert [row["run_id"] for row in on_dask] == planned  # every run exactly once
    pool = tmp_path / "pool"
    assert main(["campaign", str(path), "--out", str(pool), "--workers", "2", "--no-plot"]) == 0
    assert by_id(on_dask) == by_id(read_rows(pool / "results.csv"))


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    return True
