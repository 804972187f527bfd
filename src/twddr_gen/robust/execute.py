"""Run a planned study on Dask: chunks of runs as tasks, on a LocalCluster or any cluster.

One task holds many runs (scheduling a task costs a sizeable part of a run of 7.1): :func:`chunk_size` aims at a few tasks per worker, so that the cluster stays busy
to the end while the overhead stays small. Chunks interleave the scenarios (run 0 of
each, then run 1 of each, ...), so that every chunk costs about the same and the time
left that the progress line gives is honest. The rows come back in the order of the plan,
whatever the worker that ran a chunk or the order in which chunks finished; a worker
that dies is replaced by its nanny and its chunk is rerun by the scheduler, so no
finished run is lost (``tests/test_robust.py`` kills one).

``LocalCluster`` starts its workers by spawning processes: the code that calls
:func:`execute` must run under ``if __name__ == "__main__":`` (``python -m
twddr_gen.robust`` does).
"""

from __future__ import annotations

import logging
import math
import re
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence

from distributed import Client, LocalCluster, as_completed

from ..core.cli import children_deaf_to_ctrl_c
from ..core.errors import TwddrError
from .. import model
from ..config.settings import SimSettings
from ..closedloop import cloop
from ..closedloop.study import Run, chunks, run_chunk, summarize

__all__ = ["CONNECT_TIMEOUT_S", "CONNECT_DEADLINE_S", "SchedulerError", "StudyRun", "check_scheduler", "chunk_size",
           "execute"]

#: How long ``--scheduler ADDRESS`` may take to answer before it is a bad address [s].
CONNECT_TIMEOUT_S = 5.0
#: The whole connection to ``--scheduler`` (connect, handshake, the client's start), whatever the
#: address does (a web server, a listener that never speaks) [s].
CONNECT_DEADLINE_S = 10.0
#: The forms of a scheduler's address: ``tcp://host:port`` (``tls``, ``ws``, ``wss`` too) or ``host:port``.
_ADDRESS = re.compile(r"(?:(?:tcp|tls|ws|wss)://)?(?:[A-Za-z0-9._-]+|\[[0-9A-Fa-f:.]+\]):[0-9]{1,5}/?")


class SchedulerError(TwddrError, OSError):
    """The scheduler at ``--scheduler`` did not answer; the message says what to do."""


def check_scheduler(address: str) -> str:
    """``address`` if it has the form of a Dask scheduler's (``tcp://host:port``), else :class:`SchedulerError`.

    Checked before any work; whether something answers there is :func:`execute`'s to find out.
    """
    m = _ADDRESS.fullmatch(address)
    port = int(address.rstrip("/").rpartition(":")[2]) if m else 0
    if not m or not 0 < port < 65536:
        raise SchedulerError(f"--scheduler {address!r} is not a scheduler's address; give tcp://HOST:PORT as "
                             "`dask scheduler` prints it (e.g. tcp://127.0.0.1:8786), or leave --scheduler out "
                             "for a LocalCluster")
    return address


def _connect(address: str) -> Client:
    """A client of the scheduler at ``address`` within :data:`CONNECT_DEADLINE_S`, else :class:`SchedulerError`."""
    check_scheduler(address)
    box: dict[str, Any] = {}

    def connect() -> None:
        try:
            box["client"] = Client(address, timeout=f"{CONNECT_TIMEOUT_S}s")
        except BaseException as exc:  # handed to the caller's thread
            box["error"] = exc

    worker = threading.Thread(target=connect, name="twddr-connect", daemon=True)
    worker.start()
    worker.join(CONNECT_DEADLINE_S)
    fix = (f"start one (`dask scheduler`, then `dask worker {address}`) or leave --scheduler out for a "
           "LocalCluster")
    if worker.is_alive():  # connected, but nothing answers as a scheduler would
        raise SchedulerError(f"--scheduler {address} did not complete a Dask handshake within "
                             f"{CONNECT_DEADLINE_S:g} s (is it a Dask scheduler?); {fix}")
    if "error" in box:
        exc = box["error"]
        if isinstance(exc, (OSError, TimeoutError, ValueError)):
            raise SchedulerError(f"--scheduler {address} did not answer within {CONNECT_TIMEOUT_S:g} s "
                                 f"({type(exc).__name__}); {fix}") from None
        raise exc
    return box["client"]


def _local_cluster(workers: int) -> tuple[LocalCluster, Client]:
    """A LocalCluster whose worker processes are deaf to Ctrl-C, and its client.

    The workers start with SIGINT ignored (:func:`twddr_gen.core.cli.children_deaf_to_ctrl_c`),
    so they print no tracebacks of their own; the command reports the interrupt once and closes
    them. A Ctrl-C during the cluster's start (about 2 s) is not seen.
    """
    cluster: LocalCluster | None = None
    try:
        with children_deaf_to_ctrl_c():
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=":0",
                                   silence_logs=logging.ERROR)
        return cluster, Client(cluster)
    except BaseException:
        if cluster is not None:
            cluster.close()
        raise


