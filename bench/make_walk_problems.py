"""Write random-walk planning problems (chains and trees; n modules, k transitions).

    .venv/bin/python bench/make_walk_problems.py [--only NAME,...] [--seeds N] [--cells 8x3,20x8]

Without ``--only`` it writes the problems not yet in the index; ``--only`` remakes those.
``--seeds`` problems per shape and cell (3), ``--cells`` only those cells (n x k).

Each problem starts from a chain of n modules on one dock (every module on C of the one
before, the shape of ``tests/planner_problems.chain``) or from a tree (that chain after
``n // 3`` seeded transitions, with the released faces still touching), then walks k
transitions with :func:`planner.walks.random_walk` (each realised with the planner's own
primitives, to a topology not visited before, never locking touching faces again). The
goal is the walk's end, written with the released faces that still touch. Every start
and goal passes the validation ``modur validate`` does. The seeds, the moves and the
time taken are recorded in ``bench/walks/walks.json``, which ``bench/bench_walks.py`` reads.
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

from planner.candidates import TransitionSpec  # noqa: E402
from planner.context import PlanState  # noqa: E402
from planner.validation import configuration_problems  # noqa: E402
from planner.walks import WalkStuck, as_configuration, random_walk, walk_context  # noqa: E402
from tests.planner_problems import chain  # noqa: E402
from topology.convert import configuration_to_document, parse_configuration  # noqa: E402
from topology.document import dump_document  # noqa: E402

OUT = ROOT / "bench" / "walks"
#: Candidates tried per step of a walk before it gives up; then the walk is drawn again
#: from seed + SEED_STRIDE (the seed used is recorded), ATTEMPTS times at most.
TRIES_PER_STEP = 120
SEED_STRIDE = 1000
ATTEMPTS = 4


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
#: 20 modules with 8.
CELLS = ((6, 2), (6, 3), (8, 3), (8, 5), (10, 4), (12, 3), (12, 5), (20, 8))


def walks(seeds: int = 3) -> tuple[Walk, ...]:
    """``seeds`` problems per shape and cell: chains on seeds 1, 3, 5.., trees on 2, 4, 6.."""
    return tuple(
        Walk(shape, n, k, first + 2 * j)
        for (n, k) in CELLS
        for j in range(seeds)
        for shape, first in (("chain", 1), ("tree", 2))
    )


WALKS = walks()


def _move(spec: TransitionSpec) -> list[Any]:
    return [
        spec.mover,
        spec.mover_connector,
        spec.target,
        spec.target_connector,
        spec.deflection_quarters,
    ]


def _document(state: PlanState, name: str) -> str:
    return dump_document(configuration_to_document(as_configuration(state, name)))


def _checked(text: str, what: str) -> str:
    problems = configuration_problems(parse_configuration(text.encode()))
    if problems:
        raise SystemExit(f"{what} fails validation: {[str(p) for p in problems[:3]]}")
    return text


def make(spec: Walk) -> dict[str, Any]:
    """The problem of ``spec``; a walk that gets stuck is drawn again from the next seed."""
    for attempt in range(ATTEMPTS):
        try:
            return _make(spec, spec.seed + SEED_STRIDE * attempt)
        except WalkStuck as exc:
            print(f"{spec.name}: seed {spec.seed + SEED_STRIDE * attempt}: {exc}", flush=True)
    raise SystemExit(f"{spec.name}: every seed got stuck")


def _make(spec: Walk, seed: int) -> dict[str, Any]:
    t0 = time.perf_counter()
    rng = np.random.default_rng(seed)
    ctx = walk_context(seed)
    state = PlanState(chain(spec.modules))
    shaping: list[list[Any]] = []
    if spec.shape == "tree":
        shaped = random_walk(state, spec.modules // 3, rng, ctx, tries_per_step=TRIES_PER_STEP)
        state = shaped.end  # the tree as a start, with the faces its moves left touching
        shaping = [_move(m) for m in shaped.moves]
    start_text = _checked(_document(state, f"{spec.name}: start"), f"{spec.name} start")
    walked = random_walk(state, spec.transitions, rng, ctx, tries_per_step=TRIES_PER_STEP)
    moves = [_move(m) for m in walked.moves]
    goal_text = _checked(_document(walked.end, f"{spec.name}: goal"), f"{spec.name} goal")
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
        "seed": seed,
        "start": str(rel / "start.json"),
        "goal": str(rel / "goal.json"),
        "shaping_moves": shaping,
        "walk_moves": moves,
        "made_in_s": round(time.perf_counter() - t0, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--only", default="", help="comma-separated problem names")
    parser.add_argument("--seeds", type=int, default=3, help="problems per shape and cell")
    parser.add_argument("--cells", default="", help="only these cells, e.g. 8x3,20x8")
    args = parser.parse_args()
    wanted = set(filter(None, args.only.split(",")))
    cells = {tuple(int(v) for v in c.split("x")) for c in args.cells.split(",") if c}
    chosen = [w for w in walks(args.seeds) if not cells or (w.modules, w.transitions) in cells]
    index_path = OUT / "walks.json"
    index = json.loads(index_path.read_text()) if index_path.exists() else []
    by_name = {e["name"]: e for e in index}
    every = walks(max(args.seeds, 3))
    for spec in chosen:
        if (wanted and spec.name not in wanted) or (not wanted and spec.name in by_name):
            continue  # without --only, problems already written are kept
        entry = make(spec)
        by_name[spec.name] = entry
        print(f"wrote {spec.name} in {entry['made_in_s']} s", flush=True)
        ordered = [by_name[w.name] for w in every if w.name in by_name]
        ordered += [e for n, e in by_name.items() if n not in {w.name for w in every}]
        OUT.mkdir(parents=True, exist_ok=True)
        index_path.write_text(json.dumps(ordered, indent=1) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
