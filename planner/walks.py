"""Random walks of transitions: problems whose solution is known to exist.

:func:`random_walk` realises ``steps`` transitions from a state with the planner's own
primitives (inverse kinematics and an OMPL motion each), every one the first that
succeeds in a seeded random order among those that lead to a topology the walk has not
visited and that do not lock touching faces again (which would undo the step before).
Its end, with the released faces that still touch, is a goal the planner can be asked
to reach; the walk's length bounds the plan's.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.budget import Budget
from planner.candidates import TransitionSpec, apply_transition, transition_candidates
from planner.context import PlanContext, PlanSettings, PlanState
from planner.relock import touching_face
from planner.transition import realize_transition
from topology.configuration import Configuration, Topology

__all__ = ["Walk", "WalkStuck", "as_configuration", "random_walk", "walk_context"]


class WalkStuck(Exception):
    """No transition to a new topology could be realised from a state of the walk."""


@dataclass(frozen=True)
class Walk:
    """The state a walk ends in, and its transitions in order."""

    end: PlanState
    moves: tuple[TransitionSpec, ...]


def random_walk(
    state: PlanState,
    steps: int,
    rng: np.random.Generator,
    ctx: PlanContext,
    *,
    tries_per_step: int = 120,
) -> Walk:
    """``steps`` transitions from ``state`` (see the module docstring).

    ``rng`` orders the candidates, ``ctx`` seeds the primitives and bounds the time
    (:func:`walk_context`); both go on from where an earlier walk left them.

    Raises:
        WalkStuck: ``tries_per_step`` candidates of a step all failed (or none is left).
        PlanningTimeout: the context's budget ran out.
    """
    seen = {state.topology.canonical_key}
    moves: list[TransitionSpec] = []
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
            if tried > tries_per_step:
                break
            done = realize_transition(ctx, state, spec)
            if done is not None:
                state = done[0]
                seen.add(state.topology.canonical_key)
                moves.append(spec)
                break
        if len(moves) <= step:
            raise WalkStuck(f"step {step + 1}: no transition to a new topology was realised")
    return Walk(state, tuple(moves))


def walk_context(seed: int, time_limit_s: float = 3600.0) -> PlanContext:
    """A context for walks: the default settings, seeded, with a time limit."""
    return PlanContext(settings=PlanSettings(), budget=Budget(max_time_s=time_limit_s), seed=seed)


def as_configuration(state: PlanState, name: str = "") -> Configuration:
    """The state as a configuration file holds it: released faces that touch included."""
    topo = state.topology
    released = tuple(sorted(state.touching, key=str))
    full = Topology(topo.module_ids, topo.docks, (*topo.connections, *released))
    return Configuration(full, state.configuration.slg_rad, name=name)
