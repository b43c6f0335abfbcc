"""Campaign runs on a Dask ``distributed`` cluster (``espsim campaign --dask ADDRESS|local``).

:class:`DaskExecutor` is the campaign's :class:`~espsim.hil.campaign.executors.Executor` on a
``distributed.Client``: every run is one task (``client.submit(fn, run)``), and rows are
yielded as tasks finish (``as_completed``), in any order. The campaign core writes the rows
and drives the progress bar from them, as it does for the local pool.

- ``"local"`` starts a ``LocalCluster`` on 127.0.0.1 only: one single-threaded worker process
  per core (or ``workers``), no dashboard, nothing listening off the loopback.
- Any other address is an existing scheduler (``tcp://127.0.0.1:8786``): its workers must
  have the same espsim installed (the run function is sent by reference).
- A worker that dies (killed, out of memory) loses only its running task: the scheduler gives
  it to another worker (up to ``distributed.scheduler.allowed-failures`` times, 3 by default).
  A task that raises is tried ``retries`` more times.
- A lost scheduler cancels every task; :meth:`DaskExecutor.imap` raises :class:`DaskError`
  after the rows it already yielded, so the core keeps them and a rerun does the rest.

dask and distributed come with the extra ``espsim[dask]``.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import uuid
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING

from espsim.hil.campaign.executors import MissingExtra, WorkerLostError
from espsim.hil.campaign.spec import RunSpec

if TYPE_CHECKING:
    from distributed import Client, Future, LocalCluster

EXTRA = "pip install 'espsim[dask]'"
"""How a user installs what this module needs."""

LOCAL = "local"
"""The address that starts a ``LocalCluster`` instead of joining a scheduler."""

Row = dict[str, object]


class DaskError(WorkerLostError, RuntimeError):
    """The Dask cluster cannot be reached or lost runs; the message says which and what to do
    (a :class:`WorkerLostError`: the campaign keeps its rows and a rerun does the rest)."""


def _require_distributed() -> None:
    try:
        import distributed  # noqa: F401
    except ImportError as exc:
        raise MissingExtra(
            f"--dask needs the Python packages dask and distributed, which are not installed: "
            f"{EXTRA} ({exc})"
        ) from exc


@contextlib.contextmanager
def _quiet(level: int = logging.CRITICAL) -> Iterator[None]:
    """distributed logs tracebacks while it gives up a lost connection: keep them off the
    terminal, where the campaign says what happened in one line."""
    logger = logging.getLogger("distributed")
    old = logger.level
    logger.setLevel(level)
    try:
        yield
    finally:
        logger.setLevel(old)


class DaskExecutor:
    """Runs on a Dask cluster: ``address`` is a scheduler (``tcp://HOST:PORT``) or ``"local"``.

    ``workers``: worker processes of a local cluster (default: the machine's cores);
    ``retries``: further tries of a task that raised; ``connect_timeout_s``: how long to try
    to reach a scheduler and to wait for its first worker (s).
    """

    def __init__(
        self,
        address: str,
        *,
        workers: int | None = None,
        retries: int = 2,
        connect_timeout_s: float = 30.0,
    ) -> None:
        _require_distributed()
        from distributed import Client, LocalCluster

        if workers is not None and workers < 1:
            raise DaskError(f"--workers must be at least 1, not {workers}")
        self.address = address
        self.retries = retries
        self.workers = workers or os.cpu_count() or 1
        """A local cluster's worker processes (``"local"`` only)."""
        self._cluster: LocalCluster | None = None
        self._client: Client
        if address == LOCAL:
            self._cluster = LocalCluster(
                n_workers=self.workers,
                threads_per_worker=1,
                processes=True,
                host="127.0.0.1",
                scheduler_port=0,
                dashboard_address=None,
                silence_logs=logging.ERROR,
            )
            self._client = Client(self._cluster, set_as_default=False)
            return
        try:
            self._client = Client(address, timeout=connect_timeout_s, set_as_default=False)
        except (OSError, ValueError, TimeoutError, asyncio.TimeoutError) as exc:
            raise DaskError(
                f"cannot reach the Dask scheduler at {address!r} within {connect_timeout_s:g} s "
                f"({type(exc).__name__}: {exc}); start one with 'dask scheduler' or use "
                "--dask local"
            ) from exc
        try:
            self._client.wait_for_workers(1, timeout=connect_timeout_s)
        except (TimeoutError, asyncio.TimeoutError) as exc:
            self.close()
            raise DaskError(
                f"the Dask scheduler at {address} has no worker after {connect_timeout_s:g} s; "
                f"start one with 'dask worker {address}'"
            ) from exc

    @property
    def client(self) -> Client:
        """The ``distributed.Client`` (for its dashboard link, worker list, ...)."""
        return self._client

    def imap(self, fn: Callable[[RunSpec], Row], runs: Sequence[RunSpec]) -> Iterator[Row]:
        """``fn(run)`` for every run as one task; the rows as tasks finish, in any order.

        Raises :class:`DaskError` after the last row it could yield when the scheduler was
        lost or a task ended without a row (its worker died too often, ``fn`` raised); the
        runs it names are the ones a rerun does again.
        """
        from distributed import as_completed
        from distributed.comm.core import CommClosedError

        token = uuid.uuid4().hex[:12]  # keys unique to this call: a long-lived scheduler may
        # still hold another campaign's results under the same run id
        futures: dict[Future[Row], RunSpec] = {
            self._client.submit(
                fn, run, key=f"espsim-run-{run.run_id}-{token}", pure=False, retries=self.retries
            ): run
            for run in runs
        }
        done = 0
        failed: list[str] = []
        try:
            for future in as_completed(futures, loop=self._client.loop):
                run = futures.pop(future)
                if future.status == "finished":
                    try:
                        row: Row = future.result()
                    except (CommClosedError, OSError) as lost:  # the scheduler went mid-fetch
                        raise DaskError(
                            f"lost the Dask scheduler at {self._scheduler_address()} after "
                            f"{done} of {len(runs)} runs (fetching run {run.run_id}: "
                            f"{type(lost).__name__}); run the same command again to do the rest"
                        ) from None
                    future.release()
                    done += 1
                    yield row
                elif future.cancelled():
                    raise DaskError(
                        f"lost the Dask scheduler at {self._scheduler_address()} after "
                        f"{done} of {len(runs)} runs (run {run.run_id} was cancelled); run the "
                        "same command again to do the rest"
                    )
                else:
                    exc = future.exception()
                    failed.append(f"{run.run_id}: {type(exc).__name__}: {exc}")
            if failed:
                more = f" and {len(failed) - 1} more" if len(failed) > 1 else ""
                raise DaskError(
                    f"{len(failed)} of {len(runs)} runs got no row on the Dask cluster "
                    f"({failed[0]}{more}); run the same command again to redo them"
                )
        finally:
            if futures and self._client.status == "running":  # interrupted: stop the rest
                with _quiet(), contextlib.suppress(Exception):
                    self._client.cancel(list(futures))
            futures.clear()

    def _scheduler_address(self) -> str:
        return self._cluster.scheduler_address if self._cluster is not None else self.address

    def close(self) -> None:
        """Disconnect; a local cluster's workers and scheduler stop."""
        with _quiet():
            with contextlib.suppress(Exception):
                self._client.close(timeout=10)
            if self._cluster is not None:
                with contextlib.suppress(Exception):
                    self._cluster.close(timeout=30)
