"""The generic search on toy graphs: optimality, budgets, determinism, lazy edges."""

from __future__ import annotations

import itertools

import networkx as nx
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.budget import Budget, RunStats
from planner.search import Candidate, search
from topology.errors import NoPlanFound, PlanningCancelled, PlanningTimeout

Cell = tuple[int, int]


def _grid(width: int, height: int, walls: set[Cell]) -> nx.Graph:
    g = nx.grid_2d_graph(width, height)
    g.remove_nodes_from(walls)
    return g


def _manhattan(a: Cell, b: Cell) -> float:
    return float(abs(a[0] - b[0]) + abs(a[1] - b[1]))


def _grid_search(g: nx.Graph, start: Cell, goal: Cell, **kw: object) -> list[Cell]:
    result = search(
        start,
        expand=lambda n: [
            Candidate(action=m, cost=1.0, heuristic=_manhattan(m, goal)) for m in sorted(g[n])
        ],
        realize=lambda n, m: m,
        is_goal=lambda n: n == goal,
        **kw,  # type: ignore[arg-type]
    )
    assert result.nodes[0] == start and result.nodes[-1] == goal
    assert result.actions == result.nodes[1:]
    for a, b in itertools.pairwise(result.nodes):
        assert g.has_edge(a, b)
    return result.nodes


WALLS = {(3, y) for y in range(0, 7)} | {(6, y) for y in range(2, 9)}


@pytest.mark.parametrize("strategy", ["astar", "bfs"])
def test_shortest_path_around_walls(strategy: str) -> None:
    g = _grid(10, 9, WALLS)
    path = _grid_search(g, (0, 0), (9, 0), strategy=strategy)
    assert len(path) - 1 == nx.shortest_path_length(g, (0, 0), (9, 0))


def test_astar_is_optimal_on_weighted_edges() -> None:
    # a cheap detour beats the direct expensive edge; h = 0 is admissible
    edges = {("s", "g"): 10.0, ("s", "a"): 1.0, ("a", "b"): 1.0, ("b", "g"): 1.0}
    adj: dict[str, list[tuple[str, float]]] = {}
    for (u, v), w in edges.items():
        adj.setdefault(u, []).append((v, w))
    result = search(
        "s",
        expand=lambda n: [Candidate(action=v, cost=w) for v, w in adj.get(n, [])],
        realize=lambda n, v: v,
        is_goal=lambda n: n == "g",
    )
    assert result.nodes == ["s", "a", "b", "g"] and result.cost == 3.0


def test_bfs_takes_fewest_actions_not_cheapest() -> None:
    adj = {"s": [("g", 10.0), ("a", 1.0)], "a": [("g", 1.0)]}
    result = search(
        "s",
        expand=lambda n: [Candidate(action=v, cost=w) for v, w in adj.get(n, [])],
        realize=lambda n, v: v,
        is_goal=lambda n: n == "g",
        strategy="bfs",
    )
    assert result.nodes == ["s", "g"]


def test_start_that_is_a_goal_needs_no_action() -> None:
    result = search(5, expand=lambda n: [], realize=lambda n, a: a, is_goal=lambda n: n == 5)
    assert result.nodes == [5] and result.actions == []


def test_infeasible_candidates_are_skipped_lazily() -> None:
    # realize rejects the direct edge; it must only be tried when popped
    tried: list[tuple[str, str]] = []
    adj = {"s": ["g", "a"], "a": ["g"]}

    def realize(n: str, v: str) -> str | None:
        tried.append((n, v))
        return None if (n, v) == ("s", "g") else v

    stats = RunStats()
    result = search(
        "s",
        expand=lambda n: [Candidate(action=v, hint=i) for i, v in enumerate(adj.get(n, []))],
        realize=realize,
        is_goal=lambda n: n == "g",
        stats=stats,
    )
    assert result.nodes == ["s", "a", "g"]
    assert tried[0] == ("s", "g") and stats.nodes_rejected == 1


def test_keys_merge_renamed_twins() -> None:
    # nodes are tuples of labels; the key keeps only the length (like forgetting names),
    # so of the 3 + 9 + 27 nodes below the start only one per length is expanded
    def expand(n: tuple[int, ...]) -> list[Candidate[tuple[int, ...]]]:
        return [Candidate(action=(*n, k)) for k in range(3)] if len(n) < 3 else []

    stats = RunStats()
    with pytest.raises(NoPlanFound):
        search(
            (),
            expand=expand,
            realize=lambda n, a: a,
            is_goal=lambda n: False,
            key=len,
            stats=stats,
        )
    assert stats.nodes_expanded == 4


