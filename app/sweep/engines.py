"""Where a sweep's jobs run: ``local`` (a process pool) or ``ray`` (a Ray cluster).

Both take plain-dict jobs and a module-level worker ``job -> row`` and call
``on_row(job, row)`` as each run finishes (in completion order). A worker that raises or
whose process dies is retried once; a second failure gives a row with status ``failed``
and the reason. One bad job never stops the sweep.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Protocol

Job = dict[str, Any]
Row = dict[str, Any]
Worker = Callable[[Job], Row]
OnRow = Callable[[Job, Row], None]
MAX_ATTEMPTS = 2  # the first run and one retry

ENGINES = ("local", "ray")


def exit_with_parent(parent: int, every_s: float = 0.5) -> None:
    """Pool initializer: the worker exits once its sweep process is gone (killed with
    SIGKILL, say), instead of running its job on for a sweep that can no longer record it."""

    def watch() -> None:
        while os.getppid() == parent:
            time.sleep(every_s)
        os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


class EngineError(RuntimeError):
    """The engine could not start (e.g. Ray missing or the cluster unreachable)."""


def failed_row(job: Job, reason: str, attempts: int = MAX_ATTEMPTS) -> Row:
    """The row of a job that failed every attempt."""
    from app.bench import empty_row

    row = empty_row(job)
    row.update(status="failed", reason=reason, attempts=attempts)
    return row


class Engine(Protocol):
    name: str

    def run(self, jobs: Sequence[Job], worker: Worker, on_row: OnRow) -> None: ...


class LocalEngine:
    """A window of ``workers`` spawned processes on this machine.

    At most ``workers`` jobs are in flight, so a dying process breaks the pool for those
    only: if it was one job, that job is retried; if several, each is re-run alone in a
    fresh process (the one that dies alone again is the culprit, reported ``failed``).
    """

    name = "local"

    def __init__(self, workers: int = 2) -> None:
        if workers < 1:
            raise EngineError(f"--workers must be >= 1 (got {workers})")
        self.workers = workers

    def run(self, jobs: Sequence[Job], worker: Worker, on_row: OnRow) -> None:
        attempts: dict[int, int] = {}
        queue: deque[Job] = deque(jobs)
        while queue:
            broken = self._pool(queue, worker, on_row, self.workers, attempts)
            for job in broken:  # alone in a fresh process until it finishes or dies twice
                while True:
                    if attempts[id(job)] >= MAX_ATTEMPTS:
                        on_row(
                            job,
                            failed_row(
                                job,
                                "worker process died (killed or crashed), twice",
                                attempts[id(job)],
                            ),
                        )
                        break
                    if not self._pool(deque([job]), worker, on_row, 1, attempts):
                        break

    @staticmethod
    def _pool(
        queue: deque[Job], worker: Worker, on_row: OnRow, n: int, attempts: dict[int, int]
    ) -> list[Job]:
        """Run the queue on one pool; the jobs in flight when a process died, if one did."""
        from concurrent.futures.process import BrokenProcessPool

        with ProcessPoolExecutor(
            max_workers=n,
            mp_context=get_context("spawn"),
            initializer=exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
            inflight: dict[Future[Row], Job] = {}

            def fill() -> None:
                while queue and len(inflight) < n:
                    job = queue.popleft()
                    try:
                        fut = pool.submit(worker, dict(job))
                    except BrokenProcessPool:  # a process died since the last wait: the
                        queue.appendleft(job)  # futures in flight say which; this job waits
                        return
                    attempts[id(job)] = attempts.get(id(job), 0) + 1
                    inflight[fut] = job

            fill()
            while inflight:
                done, _ = wait(inflight, return_when=FIRST_COMPLETED)
                broken: list[Job] = []
                for fut in done:
                    job = inflight.pop(fut)
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        broken.append(job)
                        continue
                    except Exception as err:  # the worker raised: retry once
                        if attempts[id(job)] < MAX_ATTEMPTS:
                            queue.appendleft(job)
                        else:
                            on_row(
                                job,
                                failed_row(job, f"{type(err).__name__}: {err}", attempts[id(job)]),
                            )
                        continue
                    on_row(job, {**row, "attempts": attempts[id(job)]})
                if broken:
                    rest = list(inflight.values())
                    if len(broken) + len(rest) > 1:  # not known which one: none is charged
                        for job in broken + rest:
                            attempts[id(job)] -= 1
                    return broken + rest
                fill()
        return []


def _apply(worker: Worker, job: Job) -> Row:
    """The Ray task: the worker on one job (module level, so a Ray worker imports it)."""
    return worker(job)


def _repo_root() -> str:
    return str(Path(__file__).resolve().parents[2])


class RayEngine:
    """Ray tasks, one CPU each, retried once by Ray on a raise or a dead worker.

    ``address`` ``auto`` or ``ray://host:port`` joins an existing cluster; ``None`` starts
    a local Ray with ``workers`` CPUs bound to 127.0.0.1 and no dashboard, and stops it
    at the end.
    """

    name = "ray"

    def __init__(self, address: str | None = None, workers: int = 2) -> None:
        if workers < 1:
            raise EngineError(f"--workers must be >= 1 (got {workers})")
        self.address = address
        self.workers = workers

    def _init(self) -> Any:
        try:
            import ray
        except ImportError:
            raise EngineError(
                "the ray engine needs Ray: pip install 'cabletouch[cluster]'"
            ) from None
        if ray.is_initialized():
            return ray, False
        kwargs: dict[str, Any] = dict(log_to_driver=False, configure_logging=False)
        try:
            if self.address:
                ray.init(address=self.address, **kwargs)
            else:
                # the local workers import the project (and a test's module) as this process does
                paths = [_repo_root(), os.getcwd(), *[p for p in sys.path if p]]
                old = os.environ.get("PYTHONPATH")
                os.environ["PYTHONPATH"] = os.pathsep.join(
                    dict.fromkeys(paths + ([old] if old else []))
                )
                ray.init(
                    num_cpus=self.workers,
                    include_dashboard=False,
                    _node_ip_address="127.0.0.1",
                    **kwargs,
                )
        except (ConnectionError, RuntimeError, ValueError) as err:
            raise EngineError(f"cannot start Ray ({self.address or 'local'}): {err}") from None
        return ray, True

    def run(self, jobs: Sequence[Job], worker: Worker, on_row: OnRow) -> None:
        ray, started = self._init()
        try:
            task = ray.remote(num_cpus=1, max_retries=MAX_ATTEMPTS - 1, retry_exceptions=True)(
                _apply
            )
            fn = ray.put(worker)  # any picklable callable (a function, a partial)
            refs = {task.remote(fn, dict(job)): job for job in jobs}
            while refs:
                ready, _ = ray.wait(list(refs), num_returns=1)
                for ref in ready:
                    job = refs.pop(ref)
                    try:
                        row = ray.get(ref)
                    except ray.exceptions.RayTaskError as err:  # raised, twice
                        cause = err.cause if err.cause is not None else err
                        on_row(job, failed_row(job, f"{type(cause).__name__}: {cause}"))
                        continue
                    except ray.exceptions.RayError as err:  # the worker died, twice
                        first = str(err).strip().splitlines()[0] if str(err).strip() else ""
                        on_row(
                            job,
                            failed_row(
                                job,
                                f"worker process died (killed or crashed), twice: "
                                f"{type(err).__name__}: {first[:200]}",
                            ),
                        )
                        continue
                    on_row(job, {**row, "attempts": None})  # Ray does not say if it retried
        finally:
            if started:
                ray.shutdown()


def make_engine(name: str, address: str | None = None, workers: int = 2) -> Engine:
    if name == "local":
        if address:
            raise EngineError("--address is for the ray engine")
        return LocalEngine(workers)
    if name == "ray":
        return RayEngine(address, workers)
    raise EngineError(f"unknown engine {name!r} (engines: {', '.join(ENGINES)})")
