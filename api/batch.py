"""Planning many problems at once: ``modur batch``, on local processes or a Dask cluster.

A *problem* is a start and a goal configuration document with a name. :func:`load_problems`
reads them from a folder of sub-folders (each with ``start.json`` and ``goal.json``) or from
a problem list (``bench/problems/problems.json``'s format). :func:`solve` is one job: plan,
then replay the plan in the kinematic simulator; it runs wherever a worker is, takes and
returns plain data (so it pickles to a Dask worker) and never raises for a planning outcome.
:func:`run_batch` sends every job to a local process pool or to a Dask scheduler and hands
each result back as it arrives.
"""

from __future__ import annotations

import json
import os
import socket
import time
from collections.abc import Callable, Iterator, Sequence
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path
from typing import Any

from topology.errors import InputError, ModurError

__all__ = ["Job", "Problem", "load_problems", "run_batch", "solve"]

Result = dict[str, Any]


@dataclass(frozen=True)
class Problem:
    """A named planning problem: configuration documents as JSON data."""

    name: str
    start: dict[str, Any]
    goal: dict[str, Any]


@dataclass(frozen=True)
class Job:
    """One planning call of a batch: a problem and the seed to plan it with."""

    problem: Problem
    seed: int

    @property
    def name(self) -> str:
        return self.problem.name if self.seed < 0 else f"{self.problem.name}@seed{self.seed}"


def _read_json(path: Path, where: str) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise InputError(f"{where}: cannot read {path} ({exc.strerror or exc})") from exc
    except ValueError as exc:
        raise InputError(f"{where}: {path} is not JSON ({exc})") from exc
    if not isinstance(data, dict):
        raise InputError(f"{where}: {path} holds {type(data).__name__}, not a configuration")
    return data


def _listed_path(value: Any, list_file: Path, where: str) -> Path:
    if not isinstance(value, str) or not value:
        raise InputError(f"{where}: expected a file name, got {value!r}")
    path = Path(value)
    if path.is_absolute():
        return path
    # a list names its files relative to itself, or (bench/problems/problems.json) to
    # the checkout it belongs to, which is the working directory of a benchmark run
    for base in (list_file.parent, Path.cwd()):
        if (base / path).is_file():
            return base / path
    raise InputError(f"{where}: {value} is neither beside {list_file} nor in {Path.cwd()}")


