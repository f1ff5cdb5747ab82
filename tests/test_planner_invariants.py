"""What no move can change is checked before the search, and named in the error."""

from __future__ import annotations

import itertools
import subprocess
import sys
from pathlib import Path

import pytest

from planner import PlanOptions, plan
from planner.invariants import docked_groups, impossibility
from tests.planner_problems import CHAIN_POSE, L, _slg, chain
from topology import Configuration, Connection, Dock, Port, Topology
from topology.convert import configuration_to_document
from topology.document import dump_document
from topology.errors import InvalidProblem, NoPlanFound


def two_groups(n_a: int, n_b: int, apart_mm: float) -> Configuration:
    """Chains of ``n_a`` and ``n_b`` modules on two docks ``apart_mm`` apart."""
    docks = (Dock.create("left", (0.0, 0.0, 0.0)), Dock.create("right", (apart_mm, 0.0, 0.0)))
    ids: list[str] = []
    conns: list[Connection] = []
    for dock, n, name in (("left", n_a, "a"), ("right", n_b, "b")):
        mods = [f"{name}{k + 1}" for k in range(n)]
        conns.append(Connection(Port(dock), Port(mods[0], "D")))
        conns += [Connection(Port(p, "C"), Port(c, "D")) for p, c in itertools.pairwise(mods)]
        ids += mods
    topo = Topology(tuple(ids), docks, tuple(conns))
    return Configuration(topo, _slg(*([CHAIN_POSE] * len(ids))))


def test_groups_too_far_apart_never_exchange_a_module() -> None:
    # 3 + 3 modules: dock modules 1000 mm apart, a chain of 6 reaches 2 L * 5 = 983 mm
    start, goal = two_groups(3, 3, 1000.0), two_groups(2, 4, 1000.0)
    with pytest.raises(NoPlanFound, match="invariant 'reach between groups'") as info:
        plan(start, goal, PlanOptions(time_limit_s=600.0))
    assert "left: 3 -> 2" in str(info.value) and "right: 3 -> 4" in str(info.value)


def test_groups_within_reach_are_left_to_the_search() -> None:
    near = 8 * L  # within 2 L * 5 of each other
    assert (
        impossibility(two_groups(3, 3, near).topology, two_groups(2, 4, near).topology, exact=False)
        is None
    )


def test_groups_are_found_with_their_docks_and_modules() -> None:
    groups = docked_groups(two_groups(2, 3, 1000.0).topology)
    assert [(g.docks, g.modules, g.roots) for g in groups] == [
        (("left",), ("a1", "a2"), ("a1",)),
        (("right",), ("b1", "b2", "b3"), ("b1",)),
    ]


def test_docks_joined_in_the_goal_only_are_named() -> None:
    start = two_groups(3, 3, 1000.0).topology
    joined = start.disconnect(Port("right")).connect(Port("a3", "B"), Port("b1", "A"))
    reason = impossibility(start, joined, exact=False)
    assert reason is not None and "invariant 'modules on docks'" in reason
    # the same modules on the docks and as many connections, but a2 holds b3: one group
    both = start.disconnect(Port("a2", "C")).connect(Port("a2", "A"), Port("b3", "A"))
    reason = impossibility(start, both, exact=False)
    assert reason is not None and "invariant 'docked groups'" in reason


def test_two_modules_allow_no_transition() -> None:
    start = chain(2).topology
    goal = Topology(
        start.module_ids,
        start.docks,
        (start.connections[0], Connection(Port("m1", "B"), Port("m2", "D"))),
    )
    reason = impossibility(start, goal, exact=False)
    assert reason is not None and "invariant 'frozen groups'" in reason


def test_module_count_and_docks_are_named() -> None:
    with pytest.raises(InvalidProblem, match="invariant 'module count'"):
        plan(chain(3), chain(4))


def test_modur_plan_names_the_invariant(tmp_path: Path) -> None:
    for name, cfg in (("s.json", two_groups(3, 3, 1000.0)), ("g.json", two_groups(2, 4, 1000.0))):
        (tmp_path / name).write_text(dump_document(configuration_to_document(cfg)))
    root = Path(__file__).resolve().parent.parent
    out = subprocess.run(
        [sys.executable, "-m", "api.cli.main", "plan", "s.json", "g.json", "-o", "p.json"],
        capture_output=True,
        text=True,
        timeout=180,
        cwd=tmp_path,
        env={"PYTHONPATH": str(root), "PATH": "/usr/bin:/bin"},
    )
    assert out.returncode == 1
    assert "invariant 'reach between groups'" in out.stdout + out.stderr
    assert not (tmp_path / "p.json").exists()
