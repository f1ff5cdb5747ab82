"""Best-first search over any graph given as callables: A* and breadth-first.

The search knows nothing of robots. A problem is four callables:

* ``expand(node)`` yields :class:`Candidate` edges: an action, its cost, the
  heuristic of the node it leads to and a tie-break hint, all known *before* the
  (possibly expensive) child is built;
* ``realize(node, action)`` builds the child, or returns None when the action turns
  out infeasible. It runs only when the candidate is popped (deferred evaluation,
  as in lazy PRM): candidates that never reach the front of the queue cost nothing;
* ``is_goal(node)``, tested when a node is popped;
* ``key(node)``: equal keys are one node (for configurations: the canonical key,
  so renamed twins are one node);
* optionally ``confirm(parent, child)``: the expensive rest of an edge (for
  transitions: the OMPL motion), run only for the edges of a path that reaches a goal,
  in order. When an edge fails, that child and everything found below it are
  dropped (their keys reopened) and the search goes on;
* optionally ``retry(action)``: for an edge that ``confirm`` failed, another action
  for the same edge (for transitions: another alignment) or None. It is queued with
  the failed edge's priority, so a near-miss is tried again before the search
  wanders off.

Priorities: A* pops the smallest ``g + weight * h``, then an edge that lowers ``h``
before one that does not (progress before detours), then the smallest ``h``, then the
smallest hint; breadth-first pops the fewest actions, then the hint. The last
tie-breaker is a number drawn from ``numpy.random.default_rng(seed)`` and then an
insertion counter, so the same seed gives the same pops and the same result.

>>> graph = {"a": ["b", "c"], "b": ["d"], "c": ["d"], "d": []}
>>> result = search(
...     "a",
...     expand=lambda n: [Candidate(action=m) for m in graph[n]],
...     realize=lambda n, m: m,
...     is_goal=lambda n: n == "d",
... )
>>> result.nodes[0], result.nodes[-1], len(result.actions)
('a', 'd', 2)
"""

from __future__ import annotations

import heapq
import itertools
import math
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass, field
from typing import Any, Generic, Literal, TypeVar

import numpy as np

from planner.budget import Budget, RunStats
from topology.errors import NoPlanFound, PlanningTimeout

__all__ = ["Candidate", "SearchResult", "Strategy", "search"]

N = TypeVar("N")
A = TypeVar("A")
Strategy = Literal["astar", "bfs"]


@dataclass(frozen=True, slots=True)
class Candidate(Generic[A]):
    """An edge offered by ``expand``.

    Attributes:
        action: what ``realize`` gets to build the child.
        cost: the edge cost (> 0 for A*; ignored by breadth-first).
        heuristic: a lower bound of the child's cost to a goal (A* only).
        hint: tie-break among equal priorities, smaller first (e.g. a distance).
        goal_hint: True when the child is expected to be a goal; tried first among
            equal priorities.
    """

    action: A
    cost: float = 1.0
    heuristic: float = 0.0
    hint: float = 0.0
    goal_hint: bool = False


@dataclass(frozen=True)
class SearchResult(Generic[N, A]):
    """The nodes from start to goal and the actions between them (one fewer)."""

    nodes: list[N]
    actions: list[A]
    cost: float
    stats: RunStats


@dataclass(order=True)
class _Entry:
    priority: tuple[float, ...]
    count: int
    parent: int = field(compare=False)
    action: Any = field(compare=False)
    g: float = field(compare=False)
    depth: int = field(compare=False)
    h: float = field(compare=False, default=0.0)


def _identity(node: Any) -> Any:
    return node


