"""The plumbing of :mod:`api.service.store`: the schema, its migrations, connections,
transactions and the events table that every other table's writes append to."""

from __future__ import annotations

import contextlib
import json
import sqlite3
import threading
import time
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from topology.errors import InputError

__all__ = [
    "EXECUTION_ACTIVE",
    "EXECUTION_TERMINAL",
    "PLAN_ACTIVE",
    "PLAN_TERMINAL",
    "SCHEMA_VERSION",
    "EventRow",
    "IdempotencyRecord",
    "StoreBase",
    "dumps",
    "loads",
    "new_id",
]

SCHEMA_VERSION = 1
PLAN_ACTIVE = ("queued", "running")
PLAN_TERMINAL = ("succeeded", "failed", "cancelled")
EXECUTION_ACTIVE = ("queued", "running")
EXECUTION_TERMINAL = ("succeeded", "failed", "aborted", "interrupted")

_SCHEMA_V1 = """
CREATE TABLE configurations (
    id TEXT PRIMARY KEY, key TEXT, body TEXT NOT NULL, created_at REAL NOT NULL);
CREATE TABLE plans (
    id TEXT PRIMARY KEY, status TEXT NOT NULL, request TEXT NOT NULL,
    plan TEXT, error TEXT, stats TEXT NOT NULL DEFAULT '{}',
    attempts INTEGER NOT NULL DEFAULT 0, cancel_requested INTEGER NOT NULL DEFAULT 0,
    replay TEXT, preview TEXT,
    created_at REAL NOT NULL, started_at REAL, finished_at REAL, updated_at REAL NOT NULL);
CREATE INDEX plans_by_status ON plans (status, created_at);
CREATE TABLE executions (
    id TEXT PRIMARY KEY, plan_id TEXT NOT NULL REFERENCES plans (id),
    status TEXT NOT NULL, modules TEXT NOT NULL, steps_total INTEGER NOT NULL,
    steps_done INTEGER NOT NULL DEFAULT 0, last_confirmed_step INTEGER,
    error TEXT, abort_requested INTEGER NOT NULL DEFAULT 0,
    created_at REAL NOT NULL, started_at REAL, finished_at REAL, updated_at REAL NOT NULL);
CREATE INDEX executions_by_status ON executions (status);
CREATE TABLE journal (
    execution_id TEXT NOT NULL REFERENCES executions (id), seq INTEGER NOT NULL,
    entry TEXT NOT NULL, at REAL NOT NULL, PRIMARY KEY (execution_id, seq));
CREATE TABLE events (
    id INTEGER PRIMARY KEY AUTOINCREMENT, topic TEXT NOT NULL, event TEXT NOT NULL,
    data TEXT NOT NULL, at REAL NOT NULL);
CREATE INDEX events_by_topic ON events (topic, id);
CREATE TABLE robot (name TEXT PRIMARY KEY, value TEXT NOT NULL, updated_at REAL NOT NULL);
CREATE TABLE idempotency (
    key TEXT PRIMARY KEY, fingerprint TEXT NOT NULL, state TEXT NOT NULL,
    status INTEGER, headers TEXT, body BLOB, created_at REAL NOT NULL);
"""
_MIGRATIONS = {1: _SCHEMA_V1}


def new_id(prefix: str) -> str:
    """A fresh resource id such as ``plan_1f0c...`` (prefix, underscore, 20 hex digits)."""
    return f"{prefix}_{uuid.uuid4().hex[:20]}"


def dumps(value: Any) -> str:
    return json.dumps(value, allow_nan=False, separators=(",", ":"))


def loads(text: str | None) -> Any:
    return None if text is None else json.loads(text)


@dataclass(frozen=True)
class EventRow:
    """One stored event: its global id (the SSE id), name and JSON data."""

    id: int
    event: str
    data: dict[str, Any]


@dataclass(frozen=True)
class IdempotencyRecord:
    """A finished request's response, replayed for a repeated Idempotency-Key."""

    fingerprint: str
    state: Literal["pending", "done"]
    status: int | None
    headers: dict[str, str]
    body: bytes


class StoreBase:
    """Connections (one per thread), transactions, migrations and events."""

    def __init__(self, path: Path, *, synchronous: str = "FULL") -> None:
        self.path = Path(path)
        self._synchronous = synchronous
        self._local = threading.local()
        self._all: list[sqlite3.Connection] = []
        self._lock = threading.Lock()
        self._migrate()

    # ------------------------------------------------------------ plumbing
    def _conn(self) -> sqlite3.Connection:
        conn: sqlite3.Connection | None = getattr(self._local, "conn", None)
        if conn is None:
            conn = sqlite3.connect(self.path, isolation_level=None, timeout=10.0)
            conn.row_factory = sqlite3.Row
            conn.execute("PRAGMA journal_mode=WAL")
            conn.execute(f"PRAGMA synchronous={self._synchronous}")
            conn.execute("PRAGMA foreign_keys=ON")
            self._local.conn = conn
            with self._lock:
                self._all.append(conn)
        return conn

    @contextlib.contextmanager
    def _tx(self) -> Iterator[sqlite3.Connection]:
        conn = self._conn()
        conn.execute("BEGIN IMMEDIATE")
        try:
            yield conn
        except BaseException:
            conn.execute("ROLLBACK")
            raise
        conn.execute("COMMIT")

    def _migrate(self) -> None:
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            conn = self._conn()
            version = conn.execute("PRAGMA user_version").fetchone()[0]
        except sqlite3.DatabaseError as exc:
            raise InputError(f"{self.path}: not a MODUR database ({exc})") from exc
        if version > SCHEMA_VERSION:
            raise InputError(
                f"{self.path}: database schema version {version} is newer than this "
                f"software's {SCHEMA_VERSION}; upgrade MODUR"
            )
        for target in range(version + 1, SCHEMA_VERSION + 1):
            with self._tx() as c:
                for statement in _MIGRATIONS[target].split(";"):
                    if statement.strip():
                        c.execute(statement)
                c.execute(f"PRAGMA user_version={target}")

    def close(self) -> None:
        """Close every thread's connection (the store is unusable afterwards)."""
        with self._lock:
            for conn in self._all:
                with contextlib.suppress(sqlite3.Error):
                    conn.close()
            self._all.clear()
        self._local = threading.local()

    def schema_version(self) -> int:
        return int(self._conn().execute("PRAGMA user_version").fetchone()[0])

    # -------------------------------------------------------------- events
    def _event(self, c: sqlite3.Connection, topic: str, event: str, data: dict[str, Any]) -> int:
        cur = c.execute(
            "INSERT INTO events (topic, event, data, at) VALUES (?, ?, ?, ?)",
            (topic, event, dumps(data), time.time()),
        )
        return int(cur.lastrowid or 0)

    def add_event(self, topic: str, event: str, data: dict[str, Any]) -> int:
        with self._tx() as c:
            return self._event(c, topic, event, data)

    def events_after(self, topic: str, after_id: int, limit: int = 500) -> list[EventRow]:
        rows = self._conn().execute(
            "SELECT id, event, data FROM events WHERE topic = ? AND id > ? ORDER BY id LIMIT ?",
            (topic, after_id, limit),
        )
        return [EventRow(r[0], r[1], json.loads(r[2])) for r in rows]
