"""Read views of the store for the hot GET routes: the answer's JSON bytes, built from
the stored JSON text without decoding and encoding the documents again."""

from __future__ import annotations

from api.service.store_base import StoreBase, dumps

__all__ = ["StoreViews", "execution_links"]


def execution_links(execution_id: str) -> dict[str, str]:
    """Where an execution's recording and report are served (404 while there is none)."""
    base = f"/executions/{execution_id}"
    return {"recording": f"{base}/recording", "report": f"{base}/report"}


class StoreViews(StoreBase):
    """``GET`` bodies straight from the tables (their shapes are the schemas' models)."""

    def configuration_json(self, config_id: str) -> bytes | None:
        """The ``GET /configurations/{id}`` body; ``None``: no such configuration."""
        row = (
            self._conn()
            .execute("SELECT id, key, body FROM configurations WHERE id = ?", (config_id,))
            .fetchone()
        )
        if row is None:
            return None
        head = dumps({"id": row["id"], "key": row["key"]})[:-1]
        return f'{head},"configuration":{row["body"]}}}'.encode()

    def execution_json(self, execution_id: str) -> tuple[str, bytes] | None:
        """(status, the ``GET /executions/{id}`` body); ``None``: no such execution."""
        row = (
            self._conn()
            .execute(
                "SELECT id, plan_id, status, modules, steps_total, steps_done, "
                "last_confirmed_step, error, abort_requested, created_at, updated_at "
                "FROM executions WHERE id = ?",
                (execution_id,),
            )
            .fetchone()
        )
        if row is None:
            return None
        entries = self._conn().execute(
            "SELECT entry FROM journal WHERE execution_id = ? ORDER BY seq", (execution_id,)
        )
        journal = ",".join(r[0] for r in entries)
        head = dumps(
            {
                "id": row["id"],
                "plan_id": row["plan_id"],
                "status": row["status"],
                "steps_total": row["steps_total"],
                "steps_done": row["steps_done"],
                "last_confirmed_step": row["last_confirmed_step"],
                "abort_requested": bool(row["abort_requested"]),
                "created_at": row["created_at"],
                "updated_at": row["updated_at"],
                "links": execution_links(row["id"]),
            }
        )[:-1]
        body = (
            f'{head},"modules":{row["modules"]},"journal":[{journal}],'
            f'"error":{row["error"] or "null"}}}'
        )
        return str(row["status"]), body.encode()

    def count_queued(self) -> int:
        """Plans waiting for a planning worker."""
        row = self._conn().execute("SELECT count(*) FROM plans WHERE status = 'queued'")
        return int(row.fetchone()[0])

    def recent(self, table: str, limit: int) -> list[dict[str, object]]:
        """The newest rows of ``plans`` or ``executions`` first, as the operator page
        lists them: ids, status, times (and the plan of an execution, the steps), or
        ``configurations`` (id, canonical key, time)."""
        cols = {
            "configurations": "id, key, created_at",
            "plans": "id, status, created_at, updated_at",
            "executions": "id, plan_id, status, steps_total, steps_done, created_at, updated_at",
        }[table]
        rows = self._conn().execute(
            f"SELECT {cols} FROM {table} ORDER BY created_at DESC, id DESC LIMIT ?", (limit,)
        )
        return [dict(r) for r in rows]
