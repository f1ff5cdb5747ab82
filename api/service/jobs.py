"""Planning jobs: a durable queue in the store, run in a process pool.

The queue is the ``plans`` table: a dispatcher thread takes the oldest queued plan
whenever a worker is free and submits it to a :class:`ProcessPoolExecutor` (spawned
processes, so the event loop and the planner never share a CPU or a GIL). Each
worker owns a slot in a shared byte array; ``should_stop`` reads its slot, so a
cancel set by the service reaches the planner between two expansions. The worker
also stops the planner at a hard deadline past the request's time limit, for a
planning function that does not keep time itself. Progress reports travel back over
a multiprocessing queue into the store (events for SSE and the plan's running stats).
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import functools
import logging
import math
import multiprocessing as mp
import os
import queue
import signal
import threading
import time
from collections.abc import Callable
from concurrent.futures import Future, ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass
from typing import Any

from api.service.domain import PlanFunction
from api.service.events import EventHub
from api.service.problems import problem_from_error
from api.service.store import Store
from topology.errors import ModurError, PlanningCancelled, PlanningTimeout

__all__ = ["PlanningJobs", "hard_deadline_s"]

_log = logging.getLogger("modur.service.jobs")
PROGRESS_INTERVAL_S = 0.25


def hard_deadline_s(time_limit_s: float) -> float:
    """How long the worker lets a planner run past nothing: the limit plus a grace."""
    return time_limit_s * 1.1 + 2.0


# ------------------------------------------------------------------ worker side
_flags: Any = None
_progress: Any = None


def _init_worker(flags: Any, progress_queue: Any, parent_pid: int) -> None:
    global _flags, _progress
    _flags, _progress = flags, progress_queue
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the service stops its workers itself
    _die_with_parent(parent_pid)


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the service process dies, even by ``kill -9``: an orphaned
    planner would keep a CPU busy for a job nobody will ever collect."""
    with contextlib.suppress(OSError, AttributeError):
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
        libc.prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG (Linux)

    def watch() -> None:  # the portable fallback
        while os.getppid() == parent_pid:
            time.sleep(0.5)
        os._exit(1)

    threading.Thread(target=watch, name="modur-parent-watch", daemon=True).start()


def _warm(plan_fn: PlanFunction, warm_up: Callable[[], None] | None) -> str:
    """Imports ``plan_fn``'s module in the worker (by unpickling it), then ``warm_up``."""
    if warm_up is not None:
        warm_up()
    return getattr(plan_fn, "__module__", "")


def _sanitize(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): _sanitize(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_sanitize(v) for v in value]
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, str | int | float | bool):
        return value
    return str(value)


def _run_job(
    plan_fn: PlanFunction,
    slot: int,
    plan_id: str,
    start: dict[str, Any],
    goal: dict[str, Any],
    options: dict[str, Any],
) -> dict[str, Any]:
    """Runs in a worker process of the local pool: one planning call, as plain data."""
    # The flag is reset by the service when it submits the job, never here: a cancel
    # may arrive before this process picks the job up.
    return run_planning(
        plan_fn,
        plan_id,
        start,
        goal,
        options,
        cancelled=lambda: bool(_flags[slot]),
        send=_progress.put,
        worker=f"local:{os.getpid()}",
    )


def run_planning(
    plan_fn: PlanFunction,
    plan_id: str,
    start: dict[str, Any],
    goal: dict[str, Any],
    options: dict[str, Any],
    *,
    cancelled: Callable[[], bool],
    send: Callable[[tuple[str, dict[str, Any]]], None],
    worker: str,
) -> dict[str, Any]:
    """One planning call wherever it runs (a local process or a cluster worker): stops
    when ``cancelled()`` or at the hard deadline, sends ``(plan_id, report)`` progress
    through ``send`` at most every :data:`PROGRESS_INTERVAL_S`, and returns the outcome
    as plain data; the plan's ``stats`` say where it ran (``"worker"``)."""
    t0 = time.monotonic()
    deadline = t0 + hard_deadline_s(float(options["time_limit_s"]))
    last_sent = [0.0]

    def should_stop() -> bool:
        return cancelled() or time.monotonic() > deadline

    def progress(report: dict[str, Any]) -> None:
        now = time.monotonic()
        if now - last_sent[0] >= PROGRESS_INTERVAL_S:
            last_sent[0] = now
            data = _sanitize(dict(report))
            data["elapsed_s"] = round(now - t0, 3)
            send((plan_id, data))

    try:
        plan = plan_fn(start, goal, options, should_stop=should_stop, progress=progress)
    except PlanningCancelled as exc:
        if cancelled():
            return {"status": "cancelled", "error": problem_from_error(exc)}
        late = PlanningTimeout(
            f"the planner ran past its time limit of {options['time_limit_s']:g} s"
        )
        return {"status": "failed", "error": problem_from_error(late)}
    except ModurError as exc:
        return {"status": "failed", "error": problem_from_error(exc)}
    except Exception as exc:
        _log.exception("planning job %s crashed", plan_id)
        return {"status": "failed", "error": _internal(f"{type(exc).__name__}: {exc}")}
    elapsed = time.monotonic() - t0
    stats = dict(plan.get("stats") or {})
    stats.setdefault("time_s", round(elapsed, 4))
    stats["worker"] = worker
    plan["stats"] = stats
    return {"status": "succeeded", "plan": plan, "stats": stats, "elapsed_s": elapsed}


