"""The service's durable state: one SQLite file in WAL mode.

Tables: configurations, plans, executions, their journals, the events streamed to
clients, the robot's last known state and the Idempotency-Key records. A write is
committed (``synchronous=FULL``) before the request that caused it is answered, so a
restart, even after ``kill -9``, loses nothing that was acknowledged.

The schema is versioned with ``PRAGMA user_version``; :data:`SCHEMA_VERSION` is the
version this code writes, and a newer file is refused rather than misread. Each
thread gets its own connection; JSON columns hold text.
"""

from __future__ import annotations

import json
import time
from typing import Any, Literal

from api.service.store_base import (
    EXECUTION_ACTIVE,
    EXECUTION_TERMINAL,
    PLAN_ACTIVE,
    PLAN_TERMINAL,
    SCHEMA_VERSION,
    EventRow,
    IdempotencyRecord,
    new_id,
)
from api.service.store_base import dumps as _dumps
from api.service.store_base import loads as _loads
from api.service.store_views import StoreViews

__all__ = [
    "EXECUTION_ACTIVE",
    "EXECUTION_TERMINAL",
    "PLAN_ACTIVE",
    "PLAN_TERMINAL",
    "SCHEMA_VERSION",
    "EventRow",
    "IdempotencyRecord",
    "Store",
    "new_id",
]


