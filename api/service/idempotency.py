"""``Idempotency-Key`` on POST requests, as an ASGI middleware over the store (inside
:class:`api.service.guard.RequestGuard`, which has already bounded the body).

The first request with a key claims it; its response, when 2xx, is stored with the
request's fingerprint (method, path, query, body, credentials) before it is sent,
and a repeat with the same key and fingerprint gets the stored response again
(``Idempotent-Replayed: true``) without running twice. A repeat while the first is
still running is a 409; the same key with a different request a 422. A request that
ended in an error leaves no record, so a retry runs it afresh. ``POST /estop`` is
never replayed: every emergency stop runs.
"""

from __future__ import annotations

import asyncio
import hashlib
from collections.abc import Callable
from typing import Any

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.service.problems import problem_bytes
from api.service.store import Store

__all__ = ["NEVER_REPLAYED", "IdempotencyMiddleware"]

# An emergency stop always runs: a retried stop must stop whatever moves now.
NEVER_REPLAYED = frozenset({"/estop"})
_KEPT_HEADERS = ("content-type", "location")


def _problem(status: int, code: str, detail: str) -> tuple[int, bytes]:
    return status, problem_bytes(status, code, detail)


class IdempotencyMiddleware:
    """Wraps ``app``; ``store`` is looked up per request (it exists only while running)."""

    def __init__(self, app: ASGIApp, store: Callable[[], Store | None]) -> None:
        self.app = app
        self._store = store

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] != "POST":
            await self.app(scope, receive, send)
            return
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        key = headers.get("idempotency-key")
        store = self._store()
        if key is None or store is None or scope["path"] in NEVER_REPLAYED:
            await self.app(scope, receive, send)
            return
        if not 1 <= len(key) <= 255 or not key.isprintable():
            await _send(send, *_problem(400, "malformed_request", "bad Idempotency-Key header"))
            return
        body = await _read_body(receive)
        fingerprint = _fingerprint(scope, headers, body)
        record = await asyncio.to_thread(store.idempotency_begin, key, fingerprint)
        if record is not None:
            await self._repeat(send, record, fingerprint, key)
            return
        await self._first(scope, body, send, store, key)

    async def _repeat(self, send: Send, record: Any, fingerprint: str, key: str) -> None:
        if record.fingerprint != fingerprint:
            detail = f"Idempotency-Key {key!r} was used for a different request"
            await _send(send, *_problem(422, "idempotency_key_reused", detail))
        elif record.state == "pending":
            detail = f"the request with Idempotency-Key {key!r} is still running"
            await _send(send, *_problem(409, "idempotency_key_in_progress", detail))
        else:
            extra = [(b"idempotent-replayed", b"true")]
            raw = [(k.encode(), v.encode()) for k, v in record.headers.items()]
            await _send(send, record.status, record.body, raw + extra, keep_type=True)

    async def _first(self, scope: Scope, body: bytes, send: Send, store: Store, key: str) -> None:
        sent_body = False

        async def replay_receive() -> Message:
            nonlocal sent_body
            if not sent_body:
                sent_body = True
                return {"type": "http.request", "body": body, "more_body": False}
            return {"type": "http.disconnect"}

        start: Message = {}
        chunks: list[bytes] = []

        async def capture(message: Message) -> None:
            nonlocal start
            if message["type"] == "http.response.start":
                start = message
            elif message["type"] == "http.response.body":
                chunks.append(message.get("body", b""))

        try:
            await self.app(scope, replay_receive, capture)
        except BaseException:
            await asyncio.to_thread(store.idempotency_release, key)
            raise
        status = int(start.get("status", 500))
        content = b"".join(chunks)
        if 200 <= status < 300:
            kept = {
                k.decode("latin-1"): v.decode("latin-1")
                for k, v in start.get("headers", [])
                if k.decode("latin-1").lower() in _KEPT_HEADERS
            }
            await asyncio.to_thread(store.idempotency_finish, key, status, kept, content)
        else:
            await asyncio.to_thread(store.idempotency_release, key)
        await send(start)
        await send({"type": "http.response.body", "body": content, "more_body": False})


def _fingerprint(scope: Scope, headers: dict[str, str], body: bytes) -> str:
    h = hashlib.sha256()
    for part in (scope["method"], scope["path"], scope.get("query_string", b"").decode()):
        h.update(part.encode() + b"\0")
    h.update(headers.get("authorization", "").encode() + b"\0")
    h.update(body)
    return h.hexdigest()


async def _read_body(receive: Receive) -> bytes:
    parts: list[bytes] = []
    while True:
        message = await receive()
        if message["type"] == "http.disconnect":
            break
        parts.append(message.get("body", b""))
        if not message.get("more_body", False):
            break
    return b"".join(parts)


async def _send(
    send: Send,
    status: int | None,
    body: bytes,
    headers: list[tuple[bytes, bytes]] | None = None,
    *,
    keep_type: bool = False,
) -> None:
    raw = list(headers or [])
    if not keep_type:
        raw.append((b"content-type", b"application/problem+json"))
    raw.append((b"content-length", str(len(body)).encode()))
    await send({"type": "http.response.start", "status": status or 500, "headers": raw})
    await send({"type": "http.response.body", "body": body, "more_body": False})