def test_expansion_limit_raises_no_plan_with_stats() -> None:
    g = _grid(30, 30, set())
    with pytest.raises(NoPlanFound, match="expansion limit of 5") as info:
        _grid_search(g, (0, 0), (29, 29), max_expansions=5, strategy="bfs")
    assert info.value.stats.nodes_expanded == 5  # type: ignore[attr-defined]


def test_empty_queue_raises_no_plan() -> None:
    g = _grid(5, 5, {(2, y) for y in range(5)})
    with pytest.raises(NoPlanFound, match="none is a goal"):
        _grid_search(g, (0, 0), (4, 4))


class _FakeClock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        self.t += 0.01
        return self.t


def test_deadline_raises_timeout() -> None:
    g = _grid(60, 60, set())
    budget = Budget(max_time_s=0.5, clock=_FakeClock())
    with pytest.raises(PlanningTimeout, match=r"0\.5 s"):
        _grid_search(g, (0, 0), (59, 59), budget=budget, strategy="bfs")


def test_should_stop_cancels_between_expansions() -> None:
    calls = itertools.count()
    g = _grid(60, 60, set())
    budget = Budget(should_stop=lambda: next(calls) >= 20)
    with pytest.raises(PlanningCancelled):
        _grid_search(g, (0, 0), (59, 59), budget=budget, strategy="bfs")


def test_progress_reports_every_expansion() -> None:
    seen: list[dict[str, object]] = []
    g = _grid(6, 6, set())
    _grid_search(g, (0, 0), (5, 5), progress=seen.append)
    assert seen and [d["nodes_expanded"] for d in seen] == list(range(1, len(seen) + 1))


@given(st.integers(0, 2**31 - 1))
def test_same_seed_same_path(seed: int) -> None:
    g = _grid(7, 7, set())  # many shortest paths: only the tie-breaker picks one
    first = _grid_search(g, (0, 0), (6, 6), seed=seed)
    assert _grid_search(g, (0, 0), (6, 6), seed=seed) == first
    assert len(first) == 13


def test_seeds_choose_among_equal_paths() -> None:
    g = _grid(7, 7, set())
    paths = {tuple(_grid_search(g, (0, 0), (6, 6), seed=s)) for s in range(12)}
    assert len(paths) > 1


def test_unknown_strategy_is_rejected() -> None:
    with pytest.raises(ValueError, match="strategy"):
        search(0, expand=lambda n: [], realize=lambda n, a: a, is_goal=bool, strategy="dfs")  # type: ignore[arg-type]


Toy = tuple[str, int]  # (place, attempt that built it); the key is the place
TOY = {"a": ["b", "c"], "b": ["d"], "c": ["d"], "d": []}  # a-c costs more than a-b


def _toy_search(fails: set[Toy], retry: object = None) -> tuple[list[Toy], list[tuple[Toy, Toy]]]:
    confirmed: list[tuple[Toy, Toy]] = []

    def confirm(parent: Toy, child: Toy) -> Toy | None:
        confirmed.append((parent, child))
        return None if child in fails else child

    result = search(
        ("a", 0),
        expand=lambda n: [
            Candidate(action=(m, 0), cost=1.0 if m != "c" else 1.5) for m in TOY[n[0]]
        ],
        realize=lambda n, m: m,
        is_goal=lambda n: n[0] == "d",
        key=lambda n: n[0],
        confirm=confirm,
        retry=retry,  # type: ignore[arg-type]
    )
    return result.nodes, confirmed


def test_edges_are_confirmed_only_on_the_path_to_the_goal_in_order() -> None:
    nodes, confirmed = _toy_search(set())
    assert nodes == [("a", 0), ("b", 0), ("d", 0)]
    assert confirmed == [(("a", 0), ("b", 0)), (("b", 0), ("d", 0))]


def test_a_failed_edge_is_dropped_and_the_search_goes_round_it() -> None:
    nodes, _ = _toy_search({("b", 0)})
    assert nodes == [("a", 0), ("c", 0), ("d", 0)]


def test_a_failed_edge_is_retried_with_the_action_retry_offers_first() -> None:
    def again(action: Toy) -> Toy | None:
        return (action[0], action[1] + 1) if action[1] < 2 else None

    nodes, confirmed = _toy_search({("b", 0), ("b", 1)}, retry=again)
    assert nodes == [("a", 0), ("b", 2), ("d", 0)]  # the third try of a -> b held
    assert [c for _, c in confirmed if c[0] == "b"] == [("b", 0), ("b", 1), ("b", 2)]
    # when every retry fails the search goes round
    nodes, _ = _toy_search({("b", 0), ("b", 1), ("b", 2)}, retry=again)
    assert nodes == [("a", 0), ("c", 0), ("d", 0)]
