"""Group commit for accepting plans: every ``POST /plans`` waiting at the same moment is
stored in one transaction, so many clients share one disk sync.

Each request still gets its answer only after its row is committed (``synchronous=FULL``):
nothing is acknowledged that a crash could lose. The writer is one thread; a request
hands it the row and awaits the id.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import queue
import threading
from typing import Any

from api.service.store import Store

__all__ = ["PlanWriter"]

_log = logging.getLogger("modur.service")
_BATCH = 256


class PlanWriter:
    """Stores plan requests for ``store`` in batches; :meth:`create` is awaited per plan."""

    def __init__(self, store: Store) -> None:
        self._store = store
        self._pending: queue.Queue[tuple[dict[str, Any], asyncio.Future[str]] | None] = (
            queue.Queue()
        )
        self._thread = threading.Thread(target=self._run, name="modur-plan-writer", daemon=True)
        self._thread.start()

    async def create(self, request: dict[str, Any]) -> str:
        """Store one plan request (queued); returns its id once committed."""
        future: asyncio.Future[str] = asyncio.get_running_loop().create_future()
        self._pending.put((request, future))
        return await future

    def close(self) -> None:
        self._pending.put(None)
        self._thread.join(timeout=5.0)

    def _run(self) -> None:
        while True:
            first = self._pending.get()
            if first is None:
                return
            batch = [first]
            while len(batch) < _BATCH:
                try:
                    item = self._pending.get_nowait()
                except queue.Empty:
                    break
                if item is None:
                    self._pending.put(None)  # end after this batch
                    break
                batch.append(item)
            try:
                ids = self._store.create_plans([request for request, _ in batch])
            except Exception as exc:  # the whole transaction rolled back: every one fails
                _log.exception("could not store %d plan requests", len(batch))
                for _, future in batch:
                    _settle(future, exc=exc)
                continue
            for (_, future), plan_id in zip(batch, ids, strict=True):
                _settle(future, result=plan_id)


def _settle(
    future: asyncio.Future[str], *, result: str | None = None, exc: Exception | None = None
) -> None:
    def done() -> None:
        if future.done():
            return
        if exc is not None:
            future.set_exception(exc)
        else:
            assert result is not None
            future.set_result(result)

    with contextlib.suppress(RuntimeError):  # a closed loop: nobody waits for the answer
        future.get_loop().call_soon_threadsafe(done)
