"""Regenerate the example configurations from their poses: ``python examples/generate.py``.

Each example is written down as pose parameters (degrees, relative to a stated input
connector) because that is how shapes are designed; the files hold the six SLG angles
the robot senses. Every example is checked (structure, module constraints, loop
closure, collisions) before it is written.
"""

from __future__ import annotations

import itertools
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from kinematics.assembly_validation import document_problems
from kinematics.constants import TABLE_I
from kinematics.module import connector_frames, pose_to_slg
from topology.convert import DEGREE_DECIMALS
from topology.document import document_from_data, dump_document

HERE = Path(__file__).resolve().parent
L = TABLE_I.L_mm

# docs/model.md's worked arrangement of the paper's transition experiment, (phi, theta)
# of A, B, C in degrees relative to input D: M_P and M_R on their docks, M_C on M_P.C.
WORKED = {
    "M_P": [0.0, 11.6, -175.4, 33.8, 53.0],
    "M_R": [0.0, 33.8, -53.0, 42.4, 179.3],
    "M_C": [48.2, -19.3, -40.3, -30.0, 166.9],
}
# Start of the experiment: M_P and M_R keep A level (their A - A joint closes for any
# B and C); M_C hangs from M_P.C well away from M_R, which holds B elsewhere.
START = {
    "M_P": [0.0, 11.6, -175.4, 25.0, 75.0],
    "M_R": [0.0, 25.0, -75.0, 42.4, 179.3],
    "M_C": [30.0, 0.0, 240.0, 0.0, 120.0],
}
# A module shape for chains: C at 60 deg elevation, B at 30 deg.
ARM = [0.0, 30.0, 240.0, 60.0, 120.0]
# Near the regular tetrahedron (all SLGs at 109.5 deg), for the branched tree.
TETRA = [19.47, 19.47, 240.0, 19.47, 120.0]


def _rz(angle_rad: float) -> np.ndarray:
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    out = np.eye(4)
    out[:2, :2] = [[c, -s], [s, c]]
    return out


def _tz(d_mm: float) -> np.ndarray:
    out = np.eye(4)
    out[2, 3] = d_mm
    return out