@dataclass(frozen=True)
class StudyRun:
    """What :func:`execute` returns: the rows in plan order and how they were made."""

    rows: list[dict[str, Any]]
    wall_s: float  #: from submitting the first chunk to the last row gathered [s]
    workers: int
    scheduler: str  #: "LocalCluster" or the address
    chunks: int

    def summary(self, plan_s: float, **study: Any) -> dict[str, Any]:
        """What ``summary.json`` holds (its sensitivity aside): :func:`~twddr_gen.closedloop.study.summarize`
        of the rows per scenario, and ``"study"``: the wall time with the planning's ``plan_s``
        [s], the runs, workers, scheduler and chunks, then ``study``'s entries in their order."""
        out = summarize(self.rows)
        out["study"] = {"wall_s": round(plan_s + self.wall_s, 3), "runs": len(self.rows), "workers": self.workers,
                        "scheduler": self.scheduler, "chunks": self.chunks, **study}
        return out


def _warm(task: Callable[[Sequence[Run], SimSettings], list[dict[str, Any]]] | None = None,
          runs: Sequence[Run] = (), settings: SimSettings | None = None) -> None:
    """On each worker before the study: import the simulation, load the compiled loop and the
    generated model, and run ``task`` on ``runs`` (the study's first run, thrown away: the first
    run in a process pays its first calls, allocations and cold caches), what a worker's first
    chunk would otherwise pay inside the study's wall."""
    model.generated_module()
    model.c_library()
    cloop.library()
    if task is not None and runs and settings is not None:
        task(runs, settings)


def chunk_size(n_runs: int, workers: int, per_worker: int = 4, most: int = 200) -> int:
    """Runs per task: about ``per_worker`` tasks per worker, at most ``most`` runs each."""
    return max(1, min(most, math.ceil(n_runs / max(1, workers * per_worker))))


def execute(runs: Sequence[Run], settings: SimSettings, *, workers: int = 2, scheduler: str | None = None,
            progress: Callable[[int, int, float], None] | None = None,
            task: Callable[[Sequence[Run], SimSettings], list[dict[str, Any]]] = run_chunk,
            size: int | None = None) -> StudyRun:
    """Run every run of ``runs`` on Dask; return their rows in the order of ``runs``.

    Parameters
    ----------
    runs : sequence of Run
        From :func:`twddr_gen.closedloop.study.plan_runs`.
    settings : SimSettings
        The profile's settings (each run replaces the seed).
    workers : int
        Worker processes of the LocalCluster (one thread each); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running scheduler (``tcp://host:port``) instead of a LocalCluster.
    progress : callable, optional
        ``progress(done_runs, total_runs, elapsed_s)`` after each finished chunk.
    task : callable
        What a worker runs on one chunk (the default; tests pass one that kills its worker).
    size : int, optional
        Runs per chunk (default :func:`chunk_size`).

    Raises
    ------
    SchedulerError
        ``scheduler`` is no address (:func:`check_scheduler`), did not answer within
        :data:`CONNECT_TIMEOUT_S` or did not complete the connection within :data:`CONNECT_DEADLINE_S`.
    """
    cluster: LocalCluster | None = None
    if scheduler:
        client = _connect(scheduler)
        label = scheduler
    else:
        cluster, client = _local_cluster(workers)
        label = "LocalCluster"
    try:
        n_workers = len(client.scheduler_info()["workers"]) or workers
        order = sorted(range(len(runs)), key=lambda k: (runs[k].run, k))  # interleave the scenarios
        parts = chunks([runs[k] for k in order], size or chunk_size(len(runs), n_workers))
        # the workers' start-up (imports, the compiled loop, a first run), not the study's time
        client.run(_warm, task if task is run_chunk else None, parts[0][:1] if parts else [], settings)
        t0 = time.perf_counter()
        # The settings go by value in each task (a few kB), not scattered: a worker that dies may
        # hold a finished chunk the client has not fetched yet, and the scheduler can recompute it
        # only from what it holds itself (a scattered value that lived on that worker is lost, and
        # the chunk is cancelled; the compiled loop finishes chunks fast enough to make it likely).
        futures = client.map(task, parts, settings=settings, pure=False)
        index = {f.key: i for i, f in enumerate(futures)}
        results: list[list[dict[str, Any]] | None] = [None] * len(parts)
        done = 0
        for future in as_completed(futures):
            i = index[future.key]
            results[i] = future.result()
            done += len(parts[i])
            if progress is not None:
                progress(done, len(runs), time.perf_counter() - t0)
        wall = time.perf_counter() - t0
    except KeyboardInterrupt:
        # Closing after an interrupt, distributed's and tornado's shutdown callbacks may log errors of
        # their own (a gather cancelled half-way); the command reports the interrupt in its one line.
        logging.disable(logging.CRITICAL)
        raise
    finally:
        try:
            client.close()
            if cluster is not None:
                cluster.close()
        finally:
            logging.disable(logging.NOTSET)
    flat = [row for part in results if part is not None for row in part]
    if len(flat) != len(runs):  # pragma: no cover - as_completed yields every future
        raise RuntimeError(f"{len(runs) - len(flat)} runs came back without a result")
    rows: list[dict[str, Any]] = [{}] * len(runs)
    for position, row in zip(order, flat):
        rows[position] = row
    return StudyRun(rows, wall, n_workers, label, len(parts))