def _internal(detail: str) -> dict[str, Any]:
    return {
        "type": "https://modur.dev/problems/internal_error",
        "title": "Internal error",
        "status": 500,
        "detail": detail,
        "code": "internal_error",
    }


# ------------------------------------------------------------------ service side
@dataclass
class _Running:
    plan_id: str
    slot: int
    future: Future[dict[str, Any]]  # or a Dask future: done(), result(timeout)
    pool: ProcessPoolExecutor | None  # None on a cluster
    deadline_s: float


class PlanningJobs:
    """Runs the queued plans of ``store`` with ``plan_fn`` in ``workers`` processes.

    Call :meth:`start` once (after :meth:`Store.recover_plans`), :meth:`wake` after a
    plan is queued, :meth:`cancel` to cancel one, :meth:`stop` at shutdown.
    """

    def __init__(
        self,
        store: Store,
        hub: EventHub,
        plan_fn: PlanFunction,
        *,
        workers: int = 1,
        max_attempts: int = 2,
        warm_up: Callable[[], None] | None = None,
    ) -> None:
        self._store, self._hub, self._plan_fn = store, hub, plan_fn
        self._warm_up = warm_up
        self._workers, self._max_attempts = workers, max_attempts
        self._ctx = mp.get_context("spawn")
        self._flags: Any = self._ctx.RawArray("b", workers)
        self._progress: Any = self._ctx.Queue()
        self._pool: ProcessPoolExecutor | None = None
        self._running: dict[str, _Running] = {}
        self._lock = threading.Condition()
        self._stopping = False
        self._threads: list[threading.Thread] = []

    # -------------------------------------------------------------- control
    def start(self) -> None:
        self._pool = self._new_pool()
        self._start_threads()

    def _start_threads(self) -> None:
        for target, name in ((self._dispatch, "dispatch"), (self._drain, "progress")):
            thread = threading.Thread(target=target, name=f"modur-jobs-{name}", daemon=True)
            thread.start()
            self._threads.append(thread)

    def _new_pool(self) -> ProcessPoolExecutor:
        pool = ProcessPoolExecutor(
            self._workers,
            mp_context=self._ctx,
            initializer=_init_worker,
            initargs=(self._flags, self._progress, os.getpid()),
        )
        for _ in range(self._workers):
            pool.submit(_warm, self._plan_fn, self._warm_up)  # start before the first job
        return pool

    def wake(self) -> None:
        """A plan was queued: let the dispatcher look."""
        with self._lock:
            self._lock.notify_all()

    def running(self) -> list[str]:
        with self._lock:
            return list(self._running)

    def cancel(self, plan_id: str) -> str | None:
        """Cancel ``plan_id``: a queued plan at once, a running one through its slot.

        Returns the plan's status after the request (``None``: no such plan).
        """
        self._store.request_cancel(plan_id)
        with self._lock:
            job = self._running.get(plan_id)
            if job is not None:
                self._ask_to_stop(job)
                return "running"
        plan = self._store.get_plan(plan_id)
        if plan is None:
            return None
        if plan["status"] == "queued" and self._store.finish_plan(plan_id, "cancelled"):
            self._hub.notify(f"plan:{plan_id}")
            return "cancelled"
        return str(plan["status"])

    def stop(self, timeout_s: float = 5.0) -> None:
        """Stop dispatching; ask running planners to stop; leave them to re-run on restart."""
        with self._lock:
            self._stopping = True
            for job in self._running.values():
                self._ask_to_stop(job)
            self._lock.notify_all()
        deadline = time.monotonic() + timeout_s
        for job in list(self._running.values()):
            with contextlib.suppress(Exception):
                job.future.result(timeout=max(0.0, deadline - time.monotonic()))
        self._shut_down_workers()
        for thread in self._threads:
            thread.join(timeout=2.0)

    def _ask_to_stop(self, job: _Running) -> None:
        """Ask a running planner to stop (it reads its flag between two expansions)."""
        self._flags[job.slot] = 1

    def _shut_down_workers(self) -> None:
        if self._pool is not None:
            stuck = any(not job.future.done() for job in self._running.values())
            processes = list(getattr(self._pool, "_processes", {}).values())
            self._pool.shutdown(wait=not stuck, cancel_futures=True)
            for process in processes if stuck else ():
                process.terminate()  # a planner that ignored its stop flag
        self._progress.put(None)

    def _next_progress(self, timeout_s: float) -> tuple[str, dict[str, Any]] | None:
        """The next progress report from a worker; ``queue.Empty`` after ``timeout_s``,
        ``None`` when the workers are gone."""
        item: tuple[str, dict[str, Any]] | None = self._progress.get(timeout=timeout_s)
        return item

    # ------------------------------------------------------------- dispatch
    def _free_slot(self) -> int | None:
        used = {job.slot for job in self._running.values()}
        return next((s for s in range(self._workers) if s not in used), None)

    def _dispatch(self) -> None:
        while True:
            with self._lock:
                if self._stopping:
                    return
                # Under the lock: a cancel either sees the job in _running or finds it
                # still queued (start_plan refuses a plan whose cancel is requested).
                started = self._free_slot() is not None and self._start_next()
                if not started:
                    self._lock.wait(timeout=1.0)
                    self._check_deadlines()

    def _start_next(self) -> bool:
        for plan_id in self._store.queued_plans():
            row = self._store.start_plan(plan_id)
            if row is None:
                continue
            self._hub.notify(f"plan:{plan_id}")
            self._submit(plan_id, row["request"])
            return True
        return False

    def _submit(self, plan_id: str, request: dict[str, Any]) -> None:
        options = dict(request["options"])
        slot = self._free_slot()
        assert slot is not None and self._pool is not None
        self._flags[slot] = 0
        args = (self._plan_fn, slot, plan_id, request["start"], request["goal"], options)
        try:
            future = self._pool.submit(_run_job, *args)
        except (BrokenProcessPool, RuntimeError):
            self._pool = self._new_pool()
            future = self._pool.submit(_run_job, *args)
        now = time.monotonic()
        deadline = now + hard_deadline_s(float(options["time_limit_s"])) + 10.0
        self._running[plan_id] = _Running(plan_id, slot, future, self._pool, deadline)
        future.add_done_callback(functools.partial(self._done, plan_id))

    def _check_deadlines(self) -> None:
        """Fail a job whose worker has not answered well past its hard deadline."""
        now = time.monotonic()
        for job in self._running.values():
            if now > job.deadline_s and not job.future.done():
                self._ask_to_stop(job)
                err = PlanningTimeout("the planner did not stop at its time limit")
                if self._store.finish_plan(job.plan_id, "failed", error=problem_from_error(err)):
                    self._hub.notify(f"plan:{job.plan_id}")

    def _done(self, plan_id: str, future: Future[dict[str, Any]]) -> None:
        with self._lock:
            job = self._running.pop(plan_id, None)
            stopping = self._stopping
            self._lock.notify_all()
        try:
            outcome = future.result()
        except BrokenProcessPool:
            outcome = {"status": "crashed"}
        except Exception as exc:  # the pool was shut down under the job
            outcome = {"status": "crashed", "detail": repr(exc)}
        if stopping and outcome["status"] != "succeeded":
            return  # interrupted by shutdown: recovery runs it again at the next start
        if outcome["status"] == "crashed":
            self._replace_pool(job.pool if job else None)
            failure = self._after_crash(plan_id)
            if failure is None:
                return
            outcome = failure
        self._store.finish_plan(
            plan_id,
            outcome["status"],
            plan=outcome.get("plan"),
            error=outcome.get("error"),
            stats=outcome.get("stats"),
        )
        self._hub.notify(f"plan:{plan_id}")

    def _replace_pool(self, broken: ProcessPoolExecutor | None) -> None:
        with self._lock:
            if broken is not None and broken is self._pool and not self._stopping:
                broken.shutdown(wait=False, cancel_futures=False)
                self._pool = self._new_pool()

    def _after_crash(self, plan_id: str) -> dict[str, Any] | None:
        """Re-queue a plan whose worker died (``None``), or its failure when out of tries."""
        plan = self._store.get_plan(plan_id)
        attempts = plan["attempts"] if plan else self._max_attempts
        detail = f"the planning process died (attempt {attempts} of {self._max_attempts})"
        if attempts < self._max_attempts and self._store.requeue_plan(plan_id, detail):
            self._hub.notify(f"plan:{plan_id}")
            self.wake()
            return None
        return {"status": "failed", "error": _internal(detail)}

    def _drain(self) -> None:
        while True:
            try:
                item = self._next_progress(1.0)
            except queue.Empty:
                if self._stopping:
                    return
                continue
            except (EOFError, OSError):
                return
            if item is None:
                return
            plan_id, report = item
            try:
                self._store.plan_progress(plan_id, report)
            except Exception:
                _log.exception("could not store progress of %s", plan_id)
                continue
            self._hub.notify(f"plan:{plan_id}")