def refined_worked_poses() -> dict[str, list[float]]:
    """The worked arrangement with M_C.C meeting M_R.B exactly (deflection 180).

    MODEL.md's poses are rounded to 0.1 deg and close to 0.03 mm; this moves M_P's C,
    M_R's B and M_C's B and C by at most 0.04 deg so that the loop closes to 1e-12 mm.
    """
    p0, r0, c0 = (np.radians(WORKED[m]) for m in ("M_P", "M_R", "M_C"))
    dock_r = _rz(math.pi)
    dock_r[0, 3] = 2 * L
    flip = np.diag([1.0, -1.0, -1.0, 1.0])  # a facing frame: z and y reversed
    x0 = np.concatenate([p0[3:5], r0[1:3], c0[1:5]])

    def unpack(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        p, r, c = p0.copy(), r0.copy(), c0.copy()
        p[3:5], r[1:3], c[1:5] = x[0:2], x[2:4], x[4:8]
        return p, r, c

    def residual(x: np.ndarray, weight: float) -> np.ndarray:
        p, r, c = unpack(x)
        frame_c = (_tz(L) @ connector_frames(p))[2] @ _tz(L) @ connector_frames(c)[2]
        target = (dock_r @ _tz(L) @ connector_frames(r))[1] @ _rz(math.pi) @ flip
        d = (frame_c - target)[:3, :].copy()
        d[:, :3] *= L
        return np.concatenate([d.ravel(), weight * (x - x0)])

    tight = {"xtol": 1e-15, "ftol": 1e-15, "gtol": 1e-15}
    x = least_squares(residual, x0, args=(1e-4,), **tight).x  # stay near the published
    x = least_squares(residual, x, args=(0.0,), **tight).x  # then close exactly
    return {m: np.degrees(v).tolist() for m, v in zip(WORKED, unpack(x), strict=True)}


def _slg_deg(pose_deg: list[float], input_connector: str = "D") -> list[float]:
    slg = np.degrees(pose_to_slg(np.radians(pose_deg), input_connector))
    return [round(float(v), DEGREE_DECIMALS) + 0.0 for v in slg]


def _end(spec: str) -> dict[str, str]:
    module, _, connector = spec.partition(".")
    return {"module": module, "connector": connector} if connector else {"dock": module}


def _conn(a: str, b: str, deflection: int = 0, locked: bool = True) -> dict[str, Any]:
    return {"a": _end(a), "b": _end(b), "deflection_deg": deflection, "locked": locked}


def _doc(
    name: str,
    docks: list[dict[str, Any]],
    modules: dict[str, list[float]],
    conns: list[dict[str, Any]],
) -> dict[str, Any]:
    return {
        "format": "modur-configuration",
        "version": 1,
        "name": name,
        "docks": docks,
        "modules": [{"id": m, "slg_deg": _slg_deg(p)} for m, p in modules.items()],
        "connections": conns,
    }


def _transition_docks() -> list[dict[str, Any]]:
    return [
        {"id": "dock_P", "position_mm": [0.0, 0.0, 0.0]},
        {"id": "dock_R", "position_mm": [2 * L, 0.0, 0.0], "x_axis": [-1.0, 0.0, 0.0]},
    ]


def transition_examples() -> dict[str, dict[str, Any]]:
    """start, connected (all three joined and locked) and goal of the experiment."""
    worked = refined_worked_poses()
    base = [
        _conn("dock_P", "M_P.D"),
        _conn("dock_R", "M_R.D"),
        _conn("M_P.A", "M_R.A"),
    ]
    return {
        "paper_transition/start.json": _doc(
            "paper transition: start (M_C on M_P, not yet at M_R)",
            _transition_docks(),
            START,
            [*base, _conn("M_P.C", "M_C.D")],
        ),
        "paper_transition/connected.json": _doc(
            "paper transition: M_C joined to M_R, still locked to M_P",
            _transition_docks(),
            worked,
            [*base, _conn("M_P.C", "M_C.D"), _conn("M_C.C", "M_R.B", 180)],
        ),
        "paper_transition/goal.json": _doc(
            "paper transition: goal (M_C on M_R, released from M_P)",
            _transition_docks(),
            worked,
            [*base, _conn("M_P.C", "M_C.D", locked=False), _conn("M_C.C", "M_R.B", 180)],
        ),
        "loop.json": _doc(
            "a loop on one dock: the experiment's triangle hanging from M_P",
            _transition_docks()[:1],
            worked,
            [
                _conn("dock_P", "M_P.D"),
                _conn("M_P.A", "M_R.A"),
                _conn("M_P.C", "M_C.D"),
                _conn("M_C.C", "M_R.B", 180),
            ],
        ),
    }


def chain_examples() -> dict[str, dict[str, Any]]:
    """Chains of 2 to 8 modules, each on its parent's C at deflection 0."""
    out = {}
    for n in range(2, 9):
        ids = [f"m{i}" for i in range(1, n + 1)]
        conns = [_conn("base", "m1.D")]
        conns += [_conn(f"{a}.C", f"{b}.D") for a, b in itertools.pairwise(ids)]
        out[f"chains/chain_{n}.json"] = _doc(
            f"a chain of {n} modules",
            [{"id": "base", "position_mm": [0.0, 0.0, 0.0]}],
            {m: ARM for m in ids},
            conns,
        )
    return out


def tree_example() -> dict[str, dict[str, Any]]:
    """A branched tree of 7: a root with three children, two of them with children."""
    conns = [
        _conn("base", "root.D"),
        _conn("root.A", "a.D"),
        _conn("root.B", "b.D", 90),
        _conn("root.C", "c.D", 90),
        _conn("a.C", "a1.D"),
        _conn("c.A", "c1.D", 180),
        _conn("c.B", "c2.D", 90),
    ]
    modules = {m: TETRA for m in ("root", "a", "b", "c", "a1", "c1", "c2")}
    return {
        "branched_tree.json": _doc(
            "a branched tree of seven modules",
            [{"id": "base", "position_mm": [0.0, 0.0, 0.0]}],
            modules,
            conns,
        )
    }


def all_examples() -> dict[str, dict[str, Any]]:
    """Every example, by path relative to ``examples/``."""
    return {**transition_examples(), **chain_examples(), **tree_example()}


def main() -> int:
    for rel, data in all_examples().items():
        document = document_from_data(data)
        problems = document_problems(document)
        if problems:
            print(f"{rel}: " + "; ".join(map(str, problems)), file=sys.stderr)
            return 1
        path = HERE / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(dump_document(document), encoding="utf-8")
        print(f"wrote {path.relative_to(HERE.parent)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
