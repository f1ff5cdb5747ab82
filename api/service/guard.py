"""What every request passes before any route sees it: the browser-safety rules and the
body limit, as one pure ASGI middleware.

- **Host allowlist**: the ``Host`` header must name the service (the loopback names,
  the address it listens on, and every ``--allowed-host``); anything else is a
  ``400 host_not_allowed``. A DNS-rebinding page reaches the service under its own
  name, so it is refused even on loopback.
- **Origin**: a state-changing request (any method but GET, HEAD, OPTIONS) that a
  browser marks as coming from another site (an ``Origin`` other than the service's
  own, ``Origin: null``, or ``Sec-Fetch-Site: cross-site``) is a ``403
  forbidden_origin``.
- **JSON only**: every POST must say ``Content-Type: application/json`` (a route
  without a body, such as ``/estop``, takes no body or an empty object), else
  ``415 unsupported_media_type``. A browser cannot send that type without a CORS
  preflight, which the service never grants, so no cross-site "simple request"
  reaches a state-changing route.
- **Body limit**: a body over :data:`MAX_BODY_BYTES` is a ``413 payload_too_large``,
  counted as the bytes arrive (with or without ``Content-Length``), so an oversize
  body is refused as soon as the limit is passed and never held in memory. The
  connection is closed after that answer; the rest of the body is not read.
- **Text that JSON cannot carry back**: a body with a lone UTF-16 surrogate
  (``"\\ud800"``) or the non-JSON constants ``NaN``/``Infinity`` is a ``400
  malformed_request`` with the place, before anything is stored.

The accepted body is handed on in one piece, so the routes and the idempotency layer
read it from memory.
"""

from __future__ import annotations

import json
from collections.abc import Iterable
from typing import Any
from urllib.parse import urlsplit

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from api.service.problems import problem_bytes

__all__ = ["MAX_BODY_BYTES", "SAFE_METHODS", "RequestGuard", "host_name", "json_text_problem"]

MAX_BODY_BYTES = 4 * 1024 * 1024
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_JSON_TYPES = ("application/json",)
# Cheap tests on the raw bytes: only a body containing one of these is decoded twice.
_SUSPECT = (b"\\ud8", b"\\ud9", b"\\uda", b"\\udb", b"\\udc", b"\\udd", b"\\ude", b"\\udf")
_SUSPECT_CONSTANTS = (b"NaN", b"Infinity")


def host_name(value: str) -> str:
    """``"Example.org:8000"`` -> ``"example.org"``; ``"[::1]:80"`` -> ``"::1"``."""
    value = value.strip().lower()
    if value.startswith("["):
        return value[1:].split("]", 1)[0]
    if value.count(":") == 1:
        return value.split(":", 1)[0]
    return value


class RequestGuard:
    """Wraps ``app``; ``allowed_hosts`` are host names (no port), compared lowercased."""

    def __init__(
        self, app: ASGIApp, *, allowed_hosts: Iterable[str], max_body_bytes: int = MAX_BODY_BYTES
    ) -> None:
        self.app = app
        self.allowed = frozenset(host_name(h) for h in allowed_hosts)
        self.max_body_bytes = max_body_bytes

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await self.app(scope, receive, send)
            return
        headers = _headers(scope)
        host = headers.get("host", "")
        if host_name(host) not in self.allowed:
            shown = host if len(host) <= 100 else host[:100] + "..."
            detail = (
                f"Host {shown!r} is not one this service answers to "
                "(start it with --allowed-host NAME to add one)"
            )
            await _answer(send, 400, "host_not_allowed", detail)
            return
        method = scope.get("method", "GET")
        if scope["type"] != "http" or method in SAFE_METHODS:
            await self.app(scope, receive, send)
            return
        refusal = _cross_site(headers, host)
        if refusal is not None:
            await _answer(send, 403, "forbidden_origin", refusal)
            return
        if method == "POST" and not _is_json(headers.get("content-type", "")):
            detail = (
                "a POST must say 'Content-Type: application/json' "
                "(with no body, or {}, where the route takes none)"
            )
            await _answer(send, 415, "unsupported_media_type", detail)
            return
        length = headers.get("content-length")
        if length is not None and (not length.isdigit() or int(length) > self.max_body_bytes):
            await _too_large(send, self.max_body_bytes)
            return
        body = await self._read(receive)
        if body is None:
            await _too_large(send, self.max_body_bytes)
            return
        problem = json_text_problem(body)
        if problem is not None:
            await _answer(send, 400, "malformed_request", problem)
            return
        await self.app(scope, _replay(body, receive), send)

    async def _read(self, receive: Receive) -> bytes | None:
        """The whole body, or ``None`` as soon as it passes the limit."""
        parts: list[bytes] = []
        size = 0
        while True:
            message = await receive()
            if message["type"] == "http.disconnect":
                break
            chunk = message.get("body", b"")
            size += len(chunk)
            if size > self.max_body_bytes:
                return None
            parts.append(chunk)
            if not message.get("more_body", False):
                break
        return b"".join(parts)


