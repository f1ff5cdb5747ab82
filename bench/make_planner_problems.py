"""Write the planner's benchmark problems (start and goal files) under bench/problems/.

    .venv/bin/python bench/make_planner_problems.py

Each goal is made by realising transitions from the start with the planner's own
primitives (so a plan is known to exist: the listed transitions), then written with
the released faces that still touch as released connections. The paper's experiment
uses examples/paper_transition/ as it is. ``bench/problems/problems.json`` indexes
the set for ``bench/bench_planner.py``.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from planner.budget import Budget  # noqa: E402
from planner.candidates import transition_candidates  # noqa: E402
from planner.context import PlanContext, PlanSettings, PlanState  # noqa: E402
from planner.transition import realize_transition  # noqa: E402
from topology import Configuration, Topology  # noqa: E402
from topology.convert import configuration_to_document, parse_configuration  # noqa: E402
from topology.document import dump_document  # noqa: E402

OUT = ROOT / "bench" / "problems"


@dataclass(frozen=True)
class Problem:
    name: str
    description: str
    start: str
    moves: tuple[tuple[str, str, str, str, int], ...]
    """(mover, its connector, target, its connector, deflection quarters)."""
    walk: tuple[int, int] | None = None
    """(transitions, seed) of a random walk instead of ``moves``."""


PROBLEMS = (
    Problem(
        "chain3_sibling",
        "the end of a chain of 3 moves to its parent's parent: m3 becomes m2's sibling",
        "examples/chains/chain_3.json",
        (("m3", "B", "m1", "A", 2),),
    ),
    Problem(
        "chain4_tree",
        "a chain of 4 becomes a branched tree (m2 carries m3 and m4, m1 carries m2 and m3)",
        "examples/chains/chain_4.json",
        (("m4", "B", "m2", "A", 2), ("m3", "B", "m1", "A", 2)),
    ),
    Problem(
        "chain6_two_moves",
        "a chain of 6: the end module moves twice down the chain",
        "examples/chains/chain_6.json",
        (("m6", "B", "m4", "A", 2), ("m5", "B", "m3", "A", 2)),
    ),
    Problem(
        "chain8_two_moves",
        "a chain of 8: two modules near the end move down the chain",
        "examples/chains/chain_8.json",
        (("m8", "B", "m6", "A", 2), ("m7", "B", "m5", "A", 2)),
    ),
    # Seeded random walks over feasible transitions (the moves found are indexed).
    Problem(
        "chain6_three_moves",
        "a chain of 6 reconfigured by three transitions",
        "examples/chains/chain_6.json",
        (),
        walk=(3, 1),
    ),
    Problem(
        "chain6_four_moves",
        "a chain of 6 reconfigured by four transitions",
        "examples/chains/chain_6.json",
        (),
        walk=(4, 5),
    ),
    Problem(
        "tree7_three_moves",
        "the branched tree of 7 reconfigured by three transitions",
        "examples/branched_tree.json",
        (),
        walk=(3, 2),
    ),
    Problem(
        "chain8_three_moves",
        "a chain of 8 reconfigured by three transitions",
        "examples/chains/chain_8.json",
        (),
        walk=(3, 3),
    ),
)


def _spec(state: PlanState, move: tuple[str, str, str, str, int]) -> Any:
    for spec in transition_candidates(state.model):
        key = (spec.mover, spec.mover_connector, spec.target, spec.target_connector)
        if key == move[:4] and spec.deflection_quarters == move[4]:
            return spec
    raise SystemExit(f"{move}: not a transition of this topology")


def _goal_file(state: PlanState, name: str) -> str:
    topo = state.topology
    released = tuple(sorted(state.touching, key=str))
    full = Topology(topo.module_ids, topo.docks, (*topo.connections, *released))
    configuration = Configuration(full, state.configuration.slg_rad, name=name)
    return dump_document(configuration_to_document(configuration))


def _walk(state: PlanState, steps: int, seed: int) -> tuple[PlanState, list[list[Any]]]:
    """``steps`` transitions, each the first feasible one in a seeded random order."""
    rng = np.random.default_rng(seed)
    ctx = PlanContext(settings=PlanSettings(), budget=Budget(max_time_s=1800.0), seed=seed)
    moves: list[list[Any]] = []
    for _ in range(steps):
        candidates = transition_candidates(state.model)
        for i in rng.permutation(len(candidates))[:80]:
            spec = candidates[i]
            done = realize_transition(ctx, state, spec)
            if done is not None:
                state = done[0]
                moves.append(
                    [
                        spec.mover,
                        spec.mover_connector,
                        spec.target,
                        spec.target_connector,
                        spec.deflection_quarters,
                    ]
                )
                break
        else:
            raise SystemExit("the walk found no feasible transition")
    return state, moves


def make(problem: Problem) -> dict[str, Any]:
    start = parse_configuration((ROOT / problem.start).read_bytes())
    state = PlanState(start)
    if problem.walk is not None:
        state, moves = _walk(state, *problem.walk)
    else:
        moves = [list(m) for m in problem.moves]
        ctx = PlanContext(settings=PlanSettings(), budget=Budget(max_time_s=600.0), seed=0)
        for move in problem.moves:
            done = realize_transition(ctx, state, _spec(state, move))
            if done is None:
                raise SystemExit(f"{problem.name}: {move} cannot be realised")
            state = done[0]
    folder = OUT / problem.name
    folder.mkdir(parents=True, exist_ok=True)
    start_doc = configuration_to_document(start)
    (folder / "start.json").write_text(dump_document(start_doc), encoding="utf-8")
    (folder / "goal.json").write_text(_goal_file(state, problem.description), encoding="utf-8")
    rel = folder.relative_to(ROOT)
    return {
        "name": problem.name,
        "description": problem.description,
        "modules": len(start.module_ids),
        "start": str(rel / "start.json"),
        "goal": str(rel / "goal.json"),
        "known_transitions": moves,
    }


def main() -> None:
    index = [
        {
            "name": "paper_transition",
            "description": "the paper's transition experiment: M_C from M_P's C to M_R's B",
            "modules": 3,
            "start": "examples/paper_transition/start.json",
            "goal": "examples/paper_transition/goal.json",
            "known_transitions": [["M_C", "C", "M_R", "B", 2]],
        }
    ]
    for problem in PROBLEMS:
        index.append(make(problem))
        print(f"wrote {problem.name}")
    (OUT / "problems.json").write_text(json.dumps(index, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
