"""Local keys of a transition's inverse kinematics, so that one solve serves many nodes.

The position-and-axis alignment of a transition (the relaxation the four deflections
share) is a question about the kinematic chain between the two faces alone: the
modules on the tree path from the mover to the target, their joint states, the
connectors and deflections between them, and which of their parameters move. Whether
it is reached is decided on alignment alone (:func:`planner.faces.axis_start`), so two
search nodes whose paths agree in all of that get the same answer: the modules
elsewhere, and where the whole chain stands in the world, do not enter it. The key of
:func:`local_key` says exactly that; nodes that differ by a move away from the path
share it, and the answer is found once per run (the cache lives in the run's
:class:`~planner.context.PlanContext`).
"""

from __future__ import annotations

from collections.abc import Hashable

import numpy as np

from planner.context import PlanState
from planner.faces import path_modules
from planner.space import MotionSpace

__all__ = ["local_key"]

#: Joint states are compared after rounding to this (rad): far below any tolerance.
_ROUND_RAD = 1e-9


def local_key(
    state: PlanState, space: MotionSpace, ends: tuple[tuple[int, int], tuple[int, int]]
) -> Hashable:
    """What the alignment of the faces ``ends`` depends on (see the module docstring)."""
    model = state.model
    ids = model.topology.module_ids
    (mover, c_mover), (target, c_target) = ends
    path = path_modules(model, mover, target, model.n_modules)
    links = tuple(
        (
            ids[m],
            int(model.parent[m]),
            int(model.parent_connector[m]),
            model.input_connector[m],
            tuple(np.round(model.mate_T[m].ravel(), 9)),
            tuple(np.round(state.poses[m] / _ROUND_RAD).astype(np.int64)),
        )
        for m in path
    )
    variables = tuple(map(tuple, space.variables.tolist()))
    return (ids[mover], c_mover, ids[target], c_target, links, variables)
