"""Server-Sent Events: stored events streamed to clients, woken from any thread.

Events live in the store (so a client that reconnects with ``Last-Event-ID`` misses
nothing, even across a restart); :class:`EventHub` only wakes the streams of a topic
when something new was written, from whichever thread wrote it.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import threading
from collections.abc import AsyncIterator, Callable, Iterator
from typing import Any

from api.service.store import EventRow, Store

__all__ = ["KEEPALIVE_S", "EventHub", "final_status", "format_sse", "sse_stream"]

KEEPALIVE_S = 15.0


class EventHub:
    """Wakes the SSE streams waiting on a topic (``plan:<id>``, ``execution:<id>``)."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._waiters: dict[str, set[tuple[asyncio.AbstractEventLoop, asyncio.Event]]] = {}
        self.closed = False

    def notify(self, topic: str) -> None:
        """Something was stored under ``topic``: wake its streams (thread-safe)."""
        with self._lock:
            waiters = list(self._waiters.get(topic, ()))
        for loop, event in waiters:
            with contextlib.suppress(RuntimeError):  # that loop has closed
                loop.call_soon_threadsafe(event.set)

    def close(self) -> None:
        """Wake every stream so that it can end (at shutdown)."""
        self.closed = True
        with self._lock:
            topics = list(self._waiters)
        for topic in topics:
            self.notify(topic)

    @contextlib.contextmanager
    def subscribe(self, topic: str) -> Iterator[asyncio.Event]:
        """An event set whenever ``topic`` is notified, registered for the block."""
        entry = (asyncio.get_running_loop(), asyncio.Event())
        with self._lock:
            self._waiters.setdefault(topic, set()).add(entry)
        try:
            yield entry[1]
        finally:
            with self._lock:
                waiters = self._waiters.get(topic)
                if waiters is not None:
                    waiters.discard(entry)
                    if not waiters:
                        del self._waiters[topic]


def format_sse(row: EventRow) -> str:
    """One event in the text/event-stream format (id, event name, one data line)."""
    data = json.dumps(row.data, separators=(",", ":"), allow_nan=False)
    return f"id: {row.id}\nevent: {row.event}\ndata: {data}\n\n"


async def sse_stream(
    store: Store,
    hub: EventHub,
    topic: str,
    *,
    after_id: int,
    is_final: Callable[[EventRow], bool],
    keepalive_s: float = KEEPALIVE_S,
) -> AsyncIterator[str]:
    """Every event of ``topic`` after ``after_id``, then live ones; ends after a final one.

    Store reads go to a worker thread so a slow disk never stalls the event loop.
    """
    last = after_id
    yield "retry: 1000\n\n"
    with hub.subscribe(topic) as woken:
        while True:
            # Cleared before the read: a notification during the read is not lost.
            woken.clear()
            rows: list[EventRow] = await asyncio.to_thread(store.events_after, topic, last)
            for row in rows:
                last = row.id
                yield format_sse(row)
                if is_final(row):
                    return
            if hub.closed:
                return
            if rows:
                continue
            try:
                await asyncio.wait_for(woken.wait(), keepalive_s)
            except TimeoutError:
                yield ": keep-alive\n\n"


def final_status(statuses: tuple[str, ...]) -> Callable[[EventRow], bool]:
    """A predicate: a ``status`` event whose status is one of ``statuses``."""

    def check(row: EventRow) -> bool:
        data: dict[str, Any] = row.data
        return row.event == "status" and data.get("status") in statuses

    return check
