"""Executors run a campaign's runs and yield their rows as they complete: the local process
pool here, Dask's ``distributed`` in :mod:`espsim.hil.campaign.dask_pool`.

A worker process that dies (SIGKILL, out of memory) breaks the local pool: the pool does not
retry (a run that kills its worker would do it again); :class:`LocalPool` raises
:class:`WorkerLostError` after the rows already yielded, and the campaign ends telling the user to
rerun the same command, which resumes with the runs not yet recorded.
"""

from __future__ import annotations

import os
import signal
from collections.abc import Callable, Iterator, Sequence
from typing import TYPE_CHECKING, Protocol

from espsim.dbc.errors import EspsimError

if TYPE_CHECKING:
    from concurrent.futures import Future, ProcessPoolExecutor

    from espsim.hil.campaign.spec import RunSpec

Row = dict[str, object]
RunFn = Callable[["RunSpec"], Row]


class MissingExtra(EspsimError):  # noqa: N818 (the name other modules import)
    """An optional dependency is not installed; the message names the extra to install
    (``pip install 'espsim[dask]'``)."""


class WorkerLostError(EspsimError):
    """Runs were lost (a worker process died, a cluster's scheduler went away) before they
    were done; the rows yielded before are kept."""


class Executor(Protocol):
    """Runs ``fn`` on each run; yields the rows as runs complete, in any order."""

    def imap(self, fn: RunFn, runs: Sequence[RunSpec]) -> Iterator[Row]: ...

    def close(self) -> None: ...


PRELOAD = [
    "espsim.hil.campaign.execute",
    "espsim.hil.loop.run",
    "espsim.hil.report.metrics",
    "espsim.ecu.node",
]
"""Imported once by the fork server, so each worker starts with them (and numpy, scipy)."""


def _start_worker() -> None:
    """In a worker: Ctrl-C is the campaign's to handle (it stops the workers itself); the
    parent's logging level (``-v``: :data:`espsim.hil.cli.VERBOSE_VARIABLE`)."""
    import logging

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    verbose = os.environ.get("ESPSIM_VERBOSE", "0")
    level = logging.WARNING - 10 * (int(verbose) if verbose.isdigit() else 0)
    logging.basicConfig(level=max(logging.DEBUG, level), format="espsim worker: %(message)s")


class LocalPool:
    """The runs on ``workers`` local processes (None: every core); with one worker, in this
    process. At most two runs per worker are queued at a time, so stopping loses little."""

    def __init__(self, workers: int | None = None) -> None:
        self.workers = workers if workers is not None else (os.cpu_count() or 1)
        if self.workers < 1:
            raise ValueError(f"workers must be at least 1, not {self.workers}")
        self._pool: ProcessPoolExecutor | None = None

    def imap(self, fn: RunFn, runs: Sequence[RunSpec]) -> Iterator[Row]:
        if self.workers == 1:
            for run in runs:
                yield fn(run)
            return
        from concurrent.futures import FIRST_COMPLETED, wait
        from concurrent.futures.process import BrokenProcessPool

        pool = self._start()
        pending = list(reversed(runs))
        running: set[Future[Row]] = set()
        while pending or running:
            while pending and len(running) < 2 * self.workers:
                running.add(pool.submit(fn, pending.pop()))
            done, running = wait(running, return_when=FIRST_COMPLETED)
            broken = [f for f in done if isinstance(f.exception(), BrokenProcessPool)]
            for future in done:
                if future not in broken:
                    yield future.result()
            if broken:  # the rows that did complete are yielded first
                lost = len(pending) + len(running) + len(broken)
                raise WorkerLostError(
                    f"a worker process died (killed, or out of memory): {lost} runs not "
                    "done; rerun the same command to resume"
                )

    def _start(self) -> ProcessPoolExecutor:
        import multiprocessing
        from concurrent.futures import ProcessPoolExecutor

        if self._pool is None:
            # forkserver: workers fork from a clean server, never from a threaded parent
            context = multiprocessing.get_context("forkserver")
            context.set_forkserver_preload(PRELOAD)
            self._pool = ProcessPoolExecutor(
                self.workers, mp_context=context, initializer=_start_worker
            )
        return self._pool

    def worker_pids(self) -> list[int]:
        """The pool's worker processes (none before the first run, or in-process)."""
        processes = getattr(self._pool, "_processes", None) or {}
        return list(processes)

    def close(self) -> None:
        """Stop the workers now (a run under way is abandoned: its row was never yielded)."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        processes = dict(getattr(pool, "_processes", None) or {})  # private, but no API
        pool.shutdown(wait=False, cancel_futures=True)
        for process in processes.values():
            if process.is_alive():
                process.terminate()
        for process in processes.values():
            process.join(timeout=5.0)
            if process.is_alive():
                process.kill()
                process.join(timeout=5.0)

    def __enter__(self) -> LocalPool:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