def json_text_problem(body: bytes) -> str | None:
    """Why a JSON body cannot be taken (a lone surrogate, NaN or Infinity), with its
    place; ``None`` when it can (or when it is not JSON at all: the route says so)."""
    if not any(s in body for s in _SUSPECT) and not any(c in body for c in _SUSPECT_CONSTANTS):
        return None

    def constant(name: str) -> Any:
        raise ValueError(f"{name} is not a JSON number")

    try:
        data = json.loads(body, parse_constant=constant)
    except ValueError as exc:
        if "is not a JSON number" in str(exc):
            return f"the request body is not JSON: {exc}"
        return None  # not JSON: the route's own check answers
    place = _surrogate_place(data, "$")
    if place is None:
        return None
    return f"{place}: a lone UTF-16 surrogate is not text (JSON strings must be Unicode)"


def _surrogate_place(value: Any, path: str) -> str | None:
    stack: list[tuple[Any, str]] = [(value, path)]
    while stack:
        item, where = stack.pop()
        if isinstance(item, str):
            if not _is_text(item):
                return where
        elif isinstance(item, dict):
            for key, sub in item.items():
                shown = key if len(key) <= 40 and key.isidentifier() else "[key]"
                if not _is_text(key):
                    return f"{where} (a key)"
                stack.append((sub, f"{where}.{shown}"))
        elif isinstance(item, list):
            stack.extend((sub, f"{where}[{i}]") for i, sub in enumerate(item))
    return None


def _is_text(text: str) -> bool:
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _headers(scope: Scope) -> dict[str, str]:
    return {k.decode("latin-1").lower(): v.decode("latin-1") for k, v in scope["headers"]}


def _cross_site(headers: dict[str, str], host: str) -> str | None:
    if headers.get("sec-fetch-site", "") == "cross-site":
        return "a cross-site request from a browser may not change anything here"
    origin = headers.get("origin")
    if origin is None:
        return None
    parts = urlsplit(origin) if origin != "null" else None
    if parts is None or parts.scheme not in ("http", "https") or not parts.netloc:
        return "a request from an opaque origin may not change anything here"
    if parts.netloc.lower() != host.strip().lower():
        shown = origin if len(origin) <= 100 else origin[:100] + "..."
        return f"Origin {shown!r} is another site: it may not change anything here"
    return None


def _is_json(content_type: str) -> bool:
    media = content_type.split(";", 1)[0].strip().lower()
    return media in _JSON_TYPES or (media.startswith("application/") and media.endswith("+json"))


def _replay(body: bytes, receive: Receive) -> Receive:
    sent = False

    async def replay() -> Message:
        nonlocal sent
        if not sent:
            sent = True
            return {"type": "http.request", "body": body, "more_body": False}
        return await receive()  # after the body: the client's disconnect

    return replay


async def _too_large(send: Send, limit: int) -> None:
    detail = f"request body over {limit // (1024 * 1024)} MiB"
    await _answer(send, 413, "payload_too_large", detail, close=True)


async def _answer(send: Send, status: int, code: str, detail: str, *, close: bool = False) -> None:
    body = problem_bytes(status, code, detail)
    headers = [
        (b"content-type", b"application/problem+json"),
        (b"content-length", str(len(body)).encode()),
    ]
    if close:
        headers.append((b"connection", b"close"))
    await send({"type": "http.response.start", "status": status, "headers": headers})
    await send({"type": "http.response.body", "body": body, "more_body": False})
