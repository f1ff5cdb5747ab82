"""Planning jobs on a Dask cluster (``modur serve --dask ADDRESS``).

The queue, the store and the events are those of :class:`api.service.jobs.PlanningJobs`;
only where a job runs changes. Each job is a Dask task (:func:`_run_on_worker`) on
whatever worker the scheduler picks; per job, a Dask ``Event`` named after the plan is its
stop flag (the worker looks at it at most every :data:`STOP_POLL_S`, so a cancel or the
hard deadline stops it within a second), and one Dask ``Queue`` per service carries the
progress reports back. A worker that dies mid-job: the scheduler runs the task again on
another worker; when it gives up (``KilledWorker``) the job is re-queued or failed like a
crashed local process, never left ``running``.
"""

from __future__ import annotations

import contextlib
import logging
import queue
import time
import uuid
from collections.abc import Callable
from typing import Any

from api.service.domain import PlanFunction
from api.service.events import EventHub
from api.service.jobs import PlanningJobs, _Running, hard_deadline_s, run_planning
from api.service.store import Store
from topology.errors import InputError

__all__ = ["DaskPlanningJobs"]

_log = logging.getLogger("modur.service.jobs")
STOP_POLL_S = 0.2


def _run_on_worker(
    plan_fn: PlanFunction,
    plan_id: str,
    start: dict[str, Any],
    goal: dict[str, Any],
    options: dict[str, Any],
    stop_name: str,
    progress_name: str,
    warm_up: Callable[[], None] | None,
) -> dict[str, Any]:
    """The task a worker runs: one planning call, stopped by the job's Event."""
    from distributed import Event, Queue, get_worker

    if warm_up is not None:
        warm_up()
    stop, reports = Event(stop_name), Queue(progress_name)
    seen = {"at": 0.0, "set": False}

    def cancelled() -> bool:
        now = time.monotonic()
        if not seen["set"] and now - seen["at"] >= STOP_POLL_S:
            seen["at"], seen["set"] = now, bool(stop.is_set())
        return bool(seen["set"])

    def send(item: tuple[str, dict[str, Any]]) -> None:
        with contextlib.suppress(Exception):  # progress is best effort
            reports.put(item, timeout=1)

    return run_planning(
        plan_fn,
        plan_id,
        start,
        goal,
        options,
        cancelled=cancelled,
        send=send,
        worker=str(get_worker().address),
    )


class DaskPlanningJobs(PlanningJobs):
    """:class:`PlanningJobs` whose jobs run on the Dask scheduler at ``address``;
    ``workers`` is how many jobs are in flight at once (the cluster's size)."""

    def __init__(
        self,
        store: Store,
        hub: EventHub,
        plan_fn: PlanFunction,
        *,
        address: str,
        workers: int = 1,
        max_attempts: int = 2,
        warm_up: Callable[[], None] | None = None,
    ) -> None:
        super().__init__(
            store, hub, plan_fn, workers=workers, max_attempts=max_attempts, warm_up=warm_up
        )
        self._address = address
        self._client: Any = None
        self._reports: Any = None
        self._events: dict[str, Any] = {}

    def start(self) -> None:
        """Connect to the scheduler, then dispatch as the local pool does.

        Raises:
            InputError: the scheduler cannot be reached within 10 s.
        """
        from distributed import Client, Queue

        try:
            self._client = Client(self._address, timeout="10s", set_as_default=False)
        except (OSError, TimeoutError) as exc:
            raise InputError(f"--dask {self._address}: cannot reach the scheduler ({exc})") from exc
        self._reports = Queue(f"modur-progress-{uuid.uuid4().hex}", client=self._client)
        self._start_threads()

    def _submit(self, plan_id: str, request: dict[str, Any]) -> None:
        from distributed import Event

        options = dict(request["options"])
        slot = self._free_slot()
        assert slot is not None
        stop_name = f"modur-stop-{plan_id}-{uuid.uuid4().hex}"
        self._events[plan_id] = Event(stop_name, client=self._client)
        future = self._client.submit(
            _run_on_worker,
            self._plan_fn,
            plan_id,
            request["start"],
            request["goal"],
            options,
            stop_name,
            self._reports.name,
            self._warm_up,
            key=f"modur-plan-{plan_id}-{uuid.uuid4().hex}",
            pure=False,
        )
        deadline = time.monotonic() + hard_deadline_s(float(options["time_limit_s"])) + 10.0
        self._running[plan_id] = _Running(plan_id, slot, future, None, deadline)
        future.add_done_callback(lambda f: self._finished(plan_id, f))

    def _finished(self, plan_id: str, future: Any) -> None:
        self._events.pop(plan_id, None)
        self._done(plan_id, future)

    def _ask_to_stop(self, job: _Running) -> None:
        event = self._events.get(job.plan_id)
        if event is not None:
            try:
                event.set()
            except Exception:  # the scheduler is gone: the job ends with it
                _log.warning("could not ask %s to stop on the cluster", job.plan_id)

    def _replace_pool(self, broken: Any) -> None:
        """Nothing to replace: the scheduler owns the workers."""

    def _shut_down_workers(self) -> None:
        if self._client is not None:
            with contextlib.suppress(Exception):
                self._client.close(timeout=5)

    def _next_progress(self, timeout_s: float) -> tuple[str, dict[str, Any]] | None:
        if self._stopping:
            return None
        try:
            item = self._reports.get(timeout=timeout_s)
        except TimeoutError:
            raise queue.Empty from None
        except Exception:  # the client is closing or the scheduler is gone
            if self._stopping:
                return None
            time.sleep(timeout_s)
            raise queue.Empty from None
        plan_id, report = item
        return str(plan_id), dict(report)
