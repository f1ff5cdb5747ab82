"""Write random-walk planning problems (chains and trees; n modules, k transitions).

    .venv/bin/python bench/make_walk_problems.py [--only NAME,...]

Each problem starts from a chain of n modules on one dock (every module on C of the one
before, the shape of ``tests/planner_problems.chain``) or from a tree (that chain after
``n // 3`` seeded transitions), then walks k transitions, each the first one realised
(inverse kinematics and an OMPL motion, the planner's own primitives) in a seeded random
order among those that lead to a topology the walk has not visited and that do not lock
touching faces again (which would undo the move before). The goal is the walk's end,
written with the released faces that still touch. Every start and goal passes the
validation ``modur validate`` does. The seeds, the moves and the time taken are recorded in
``bench/walks/walks.json``, which ``bench/bench_walks.py`` reads.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import _common  # noqa: F401  (one core for numba, set before it loads)

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

import numpy as np  # noqa: E402

from planner.budget import Budget  # noqa: E402
from planner.candidates import TransitionSpec, apply_transition, transition_candidates  # noqa: E402
from planner.context import PlanContext, PlanSettings, PlanState  # noqa: E402
from planner.relock import touching_face  # noqa: E402
from planner.transition import realize_transition  # noqa: E402
from planner.validation import configuration_problems  # noqa: E402
from tests.planner_problems import chain  # noqa: E402
from topology import Configuration, Topology  # noqa: E402
from topology.convert import configuration_to_document, parse_configuration  # noqa: E402
from topology.document import dump_document  # noqa: E402

OUT = ROOT / "bench" / "walks"
#: Candidates tried per step of a walk before it gives up.
TRIES_PER_STEP = 120


@dataclass(frozen=True)
class Walk:
    shape: str  # "chain" or "tree"
    modules: int
    transitions: int
    seed: int

    @property
    def name(self) -> str:
        return f"{self.shape}{self.modules}_k{self.transitions}_s{self.seed}"


#: The benchmark cells: chains and trees of 6-12 modules with 2-5 transitions, and
#: 20 modules with 8; one seed per shape and cell.
WALKS = tuple(
    Walk(shape, n, k, seed)
    for (n, k) in ((6, 2), (6, 3), (8, 3), (8, 5), (10, 4), (12, 3), (12, 5), (20, 8))
    for shape, seed in (("chain", 1), ("tree", 2))
)


def _move(spec: TransitionSpec) -> list[Any]:
    return [
        spec.mover,
        spec.mover_connector,
        spec.target,
        spec.target_connector,
        spec.deflection_quarters,
    ]


def walk(
    state: PlanState, steps: int, rng: np.random.Generator, ctx: PlanContext
) -> tuple[PlanState, list[list[Any]]]:
    """``steps`` transitions to topologies not visited before (see the module docstring)."""
    seen = {state.topology.canonical_key}
    moves: list[list[Any]] = []
    for step in range(steps):
        candidates = transition_candidates(state.model)
        tried = 0
        for i in rng.permutation(len(candidates)):
            spec = candidates[i]
            if touching_face(state, spec) is not None:
                continue
            if apply_transition(state.topology, spec).canonical_key in seen:
                continue
            tried += 1
            if tried > TRIES_PER_STEP:
                break
            done = realize_transition(ctx, state, spec)
            if done is not None:
                state = done[0]
                seen.add(state.topology.canonical_key)
                moves.append(_move(spec))
                break
        else:
            raise SystemExit(f"step {step + 1}: no feasible transition to a new topology")
        if len(moves) <= step:
            raise SystemExit(f"step {step + 1}: none of {TRIES_PER_STEP} candidates realised")
    return state, moves


def _document(state: PlanState, name: str) -> str:
    topo = state.topology
    released = tuple(sorted(state.touching, key=str))
    full = Topology(topo.module_ids, topo.docks, (*topo.connections, *released))
    return dump_document(
        configuration_to_document(Configuration(full, state.configuration.slg_rad, name=name))
    )


def _checked(text: str, what: str) -> str:
    problems = configuration_problems(parse_configuration(text.encode()))
    if problems:
        raise SystemExit(f"{what} fails validation: {problems[:3]}")
    return text


def make(spec: Walk) -> dict[str, Any]:
    t0 = time.perf_counter()
    rng = np.random.default_rng(spec.seed)
    ctx = PlanContext(settings=PlanSettings(), budget=Budget(max_time_s=3600.0), seed=spec.seed)
    state = PlanState(chain(spec.modules))
    shaping: list[list[Any]] = []
    if spec.shape == "tree":
        state, shaping = walk(state, spec.modules // 3, rng, ctx)
        state = PlanState(state.configuration)  # the tree as a start: nothing touching
    start_text = _checked(_document(state, f"{spec.name}: start"), f"{spec.name} start")
    goal_state, moves = walk(state, spec.transitions, rng, ctx)
    goal_text = _checked(_document(goal_state, f"{spec.name}: goal"), f"{spec.name} goal")
    folder = OUT / spec.name
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "start.json").write_text(start_text, encoding="utf-8")
    (folder / "goal.json").write_text(goal_text, encoding="utf-8")
    rel = folder.relative_to(ROOT)
    return {
        "name": spec.name,
        "shape": spec.shape,
        "modules": spec.modules,
        "transitions": spec.transitions,
        "seed": spec.seed,
        "start": str(rel / "start.json"),
        "goal": str(rel / "goal.json"),
        "shaping_moves": shaping,
        "walk_moves": moves,
        "made_in_s": round(time.perf_counter() - t0, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated problem names")
    args = parser.parse_args()
    wanted = set(filter(None, args.only.split(",")))
    index_path = OUT / "walks.json"
    index = json.loads(index_path.read_text()) if index_path.exists() else []
    by_name = {e["name"]: e for e in index}
    for spec in WALKS:
        if wanted and spec.name not in wanted:
            continue
        entry = make(spec)
        by_name[spec.name] = entry
        print(f"wrote {spec.name} in {entry['made_in_s']} s", flush=True)
        ordered = [by_name[w.name] for w in WALKS if w.name in by_name]
        OUT.mkdir(parents=True, exist_ok=True)
        index_path.write_text(json.dumps(ordered, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