def load_problems(source: str | Path) -> list[Problem]:
    """The problems of a folder of sub-folders or of a problem list file.

    A folder: every sub-folder holding ``start.json`` and ``goal.json`` is a problem named
    after it (in name order; sub-folders without both files are skipped). A file: a JSON
    list of ``{"name", "start", "goal", ...}`` with the two paths relative to the file or
    to the working directory.

    Raises:
        InputError: nothing readable there, a file that is not JSON, a list entry without
            its fields (named by its index), or two problems of the same name.
    """
    root = Path(source)
    problems: list[Problem] = []
    if root.is_dir():
        for sub in sorted(p for p in root.iterdir() if p.is_dir()):
            if (sub / "start.json").is_file() and (sub / "goal.json").is_file():
                where = f"{root}/{sub.name}"
                problems.append(
                    Problem(
                        sub.name,
                        _read_json(sub / "start.json", where),
                        _read_json(sub / "goal.json", where),
                    )
                )
        if not problems:
            raise InputError(f"{root}: no sub-folder holds both start.json and goal.json")
    elif root.is_file():
        try:
            entries = json.loads(root.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise InputError(f"{root}: not a readable JSON problem list ({exc})") from exc
        if not isinstance(entries, list) or not entries:
            raise InputError(f"{root}: expected a non-empty JSON list of problems")
        for i, entry in enumerate(entries):
            where = f"{root}: [{i}]"
            if not isinstance(entry, dict) or not isinstance(entry.get("name"), str):
                raise InputError(f"{where}: expected an object with a string 'name'")
            where = f"{root}: [{i}] ({entry['name']})"
            start = _listed_path(entry.get("start"), root, f"{where}.start")
            goal = _listed_path(entry.get("goal"), root, f"{where}.goal")
            problems.append(
                Problem(entry["name"], _read_json(start, where), _read_json(goal, where))
            )
    else:
        raise InputError(f"{root}: no such folder or problem list")
    seen: set[str] = set()
    for p in problems:
        if p.name in seen:
            raise InputError(f"{root}: two problems are named {p.name!r}")
        seen.add(p.name)
    return problems


def _where() -> str:
    try:
        from distributed import get_worker

        return str(get_worker().address)
    except (ImportError, ValueError):
        return f"{socket.gethostname()}:{os.getpid()}"


def solve(name: str, start: dict[str, Any], goal: dict[str, Any], options: Any) -> Result:
    """Plan one problem and replay its plan; runs in a worker.

    ``options`` is a :class:`planner.PlanOptions`. Returns ``{"name", "status", "time_s",
    "steps", "motion_s", "replay", "worker", "error", "plan"}``: ``status`` is
    ``"solved"``, ``"invalid"`` (the start or the goal is not a valid configuration),
    ``"unsolved"`` (no plan within the limits) or ``"error"``; ``replay`` is ``"valid"``,
    ``"violated"`` or ``None`` when there is no plan.
    """
    from kinematics.replay import replay
    from planner import plan_to_goal
    from topology.convert import configuration_from_document
    from topology.document import document_from_data
    from topology.errors import ConfigurationError, InvalidProblem, NoPlanFound, PlanningTimeout

    def configuration(data: dict[str, Any]) -> Any:
        return configuration_from_document(document_from_data(data))

    out: Result = {"name": name, "worker": _where(), "plan": None, "replay": None}
    out.update(steps=None, motion_s=None, error=None)
    t0 = time.monotonic()
    try:
        # a topology-only goal is realised first (planner.goals)
        document = plan_to_goal(configuration(start), document_from_data(goal), options)
    except (InvalidProblem, InputError, ConfigurationError) as exc:
        return {**out, "status": "invalid", "time_s": time.monotonic() - t0, "error": str(exc)}
    except (NoPlanFound, PlanningTimeout) as exc:
        return {**out, "status": "unsolved", "time_s": time.monotonic() - t0, "error": str(exc)}
    except ModurError as exc:
        return {**out, "status": "error", "time_s": time.monotonic() - t0, "error": str(exc)}
    elapsed = time.monotonic() - t0
    report = replay(document)
    steps = document.steps
    return {
        **out,
        "status": "solved",
        "time_s": elapsed,
        "steps": len(steps),
        "motion_s": steps[-1].waypoints[-1].t_s if steps else 0.0,
        "replay": "valid" if report.ok else "violated",
        "plan": document.model_dump(mode="json"),
    }


def _lost(job: Job, detail: str) -> Result:
    return {
        "name": job.name,
        "status": "error",
        "time_s": None,
        "steps": None,
        "motion_s": None,
        "replay": None,
        "worker": None,
        "error": detail,
        "plan": None,
    }


def _options_for(options: Any, seed: int) -> Any:
    from dataclasses import replace

    return options if seed < 0 else replace(options, seed=seed)


def _local(jobs: Sequence[Job], options: Any, workers: int) -> Iterator[Result]:
    # spawned processes: the planner's compiled kernels and OMPL load fresh in each
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        pending: dict[Future[Result], Job] = {
            pool.submit(
                solve, j.name, j.problem.start, j.problem.goal, _options_for(options, j.seed)
            ): j
            for j in jobs
        }
        while pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                job = pending.pop(future)
                try:
                    yield future.result()
                except Exception as exc:  # a worker process died: say so, go on
                    yield _lost(job, f"the worker process failed: {type(exc).__name__}: {exc}")


def _dask(jobs: Sequence[Job], options: Any, address: str) -> Iterator[Result]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - a dependency of the project
        raise InputError(
            "--dask needs the 'distributed' package (pip install distributed)"
        ) from exc
    try:
        client = Client(address, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--dask {address}: cannot reach the scheduler ({exc})") from exc
    try:
        futures = {
            client.submit(
                solve,
                j.name,
                j.problem.start,
                j.problem.goal,
                _options_for(options, j.seed),
                key=f"modur-plan-{j.name}-{time.time_ns()}",
                pure=False,
            ): j
            for j in jobs
        }
        for future in as_completed(futures):
            job = futures[future]
            try:
                yield future.result()
            except Exception as exc:  # KilledWorker: every worker that ran it died
                yield _lost(job, f"on the cluster: {type(exc).__name__}: {exc}")
    finally:
        client.close()


def run_batch(
    jobs: Sequence[Job],
    options: Any,
    *,
    dask_address: str | None = None,
    workers: int | None = None,
    on_result: Callable[[Result], None] | None = None,
) -> list[Result]:
    """Run every job, locally (``workers`` processes, default one per core) or on the
    Dask scheduler at ``dask_address``; ``on_result`` sees each result as it arrives.

    Returns the results in the order of ``jobs``. A job whose worker dies is retried by
    the scheduler on another worker (Dask) or reported with ``status`` ``"error"``.

    Raises:
        InputError: the scheduler cannot be reached, or ``workers`` is below 1.
    """
    if workers is not None and workers < 1:
        raise InputError(f"--workers must be at least 1, got {workers}")
    stream = (
        _dask(jobs, options, dask_address)
        if dask_address
        else _local(jobs, options, workers or os.cpu_count() or 1)
    )
    by_name: dict[str, Result] = {}
    for result in stream:
        by_name[result["name"]] = result
        if on_result is not None:
            on_result(result)
    return [by_name[j.name] for j in jobs]
