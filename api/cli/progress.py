"""Live progress of long commands: one status line on stderr, only on a terminal.

stdout stays what the command prints (a table, or ``--json``), and a pipe or a file
sees no progress at all: :class:`StatusLine` does nothing unless stderr is a TTY. The
line shows the elapsed time (refreshed by itself) and whatever the command last said.
"""

from __future__ import annotations

import sys
import threading
import time
from typing import IO, TYPE_CHECKING, Any

if TYPE_CHECKING:
    from hw_bridge.execute import JournalEntry
    from topology.plan import PlanStep

__all__ = ["ExecuteStatus", "StatusLine", "plan_status"]


class StatusLine:
    """``with StatusLine("planning") as status: status.update("12 expanded")``."""

    def __init__(self, label: str, *, stream: IO[str] | None = None) -> None:
        self.label = label
        self._stream = stream if stream is not None else sys.stderr
        self.enabled = bool(getattr(self._stream, "isatty", lambda: False)())
        self._text = ""
        self._lock = threading.Lock()
        self._live: Any = None
        self._t0 = time.monotonic()

    def __enter__(self) -> StatusLine:
        if self.enabled:
            from rich.console import Console
            from rich.live import Live

            console = Console(file=self._stream, stderr=self._stream is sys.stderr)
            self._t0 = time.monotonic()
            self._live = Live(self, console=console, transient=True, refresh_per_second=5)
            self._live.start()
        return self

    def update(self, text: str) -> None:
        """What the work is doing now (shown after the label and the elapsed time)."""
        with self._lock:
            self._text = text

    def __rich__(self) -> Any:
        from rich.text import Text

        with self._lock:
            text = self._text
        elapsed = time.monotonic() - self._t0
        line = Text(f"{self.label} ", style="bold")
        line.append(f"{elapsed:6.1f} s", style="cyan")
        if text:
            line.append("  " + text)
        return line

    def __exit__(self, *exc: object) -> None:
        if self._live is not None:
            self._live.stop()
            self._live = None


def plan_status(report: dict[str, Any]) -> str:
    """The planner's progress report in words: nodes expanded and generated, the open
    list, the best remaining estimate and the motion being planned when it says them;
    first, when the report is of the plan from the goal back, that it is."""
    parts = ["from the goal back"] if report.get("direction") == "back" else []
    parts += [
        f"{report.get('nodes_expanded', 0)} expanded",
        f"{report.get('nodes_generated', 0)} generated",
    ]
    if "open" in report:
        parts.append(f"{report['open']} open")
    best = report.get("best_h")
    if best is not None:
        parts.append(f"best remaining estimate {best:g}")
    motion = report.get("motion")
    if motion:
        parts.append(f"planning {motion}")
    return ", ".join(parts)


class ExecuteStatus:
    """The status of ``modur execute`` from the executor's journal and control ticks:
    step k of n, its kind, the modules moving, the waypoint, and the worst error so far
    between a module's measured SLG angles at the end of a motion and the plan's."""

    def __init__(self, status: StatusLine, steps: list[PlanStep]) -> None:
        self._status, self._steps = status, steps
        self._step: int | None = None
        self._head = "checking the start state"
        self._worst: tuple[float, str] | None = None
        self._waypoint = ""
        status.update(self._head)

    def event(self, entry: JournalEntry) -> None:
        if entry.event == "step_started" and entry.step is not None:
            self._step = entry.step
            modules = ", ".join(entry.detail.get("modules", []))
            kind = entry.detail.get("kind", self._steps[entry.step].kind)
            self._head = f"step {entry.step + 1} of {len(self._steps)}: {kind}, moving {modules}"
            self._waypoint = ""
        elif entry.event == "motion_done" and entry.step is not None:
            self._motion_error(entry.step, entry.detail.get("slg_deg", {}))
        elif entry.event in ("connected", "released"):
            self._waypoint = entry.event
        elif entry.event == "finished":
            self._head = f"{entry.detail.get('status', 'finished')}"
        self._show()

    def tick(self, step: int, waypoint: int, of: int) -> None:
        self._waypoint = f"waypoint {min(waypoint + 1, of)} of {of}"
        self._show()

    def _motion_error(self, step: int, measured: dict[str, list[float | None]]) -> None:
        for mid, angles in measured.items():
            planned = [w.slg_deg[mid] for w in self._steps[step].waypoints if mid in w.slg_deg]
            if not planned:
                continue
            errors = [
                abs(a - b) for a, b in zip(angles, planned[-1], strict=False) if a is not None
            ]
            if errors and (self._worst is None or max(errors) > self._worst[0]):
                self._worst = (max(errors), mid)

    def _show(self) -> None:
        parts = [self._head]
        if self._waypoint:
            parts.append(self._waypoint)
        if self._worst is not None:
            parts.append(
                f"worst error at a motion's end {self._worst[0]:.2f} deg ({self._worst[1]})"
            )
        self._status.update(", ".join(parts))