def search(
    start: N,
    *,
    expand: Callable[[N], Iterable[Candidate[A]]],
    realize: Callable[[N, A], N | None],
    is_goal: Callable[[N], bool],
    key: Callable[[N], Hashable] = _identity,
    strategy: Strategy = "astar",
    max_expansions: int | None = None,
    budget: Budget | None = None,
    seed: int = 0,
    stats: RunStats | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
    confirm: Callable[[N, N], N | None] | None = None,
    retry: Callable[[A], A | None] | None = None,
    weight: float = 1.0,
) -> SearchResult[N, A]:
    """Search from ``start`` to a node where ``is_goal`` holds.

    Args:
        start: the start node (tested for the goal first).
        expand, realize, is_goal, key: the problem (see the module docstring).
        strategy: "astar" (fewest total cost, guided by h) or "bfs" (fewest actions).
        max_expansions: stop after this many expansions (None: no limit).
        budget: the deadline and cancellation, checked between expansions.
        seed: seeds the last tie-breaker.
        stats: counters to add to (a new one if None).
        progress: called after each expansion with a small dict of counters.
        confirm: completes the edges of a goal path (see the module docstring).
        retry: another action for an edge ``confirm`` failed (module docstring).
        weight: A* pops the smallest ``g + weight * h``; above 1 it is weighted A*,
            whose path costs at most ``weight`` times the least (h admissible).

    Returns:
        The path found.

    Raises:
        NoPlanFound: the queue ran empty, or ``max_expansions`` were spent.
        PlanningTimeout, PlanningCancelled: from ``budget``.
    """
    if strategy not in ("astar", "bfs"):
        raise ValueError(f"unknown search strategy {strategy!r}")
    stats = stats if stats is not None else RunStats()
    rng = np.random.default_rng(seed)
    counter = itertools.count()
    nodes: list[N] = [start]
    parents: list[tuple[int, A | None]] = [(-1, None)]
    queued: list[_Entry | None] = [None]  # the queue entry each node came from
    closed: set[Hashable] = set()
    queue: list[_Entry] = []
    keys: list[Hashable] = [key(start)]
    children: dict[int, list[int]] = {}
    dead: set[int] = set()
    confirmed: set[int] = {0}

    def confirm_path(index: int) -> int | None:
        """Confirm the edges to ``index`` from the start; the first failing child, or None."""
        path = []
        while index > 0:
            path.append(index)
            index = parents[index][0]
        for i in reversed(path):
            if i in confirmed or confirm is None:
                continue
            done = confirm(nodes[parents[i][0]], nodes[i])
            if done is None:
                return i
            nodes[i] = done
            confirmed.add(i)
        return None

    def drop(index: int) -> None:
        stack = [index]
        while stack:
            i = stack.pop()
            dead.add(i)
            closed.discard(keys[i])
            stack.extend(children.get(i, []))

    def priority(g: float, depth: int, cand: Candidate[A], parent_h: float) -> tuple[float, ...]:
        goal_first = 0.0 if cand.goal_hint else 1.0
        if strategy == "bfs":
            return (float(depth), goal_first, cand.hint, float(rng.random()))
        f = g + weight * cand.heuristic
        # among equal f, an edge that brings the estimate down (in any branch) before a
        # detour that keeps it: with weight > 1 a deep detour and a shallow step of
        # progress often tie, and detours are many
        detour = 0.0 if cand.heuristic < parent_h else 1.0
        return (f, detour, cand.heuristic, goal_first, cand.hint, float(rng.random()))

    def push_children(index: int, g: float, depth: int, parent_h: float = math.inf) -> None:
        for cand in expand(nodes[index]):
            g_child = g + cand.cost
            entry = _Entry(
                priority(g_child, depth + 1, cand, parent_h),
                next(counter),
                index,
                cand.action,
                g_child,
                depth + 1,
                cand.heuristic,
            )
            heapq.heappush(queue, entry)
            stats.nodes_generated += 1

    best_h = [math.inf]

    def exhausted(reason: str) -> NoPlanFound:
        return _exhausted(reason, stats, best_h[0])

    def run() -> SearchResult[N, A]:
        if budget is not None:
            budget.check()
        if is_goal(start):
            return SearchResult([start], [], 0.0, stats)
        closed.add(keys[0])
        push_children(0, 0.0, 0)
        stats.nodes_expanded += 1
        _report(progress, stats, queue, budget, best_h[0])
        while queue:
            if budget is not None:
                budget.check()
            if max_expansions is not None and stats.nodes_expanded >= max_expansions:
                raise exhausted(f"the expansion limit of {max_expansions} was reached")
            entry = heapq.heappop(queue)
            if entry.parent in dead:
                continue
            child = realize(nodes[entry.parent], entry.action)
            if child is None:
                stats.nodes_rejected += 1
                continue
            child_key = key(child)
            if child_key in closed:
                continue
            best_h[0] = min(best_h[0], entry.h)
            nodes.append(child)
            parents.append((entry.parent, entry.action))
            queued.append(entry)
            keys.append(child_key)
            index = len(nodes) - 1
            children.setdefault(entry.parent, []).append(index)
            if is_goal(child):
                failed = confirm_path(index)
                if failed is None:
                    return _result(nodes, parents, index, entry.g, stats)
                stats.nodes_rejected += 1
                drop(failed)
                again = None if retry is None else retry(parents[failed][1])  # type: ignore[arg-type]
                edge = queued[failed]
                if again is not None and edge is not None:
                    heapq.heappush(
                        queue,
                        _Entry(
                            edge.priority,
                            next(counter),
                            edge.parent,
                            again,
                            edge.g,
                            edge.depth,
                            edge.h,
                        ),
                    )
                continue
            closed.add(child_key)
            push_children(index, entry.g, entry.depth, entry.h)
            stats.nodes_expanded += 1
            _report(progress, stats, queue, budget, best_h[0])
        raise exhausted("every reachable node was expanded and none is a goal")

    try:
        return run()
    except PlanningTimeout as exc:
        raise PlanningTimeout(f"{exc}; {_describe(stats, best_h[0])}") from exc


def _report(
    progress: Callable[[dict[str, Any]], None] | None,
    stats: RunStats,
    queue: list[_Entry],
    budget: Budget | None,
    best_h: float,
) -> None:
    if progress is None:
        return
    progress(
        {
            "nodes_expanded": stats.nodes_expanded,
            "nodes_generated": stats.nodes_generated,
            "nodes_rejected": stats.nodes_rejected,
            "open": len(queue),
            "time_s": budget.elapsed_s() if budget is not None else 0.0,
            # the smallest estimate of the transitions left among the nodes realised
            "best_h": None if math.isinf(best_h) else best_h,
        }
    )


def _describe(stats: RunStats, best_h: float) -> str:
    """The search's figures for an error message: what it did and how near it came."""
    near = "none realised" if math.isinf(best_h) else f"{best_h:g}"
    return (
        f"{stats.nodes_expanded} nodes expanded, {stats.nodes_generated} generated, "
        f"{stats.nodes_rejected} rejected, best h reached {near}"
    )


def _exhausted(reason: str, stats: RunStats, best_h: float = math.inf) -> NoPlanFound:
    exc = NoPlanFound(f"no plan found: {reason} ({_describe(stats, best_h)})")
    exc.stats = stats  # type: ignore[attr-defined]
    return exc


def _result(
    nodes: list[N], parents: list[tuple[int, A | None]], index: int, cost: float, stats: RunStats
) -> SearchResult[N, A]:
    path: list[N] = []
    actions: list[A] = []
    while index >= 0:
        path.append(nodes[index])
        parent, action = parents[index]
        if parent >= 0:
            actions.append(action)  # type: ignore[arg-type]
        index = parent
    path.reverse()
    actions.reverse()
    return SearchResult(path, actions, cost, stats)