class Store(StoreViews):
    """The SQLite database at ``path`` (created and migrated on open).

    Raises:
        InputError: the file is not a database, or its schema is newer than this code.
    """

    # ------------------------------------------------------ configurations
    def add_configuration(self, body: dict[str, Any], key: str | None) -> str:
        config_id = new_id("cfg")
        with self._tx() as c:
            c.execute(
                "INSERT INTO configurations VALUES (?, ?, ?, ?)",
                (config_id, key, _dumps(body), time.time()),
            )
        return config_id

    def get_configuration(self, config_id: str) -> dict[str, Any] | None:
        row = (
            self._conn()
            .execute("SELECT * FROM configurations WHERE id = ?", (config_id,))
            .fetchone()
        )
        if row is None:
            return None
        return {"id": row["id"], "key": row["key"], "configuration": _loads(row["body"])}

    # --------------------------------------------------------------- plans
    def create_plan(self, request: dict[str, Any]) -> str:
        return self.create_plans([request])[0]

    def create_plans(self, requests: list[dict[str, Any]]) -> list[str]:
        """Queue plan requests in one transaction (one disk sync for all); their ids."""
        ids = [new_id("plan") for _ in requests]
        texts = [_dumps(request) for request in requests]
        now = time.time()
        with self._tx() as c:
            for i, (plan_id, text) in enumerate(zip(ids, texts, strict=True)):
                at = now + i * 1e-6  # the queue's order is the order of arrival
                c.execute(
                    "INSERT INTO plans (id, status, request, created_at, updated_at) "
                    "VALUES (?, 'queued', ?, ?, ?)",
                    (plan_id, text, at, at),
                )
                self._event(c, f"plan:{plan_id}", "status", {"status": "queued"})
        return ids

    def get_plan(self, plan_id: str, *, with_request: bool = False) -> dict[str, Any] | None:
        cols = "id, status, plan, error, stats, attempts, cancel_requested, created_at, "
        cols += "started_at, finished_at, updated_at" + (", request" if with_request else "")
        row = self._conn().execute(f"SELECT {cols} FROM plans WHERE id = ?", (plan_id,)).fetchone()
        if row is None:
            return None
        out = dict(row)
        for name in ("plan", "error", "stats") + (("request",) if with_request else ()):
            out[name] = _loads(out[name])
        out["cancel_requested"] = bool(out["cancel_requested"])
        return out

    def plan_view_json(self, plan_id: str) -> tuple[str, bytes] | None:
        """(status, the ``GET /plans/{id}`` body as JSON bytes), built from the stored
        JSON text without parsing the plan document again; ``None``: no such plan."""
        row = (
            self._conn()
            .execute(
                "SELECT id, status, plan, error, stats, attempts, cancel_requested, "
                "created_at, updated_at FROM plans WHERE id = ?",
                (plan_id,),
            )
            .fetchone()
        )
        if row is None:
            return None
        head = _dumps({"id": row["id"], "status": row["status"]})[:-1]
        tail = _dumps(
            {
                "attempts": row["attempts"],
                "cancel_requested": bool(row["cancel_requested"]),
                "created_at": row["created_at"],
                "updated_at": row["updated_at"],
            }
        )[1:]
        parts = (
            f'{head},"plan":{row["plan"] or "null"},"error":{row["error"] or "null"},'
            f'"stats":{row["stats"] or "{}"},{tail}'
        )
        return str(row["status"]), parts.encode()

    def queued_plans(self) -> list[str]:
        rows = self._conn().execute(
            "SELECT id FROM plans WHERE status = 'queued' ORDER BY created_at, id"
        )
        return [r[0] for r in rows]

    def start_plan(self, plan_id: str) -> dict[str, Any] | None:
        """queued -> running (counting the attempt); ``None`` when it is not queued."""
        now = time.time()
        with self._tx() as c:
            cur = c.execute(
                "UPDATE plans SET status = 'running', attempts = attempts + 1, started_at = ?, "
                "updated_at = ? WHERE id = ? AND status = 'queued' AND cancel_requested = 0",
                (now, now, plan_id),
            )
            if cur.rowcount != 1:
                return None
            self._event(c, f"plan:{plan_id}", "status", {"status": "running"})
        return self.get_plan(plan_id, with_request=True)

    def finish_plan(
        self,
        plan_id: str,
        status: str,
        *,
        plan: dict[str, Any] | None = None,
        error: dict[str, Any] | None = None,
        stats: dict[str, Any] | None = None,
    ) -> bool:
        """An active plan reaches ``status`` (a terminal one); False if it was not active."""
        assert status in PLAN_TERMINAL, status
        now = time.time()
        with self._tx() as c:
            cur = c.execute(
                "UPDATE plans SET status = ?, plan = ?, error = ?, "
                "stats = COALESCE(?, stats), finished_at = ?, updated_at = ? "
                "WHERE id = ? AND status IN ('queued', 'running')",
                (
                    status,
                    None if plan is None else _dumps(plan),
                    None if error is None else _dumps(error),
                    None if stats is None else _dumps(stats),
                    now,
                    now,
                    plan_id,
                ),
            )
            if cur.rowcount != 1:
                return False
            data: dict[str, Any] = {"status": status}
            if error is not None:
                data["error"] = error
            self._event(c, f"plan:{plan_id}", "status", data)
        return True

    def plan_progress(self, plan_id: str, progress: dict[str, Any]) -> None:
        """Record a progress report: an event, and the plan's running stats."""
        with self._tx() as c:
            c.execute(
                "UPDATE plans SET stats = ?, updated_at = ? WHERE id = ? AND status = 'running'",
                (_dumps(progress), time.time(), plan_id),
            )
            self._event(c, f"plan:{plan_id}", "progress", progress)

    def request_cancel(self, plan_id: str) -> None:
        with self._tx() as c:
            c.execute(
                "UPDATE plans SET cancel_requested = 1, updated_at = ? "
                "WHERE id = ? AND status IN ('queued', 'running')",
                (time.time(), plan_id),
            )

    def recover_plans(self, max_attempts: int) -> tuple[list[str], list[str]]:
        """After a restart: re-queue plans that were running, or fail them when their
        attempts are used up or a cancel was pending. Returns (re-queued, failed)."""
        requeued: list[str] = []
        failed: list[str] = []
        rows = self._conn().execute(
            "SELECT id, status, attempts, cancel_requested FROM plans "
            "WHERE status IN ('queued', 'running') ORDER BY created_at"
        )
        for row in list(rows):
            if row["cancel_requested"]:
                self.finish_plan(row["id"], "cancelled")
            elif row["status"] == "running" and row["attempts"] >= max_attempts:
                reason = (
                    f"interrupted by a service restart after {row['attempts']} attempt(s); "
                    "not run again"
                )
                self.finish_plan(row["id"], "failed", error=_restart_error(reason, row["attempts"]))
                failed.append(row["id"])
            elif row["status"] == "running":
                with self._tx() as c:
                    c.execute(
                        "UPDATE plans SET status = 'queued', updated_at = ? WHERE id = ?",
                        (time.time(), row["id"]),
                    )
                    self._event(
                        c,
                        f"plan:{row['id']}",
                        "status",
                        {"status": "queued", "reason": "service restarted; running again"},
                    )
                requeued.append(row["id"])
            else:
                requeued.append(row["id"])
        return requeued, failed

    def requeue_plan(self, plan_id: str, reason: str) -> bool:
        """A running plan goes back to the queue (its worker died); False if not running."""
        with self._tx() as c:
            cur = c.execute(
                "UPDATE plans SET status = 'queued', updated_at = ? "
                "WHERE id = ? AND status = 'running' AND cancel_requested = 0",
                (time.time(), plan_id),
            )
            if cur.rowcount != 1:
                return False
            self._event(c, f"plan:{plan_id}", "status", {"status": "queued", "reason": reason})
        return True

    def cache_artifact(self, plan_id: str, name: Literal["replay", "preview"], text: str) -> None:
        with self._tx() as c:
            c.execute(f"UPDATE plans SET {name} = ? WHERE id = ?", (text, plan_id))

    def artifact(self, plan_id: str, name: Literal["replay", "preview"]) -> str | None:
        row = self._conn().execute(f"SELECT {name} FROM plans WHERE id = ?", (plan_id,)).fetchone()
        return None if row is None else row[0]

    # ---------------------------------------------------------- executions
    def create_execution(
        self, plan_id: str, modules: list[str], steps_total: int, *, steps_done: int = 0
    ) -> str:
        """A queued execution; ``steps_done`` > 0 for one that resumes another there."""
        execution_id = new_id("exec")
        now = time.time()
        last = steps_done - 1 if steps_done > 0 else None
        with self._tx() as c:
            c.execute(
                "INSERT INTO executions (id, plan_id, status, modules, steps_total, "
                "steps_done, last_confirmed_step, created_at, updated_at) "
                "VALUES (?, ?, 'queued', ?, ?, ?, ?, ?, ?)",
                (execution_id, plan_id, _dumps(modules), steps_total, steps_done, last, now, now),
            )
            self._event(c, f"execution:{execution_id}", "status", {"status": "queued"})
        return execution_id

    def get_execution(self, execution_id: str) -> dict[str, Any] | None:
        row = (
            self._conn()
            .execute("SELECT * FROM executions WHERE id = ?", (execution_id,))
            .fetchone()
        )
        if row is None:
            return None
        out = dict(row)
        out["modules"] = _loads(out["modules"])
        out["error"] = _loads(out["error"])
        out["abort_requested"] = bool(out["abort_requested"])
        out["journal"] = self.journal(execution_id)
        return out

    def journal(self, execution_id: str) -> list[dict[str, Any]]:
        rows = self._conn().execute(
            "SELECT entry FROM journal WHERE execution_id = ? ORDER BY seq", (execution_id,)
        )
        return [json.loads(r[0]) for r in rows]

    def set_execution_status(
        self, execution_id: str, status: str, *, error: dict[str, Any] | None = None
    ) -> bool:
        """Move an active execution to ``status``; False when it had already finished."""
        now = time.time()
        terminal = status in EXECUTION_TERMINAL
        with self._tx() as c:
            cur = c.execute(
                "UPDATE executions SET status = ?, error = COALESCE(?, error), updated_at = ?, "
                "started_at = CASE WHEN ? = 'running' THEN ? ELSE started_at END, "
                "finished_at = CASE WHEN ? THEN ? ELSE finished_at END "
                "WHERE id = ? AND status IN ('queued', 'running')",
                (
                    status,
                    None if error is None else _dumps(error),
                    now,
                    status,
                    now,
                    terminal,
                    now,
                    execution_id,
                ),
            )
            if cur.rowcount != 1:
                return False
            data: dict[str, Any] = {"status": status}
            if error is not None:
                data["error"] = error
            self._event(c, f"execution:{execution_id}", "status", data)
        return True

    def journal_append(self, execution_id: str, entry: dict[str, Any]) -> int:
        """Journal one entry the devices confirmed; returns the execution's steps done.

        An entry with ``"event": "step_succeeded"`` completes step ``entry["step"]``:
        ``steps_done`` and ``last_confirmed_step`` move with it in the same transaction.
        """
        with self._tx() as c:
            seq = c.execute(
                "SELECT COUNT(*) FROM journal WHERE execution_id = ?", (execution_id,)
            ).fetchone()[0]
            c.execute(
                "INSERT INTO journal VALUES (?, ?, ?, ?)",
                (execution_id, seq, _dumps(entry), time.time()),
            )
            if entry.get("event") == "step_succeeded" and isinstance(entry.get("step"), int):
                c.execute(
                    "UPDATE executions SET steps_done = ?, last_confirmed_step = ?, "
                    "updated_at = ? WHERE id = ?",
                    (entry["step"] + 1, entry["step"], time.time(), execution_id),
                )
            self._event(c, f"execution:{execution_id}", "journal", entry)
            row = c.execute(
                "SELECT steps_done FROM executions WHERE id = ?", (execution_id,)
            ).fetchone()
        return int(row[0])

    def request_abort(self, execution_id: str) -> None:
        with self._tx() as c:
            c.execute(
                "UPDATE executions SET abort_requested = 1, updated_at = ? WHERE id = ?",
                (time.time(), execution_id),
            )

    def active_executions(self) -> list[dict[str, Any]]:
        rows = self._conn().execute(
            "SELECT id FROM executions WHERE status IN ('queued', 'running')"
        )
        return [e for r in list(rows) if (e := self.get_execution(r[0])) is not None]

    def last_execution_id(self) -> str | None:
        row = (
            self._conn()
            .execute("SELECT id FROM executions ORDER BY created_at DESC, rowid DESC LIMIT 1")
            .fetchone()
        )
        return None if row is None else str(row[0])

    # --------------------------------------------------------------- robot
    def robot_value(self, name: str) -> Any:
        row = self._conn().execute("SELECT value FROM robot WHERE name = ?", (name,)).fetchone()
        return None if row is None else json.loads(row[0])

    def set_robot_value(self, name: str, value: Any) -> None:
        with self._tx() as c:
            c.execute(
                "INSERT INTO robot VALUES (?, ?, ?) ON CONFLICT (name) DO UPDATE "
                "SET value = excluded.value, updated_at = excluded.updated_at",
                (name, _dumps(value), time.time()),
            )

    # --------------------------------------------------------- idempotency
    def idempotency_begin(self, key: str, fingerprint: str) -> IdempotencyRecord | None:
        """Claim ``key`` for a new request (``None``), or return the existing record."""
        with self._tx() as c:
            row = c.execute("SELECT * FROM idempotency WHERE key = ?", (key,)).fetchone()
            if row is None:
                c.execute(
                    "INSERT INTO idempotency (key, fingerprint, state, created_at) "
                    "VALUES (?, ?, 'pending', ?)",
                    (key, fingerprint, time.time()),
                )
                return None
        return IdempotencyRecord(
            fingerprint=row["fingerprint"],
            state=row["state"],
            status=row["status"],
            headers=_loads(row["headers"]) or {},
            body=bytes(row["body"] or b""),
        )

    def idempotency_finish(
        self, key: str, status: int, headers: dict[str, str], body: bytes
    ) -> None:
        with self._tx() as c:
            c.execute(
                "UPDATE idempotency SET state = 'done', status = ?, headers = ?, body = ? "
                "WHERE key = ?",
                (status, _dumps(headers), body, key),
            )

    def idempotency_release(self, key: str) -> None:
        """Forget a pending claim (its request failed before any effect)."""
        with self._tx() as c:
            c.execute("DELETE FROM idempotency WHERE key = ? AND state = 'pending'", (key,))

    def idempotency_clear_pending(self, *, older_than_s: float = 0.0) -> int:
        """Drop claims whose requests never answered (at start-up: the process died)."""
        with self._tx() as c:
            cur = c.execute(
                "DELETE FROM idempotency WHERE state = 'pending' AND created_at <= ?",
                (time.time() - older_than_s,),
            )
            return int(cur.rowcount)


def _restart_error(reason: str, attempts: int) -> dict[str, Any]:
    return {
        "type": "https://modur.dev/problems/interrupted",
        "title": "Interrupted",
        "status": 500,
        "detail": reason,
        "code": "interrupted",
        "attempts": attempts,
    }
