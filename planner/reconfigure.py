"""The planner's entry point: from a start and a goal configuration to a plan document.

:func:`plan` checks the problem, searches over configurations chaining transitions
(A* or breadth-first, :mod:`planner.search`) with each transition realised lazily
(inverse kinematics when a candidate is first tried, the OMPL motion only once it
lies on a path to the goal, :mod:`planner.transition`), appends a rotation
to the goal joint states when asked (:mod:`planner.rotation`), and writes the plan.

>>> from planner import PlanOptions, plan
>>> document = plan(start, goal, PlanOptions(seed=1))  # doctest: +SKIP
>>> [step.kind for step in document.steps]  # doctest: +SKIP
['transition']
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from kinematics.constants import CONNECTOR_INDEX
from kinematics.module import slg_to_pose
from kinematics.replay import replay
from planner.budget import Budget, RunStats
from planner.candidates import GoalMeasure, TransitionSpec, apply_transition, transition_candidates
from planner.context import PlanContext, PlanSettings, PlanState, StepDraft
from planner.document import build_document
from planner.faces import path_modules
from planner.invariants import impossibility
from planner.matching import MatchedMeasure
from planner.options import ALL_MODULES, PlanOptions
from planner.reverse import final_topology, reversed_drafts
from planner.rotation import realize_rotation
from planner.search import Candidate, search
from planner.shorten import Step, shorten
from planner.transition import PreparedTransition, finish_transition, prepare_transition
from planner.validation import configuration_problems
from topology.canonical import module_mapping
from topology.configuration import Configuration, Topology
from topology.errors import (
    InvalidProblem,
    ModurError,
    NoPlanFound,
    PlanningCancelled,
    PlanningTimeout,
    StructureError,
)
from topology.parts import Connection
from topology.plan import GoalMatch, PlanDocument, PlanStep
from topology.units import deg_to_rad

__all__ = ["plan"]


@dataclass(frozen=True, eq=False)
class _Node:
    """A search node: a state, and the transition that led to it (motion once planned)."""

    state: PlanState
    prepared: PreparedTransition | None = None
    draft: StepDraft | None = None


def _without_released(topology: Topology) -> tuple[Topology, frozenset[Connection]]:
    """The topology without released connections, and those between modules (touching)."""
    released = [c for c in topology.connections if not c.locked]
    faces = frozenset(c for c in released if not c.a.is_dock and not c.b.is_dock)
    return topology.locked_only(), faces


def _check_problem(start: Configuration, goal: Configuration, options: PlanOptions) -> None:
    """Raise when the problem is malformed or has no plan for structural reasons."""
    found = [("start", configuration_problems(start)), ("goal", configuration_problems(goal))]
    if any(problems for _, problems in found):
        raise InvalidProblem(
            "the start or the goal is not a valid configuration",
            [f"{side}: {p}" for side, problems in found for p in problems],
            records=[p.under(side) for side, problems in found for p in problems],
        )
    n_start, n_goal = len(start.module_ids), len(goal.module_ids)
    if n_start != n_goal:
        raise InvalidProblem(
            f"invariant 'module count': the start has {n_start} modules and the goal "
            f"{n_goal}, and no move adds or removes one",
            [f"module counts differ: {n_start} != {n_goal}"],
        )
    exact = options.match == "exact"
    if exact and set(start.module_ids) != set(goal.module_ids):
        only = sorted(set(start.module_ids) ^ set(goal.module_ids))
        raise InvalidProblem(
            "exact matching needs the same module ids", [f"ids only on one side: {only}"]
        )
    if {d.id: d for d in start.docks} != {d.id: d for d in goal.docks}:
        raise InvalidProblem(
            "invariant 'docks': the start and the goal have different docks, and docks never move",
            ["docks differ"],
        )
    unknown = [m for m in options.goal_joint_states if m not in goal.module_ids]
    if unknown and tuple(options.goal_joint_states) != ALL_MODULES:
        raise InvalidProblem(
            f"goal_joint_states names modules the goal does not have: {unknown}",
            [f"goal_joint_states: no goal module {m!r}" for m in unknown],
        )
    s_top, g_top = start.topology.locked_only(), goal.topology.locked_only()
    reason = impossibility(s_top, g_top, exact=exact)
    if reason is not None:
        raise NoPlanFound(f"no plan: {reason}")


def _expand(
    measure: GoalMeasure, matched: MatchedMeasure | None
) -> Callable[[_Node], Iterator[Candidate[TransitionSpec]]]:
    def expand(node: _Node) -> Iterator[Candidate[TransitionSpec]]:
        state = node.state
        model = state.model
        counts = measure.counts(state.topology)
        centres, conn_T = model.frames(state.poses)
        topo = state.topology
        # plain floats: the distances below are taken once per candidate (thousands)
        faces = {
            (m, c): tuple(conn_T[i, k, :3, 3].tolist())
            for i, m in enumerate(topo.module_ids)
            for c, k in CONNECTOR_INDEX.items()
        }
        where = {m: tuple(centres[i].tolist()) for i, m in enumerate(topo.module_ids)}
        wrong = matched.out_of_place(topo) if matched is not None else {}
        for spec in transition_candidates(model):
            h, missing = measure.child_measures(counts, spec)
            hint = 0.0
            if matched is not None:
                h = max(h, matched.child_h(wrong, spec))
                hint = _repair_distance(matched, where, wrong, spec)
            a = faces[(spec.mover, spec.mover_connector)]
            b = faces[(spec.target, spec.target_connector)]
            # ties: fewer missing module signatures first, then the nearer faces (and a
            # module out of place taken nearer its goal place)
            hint += 1e4 * missing + math.dist(a, b)
            goal = h == 0 and measure.is_goal(apply_transition(topo, spec))
            yield Candidate(action=spec, cost=1.0, heuristic=float(h), hint=hint, goal_hint=goal)

    return expand


def _guided(
    guide: list[Topology], max_path_modules: int
) -> Callable[[_Node], Iterator[Candidate[TransitionSpec]]]:
    """Expansions that follow ``guide``: from a node at its i-th topology, only the
    transitions to its (i+1)-th, estimated by the transitions left along it, each
    also with the further tries of a goal move after it (there is no other way on)."""
    position = {topology: i for i, topology in enumerate(guide)}
    made = [{c.normalized() for c in t.connections} for t in guide]

    def expand(node: _Node) -> Iterator[Candidate[TransitionSpec]]:
        topology = node.state.topology
        i = position.get(topology)
        if i is None or i + 1 == len(guide):
            return
        left = float(len(guide) - 2 - i)
        for spec in transition_candidates(node.state.model):
            if spec.connection.normalized() not in made[i + 1]:
                continue
            if apply_transition(topology, spec) == guide[i + 1]:
                again = _goal_move_retries(node.state, spec, max_path_modules)
                for k, each in enumerate((spec, *again)):
                    yield Candidate(action=each, cost=1.0, heuristic=left, hint=float(k))

    return expand


def _repair_distance(
    matched: MatchedMeasure,
    centres: dict[str, tuple[float, ...]],
    wrong: dict[str, int],
    spec: TransitionSpec,
) -> float:
    """For a module out of place moved elsewhere than its goal place: how far (mm) its
    new parent is from its goal parent, so that detours towards the goal come first."""
    if spec.mover not in wrong or matched.is_goal_move(spec):
        return 0.0
    parent = matched.want[spec.mover][0]
    if parent not in centres:
        return 0.0
    return math.dist(centres[spec.target], centres[parent])


#: Inverse-kinematics attempts for a goal move (each from a start perturbed more).
GOAL_MOVE_ATTEMPTS = 2

#: Modules more of the path that may move when a goal move is tried again. The alignment
#: of a goal move often needs a module beyond the default four (measured on the random
#: walks: with six, a first attempt's failure is often a success), while the many detours
#: keep the smaller, cheaper problem.
WIDER_PATH_MODULES = 2


def _goal_move_retries(
    state: PlanState, spec: TransitionSpec, max_path_modules: int
) -> list[TransitionSpec]:
    """The further tries of a goal move whose first alignment failed: more of its path
    moving (when its path is longer than ``max_path_modules``: otherwise the same
    modules move), then the default path from perturbed starts."""
    model = state.model
    path = path_modules(
        model,
        model.topology.index_of(spec.mover),
        model.topology.index_of(spec.target),
        model.n_modules,
    )
    wider = (
        [replace(spec, extra_path_modules=WIDER_PATH_MODULES)]
        if len(path) > max_path_modules
        else []
    )
    return [*wider, *(replace(spec, attempt=a) for a in range(1, GOAL_MOVE_ATTEMPTS))]


#: Alignments tried for one transition whose motion OMPL cannot plan (the first included).
ALIGNMENTS_PER_TRANSITION = 3

#: Alignments tried for a move of a shorter plan (each from a start perturbed more, on
#: the default path and on the wider one). A shorter sequence is known to reach the goal
#: on the topology and there are few of them, so each move is worth more inverse
#: kinematics than a move of the search: on tree20_k8_s2 planned backwards the starts
#: perturbed 1.2-1.5 rad realised the two moves that make the plan the walk's length.
SHORTEN_ALIGNMENTS = 6


def _shortening_tries(
    state: PlanState, spec: TransitionSpec, max_path_modules: int
) -> list[TransitionSpec]:
    """A move of a shorter plan as the search tries a goal move, then from starts
    perturbed further, on the default path and then on the wider one."""
    tries = [spec, *_goal_move_retries(state, spec, max_path_modules)]
    tries += [replace(spec, attempt=a) for a in range(GOAL_MOVE_ATTEMPTS, SHORTEN_ALIGNMENTS)]
    if any(t.extra_path_modules for t in tries):  # the path is longer than the default
        tries += [
            replace(spec, attempt=a, extra_path_modules=WIDER_PATH_MODULES)
            for a in range(1, SHORTEN_ALIGNMENTS)
        ]
    return tries


def _another_alignment(spec: TransitionSpec) -> TransitionSpec | None:
    """The same transition asking for another alignment, while any are left to try."""
    if spec.attempt + 1 >= ALIGNMENTS_PER_TRANSITION:
        return None
    return replace(spec, attempt=spec.attempt + 1)


#: A module whose SLG angles are all this near the goal's is not rotated (rad; the
#: simulator's goal check allows 0.5 deg per SLG).
SAME_JOINT_STATE_RAD = math.radians(0.01)


def _goal_targets(
    final: PlanState, goal: Configuration, goal_topology: Topology, options: PlanOptions
) -> dict[str, np.ndarray]:
    """Target pose parameters of the final state's modules that must move to the goal's.

    Modules already at their goal joint state are left out; none left, no rotation.
    """
    wanted = options.goal_joint_states
    if not wanted:
        return {}
    names = list(goal.module_ids) if tuple(wanted) == ALL_MODULES else list(wanted)
    if options.match == "exact":
        mapping = {m: m for m in goal.module_ids}
    else:
        found = module_mapping(goal_topology, final.topology)
        if found is None:  # pragma: no cover - the search ended on a goal
            raise NoPlanFound("the final topology does not match the goal")
        mapping = found
    out: dict[str, np.ndarray] = {}
    for goal_id in names:
        module = mapping[goal_id]
        if np.max(np.abs(final.configuration.slg_of(module) - goal.slg_of(goal_id))) <= (
            SAME_JOINT_STATE_RAD
        ):
            continue  # already there: a rotation lists only the modules that move
        inp = final.model.input_connector[final.topology.index_of(module)]
        pose, _ = slg_to_pose(goal.slg_of(goal_id), inp)
        out[module] = pose
    return out


def _transitions_needed(
    measure: GoalMeasure, matched: MatchedMeasure | None, start: Topology, match: str
) -> int:
    """Transitions every plan needs at least: the counts bound, and with module ids
    matched exactly also the matching's (a renaming may place modules elsewhere, so
    the matching is then a guide, not a bound)."""
    bound = measure.heuristic(start)
    if matched is not None and match == "exact":
        bound = max(bound, matched.h(start))
    return bound


def _step(node: _Node) -> Step:
    """A node of the plan found (every one past the start has its motion)."""
    assert node.prepared is not None and node.draft is not None
    return Step(node.prepared.spec, node.state, node.draft)


#: Shortening a found plan may take as long as the search took, and at least this (s),
#: within the run's time limit.
SHORTEN_MIN_S = 2.0

Realized = tuple[PlanState, StepDraft]


def _shortened(
    ctx: PlanContext,
    start: PlanState,
    steps: list[Step],
    realize_move: Callable[[PlanState, TransitionSpec], Realized | None],
    measure: GoalMeasure,
    should_stop: Callable[[], bool] | None,
) -> list[Step]:
    """``steps`` shortened (:mod:`planner.shorten`) on a budget of their own: as long as
    the search took (at least ``SHORTEN_MIN_S``), within the run's limit."""
    movers = [s.spec.mover for s in steps]
    if len(set(movers)) == len(movers):
        return steps  # no module moves twice: nothing to shorten
    main = ctx.budget
    allowance_s = min(main.remaining_s(), max(SHORTEN_MIN_S, main.elapsed_s()))
    if allowance_s <= 0.0:
        return steps
    t0 = time.perf_counter()
    with ctx.within(allowance_s, should_stop):
        shorter = shorten(start, steps, realize=realize_move, is_goal=measure.is_goal)
    ctx.stats.extra["shortened_by"] = len(steps) - len(shorter)
    ctx.stats.extra["shorten_time_s"] = time.perf_counter() - t0
    return shorter


def plan(
    start: Configuration,
    goal: Configuration,
    options: PlanOptions | None = None,
    *,
    should_stop: Callable[[], bool] | None = None,
    progress: Callable[[dict[str, Any]], None] | None = None,
) -> PlanDocument:
    """Plan a reconfiguration from ``start`` to ``goal``.

    Args:
        start, goal: configurations (topology and joint states).
        options: see :class:`PlanOptions`.
        should_stop: polled between expansions and inside IK and OMPL; True cancels.
        progress: called after every expansion with counters (a dict: nodes_expanded,
            nodes_generated, nodes_rejected, open, time_s, best_h), and before each
            motion is planned with the counters and ``"motion"``, the transition.

    Returns:
        The plan; its ``stats`` hold time_s, nodes_expanded, nodes_generated,
        ik_calls, ik_time_s, ompl_calls, ompl_time_s and plan_length.

    Raises:
        InvalidProblem: the start or goal is invalid (``problems`` lists why), the
            module counts differ, or the docks differ.
        NoPlanFound: no plan within the limits (the message says which).
        PlanningTimeout: the time limit ran out.
        PlanningCancelled: ``should_stop`` returned True.
    """
    options = options if options is not None else PlanOptions()
    t0 = time.perf_counter()
    budget = Budget(max_time_s=options.time_limit_s, should_stop=should_stop)
    _check_problem(start, goal, options)
    settings = replace(options.settings, ompl_planner=options.ompl_planner)
    stats = RunStats()
    ctx = PlanContext(settings=settings, budget=budget, seed=options.seed, stats=stats)
    start_topology, touching = _without_released(start.topology)
    goal_topology = goal.topology.locked_only()
    measure = GoalMeasure(goal_topology, options.match)
    matched = None
    if options.heuristic == "matching":
        matched = MatchedMeasure(start_topology, goal_topology, exact=options.match == "exact")
    first = _Node(PlanState(start.with_topology(start_topology), touching))
    lower_bound = _transitions_needed(measure, matched, start_topology, options.match)

    def prepare(
        state: PlanState, spec: TransitionSpec, from_slg: Mapping[str, np.ndarray] | None = None
    ) -> PreparedTransition | None:
        return prepare_transition(
            ctx,
            state,
            spec,
            max_path_modules=options.max_path_modules + spec.extra_path_modules,
            attempt=spec.attempt,
            from_slg=from_slg,
        )

    def realize(node: _Node, spec: TransitionSpec) -> _Node | None:
        prepared = prepare(node.state, spec)
        if spec.attempt == 0 and matched and matched.is_goal_move(spec):
            # a goal move is worth more inverse kinematics from other starts (it is a
            # local solve: the first start, the current state, can sit in a bad basin)
            # before the search turns to detours, of which there are many
            for again in _goal_move_retries(node.state, spec, options.max_path_modules):
                if prepared is not None:
                    break
                prepared = prepare(node.state, again)
        return None if prepared is None else _Node(prepared.after, prepared)

    def confirm(parent: _Node, node: _Node) -> _Node | None:
        assert node.prepared is not None
        if progress is not None:  # the motion about to be planned, for a display
            progress(
                {
                    "nodes_expanded": stats.nodes_expanded,
                    "nodes_generated": stats.nodes_generated,
                    "nodes_rejected": stats.nodes_rejected,
                    "time_s": budget.elapsed_s(),
                    "motion": str(node.prepared.spec),
                }
            )
        draft = finish_transition(ctx, node.prepared)
        return None if draft is None else _Node(node.state, node.prepared, draft)

    key_of = (lambda n: n.state.topology) if matched else lambda n: measure.key(n.state.topology)

    def with_goal_joints(steps: list[Step]) -> list[StepDraft]:
        """The drafts of ``steps``, and the rotation to the goal joint states asked for."""
        final = steps[-1].after if steps else first.state
        drafts = [s.draft for s in steps]
        targets = _goal_targets(final, goal, goal_topology, options)
        if targets:
            drafts.append(realize_rotation(ctx, final, targets, "to the goal joint states")[1])
        return drafts

    def follow(guide: Guide, allowance_s: float) -> list[_Node] | None:
        """The transitions from one topology of ``guide`` to the next, each realised
        forward from where the one before left the modules (its alignment solved first
        from the guide's joint states for it), within ``allowance_s``; the nodes from
        the start on, or None when one of them is not found."""
        position = {topology: i for i, topology in enumerate(guide.topologies)}

        def realize_along(node: _Node, spec: TransitionSpec) -> _Node | None:
            hint = guide.joint_states[position[node.state.topology]]
            prepared = prepare(node.state, spec, hint if spec.attempt == 0 else None)
            if prepared is None and spec.attempt == 0:
                prepared = prepare(node.state, spec)  # from where the modules stand
            return None if prepared is None else _Node(prepared.after, prepared)

        try:
            with ctx.within(allowance_s, should_stop) as own:
                return search(
                    first,
                    expand=_guided(guide.topologies, options.max_path_modules),
                    realize=realize_along,
                    is_goal=lambda n: measure.is_goal(n.state.topology),
                    key=key_of,
                    max_expansions=options.max_expansions,
                    budget=own,
                    seed=options.seed,
                    stats=stats,
                    progress=progress,
                    confirm=confirm,
                    retry=_another_alignment,
                ).nodes
        except (NoPlanFound, PlanningTimeout):
            return None

    turn = _Turn(ctx, first.state, start, goal, options, should_stop, progress, follow)

    result = search(
        first,
        expand=_expand(measure, matched),
        realize=realize,
        is_goal=lambda n: measure.is_goal(n.state.topology),
        key=key_of,
        strategy=options.planner,
        max_expansions=options.max_expansions,
        budget=budget,
        seed=options.seed,
        stats=stats,
        progress=progress,
        confirm=confirm,
        retry=_another_alignment,
        weight=options.weight,
    )
    steps = [_step(n) for n in result.nodes[1:]]
    if options.shorten:

        def realize_move(state: PlanState, spec: TransitionSpec) -> Realized | None:
            for again in _shortening_tries(state, spec, options.max_path_modules):
                prepared = prepare(state, again)
                draft = None if prepared is None else finish_transition(ctx, prepared)
                if prepared is not None and draft is not None:
                    return prepared.after, draft
            return None

        steps = _shortened(ctx, first.state, steps, realize_move, measure, should_stop)
    drafts = with_goal_joints(steps)
    transitions = sum(d.kind == "transition" for d in drafts)
    if options.reverse and transitions > lower_bound:
        allowance_s = min(
            budget.remaining_s() - REVERSE_RESERVE_S, max(SHORTEN_MIN_S, budget.elapsed_s())
        )
        turned = turn.run(transitions, allowance_s)
        if turned is not None:
            drafts = turned
        elif turn.followed is not None:
            try:
                drafts = with_goal_joints([_step(n) for n in turn.followed[1:]])
            except (NoPlanFound, PlanningTimeout):  # the plan found stands
                turn.followed, turn.outcome = None, "no rotation to the goal joint states"
    return _document(start, goal, options, settings, drafts, stats, t0, lower_bound, turn)


def _document(
    start: Configuration,
    goal: Configuration,
    options: PlanOptions,
    settings: PlanSettings,
    drafts: list[StepDraft],
    stats: RunStats,
    t0: float,
    lower_bound: int,
    turn: _Turn,
) -> PlanDocument:
    """The plan document of ``drafts``, its stats summing up the run begun at ``t0``."""
    summary = stats.as_dict()
    summary.update(
        time_s=time.perf_counter() - t0,
        plan_length=len(drafts),
        transitions=sum(d.kind == "transition" for d in drafts),
        planner=options.planner,
        ompl_planner=options.ompl_planner,
        match=options.match,
        weight=options.weight,
        shorten=options.shorten,
        reverse=options.reverse,
        transitions_lower_bound=lower_bound,
    )
    summary.update(turn.summary())
    claim = GoalMatch(match=options.match, joint_states=list(options.goal_joint_states))
    return build_document(
        start,
        goal,
        drafts,
        stats=summary,
        seed=options.seed,
        motion=settings.motion,
        goal_match=claim,
    )


@dataclass
class _Turn:
    """The plan from the goal back of one run (at most one): what it needs, when it
    ran, what it took, whether its turned plan is the one returned."""

    ctx: PlanContext
    first: PlanState
    start: Configuration
    goal: Configuration
    options: PlanOptions
    should_stop: Callable[[], bool] | None
    progress: Callable[[dict[str, Any]], None] | None
    #: realises a guide (topologies from the start's on) forward, move by move
    follow: Callable[[Guide, float], list[_Node] | None] | None = None
    tried: bool = False
    time_s: float = 0.0
    #: how it ended: "turned" (its plan turned round is returned), "followed" (its
    #: moves realised forward are), "no time", "no plan back", "not shorter", "no
    #: join" (not followed, and no rotation to where it begins) or "did not replay"
    #: (and not followed)
    outcome: str = ""
    drafts: list[StepDraft] | None = None
    #: the nodes of the plan back's moves realised forward, when turning it failed
    followed: list[_Node] | None = None

    def run(self, forward_transitions: int, allowance_s: float) -> list[StepDraft] | None:
        """Plan back and turn round (once, :func:`_turned_round`), timing it; the drafts,
        or None when it gave none or failed (the search's own plan, or search, stands)."""
        self.tried = True
        t_start = time.perf_counter()
        try:
            self.drafts = _turned_round(self, forward_transitions, allowance_s)
        except PlanningCancelled:
            raise
        except ModurError as exc:  # turning another round is optional
            self.drafts, self.outcome = None, f"failed: {exc}"
        self.time_s = time.perf_counter() - t_start
        return self.drafts

    def summary(self) -> dict[str, Any]:
        """The stats of the plan back, for a run that tried it."""
        if not self.tried:
            return {}
        return {
            "reverse_time_s": self.time_s,
            "reversed": self.drafts is not None or self.followed is not None,
            "reverse_rejected": int(self.outcome == "did not replay"),
            "reverse_outcome": self.outcome,
        }


_JOIN_NOTE = "to the joint states the reversed plan begins from"

#: Where between the start's poses and the join's targets (as fractions of the way) a
#: via pose is tried when a face of the start touches one the turned plan locks again.
JOIN_VIA_FRACTIONS = (0.5, 0.25, 0.75)


def _join(
    ctx: PlanContext, first: PlanState, relocked: list[Connection], targets: dict[str, np.ndarray]
) -> list[StepDraft] | None:
    """Rotations that bring ``targets``' modules from ``first`` to their poses, where
    the faces ``relocked`` (released) meet: one module at a time (the deepest first, so
    a module swings a subtree already in its final shape), else all at once, else,
    when a face of the start touches one of ``relocked``'s (a face touches one other at a
    time), all at once to a via pose that parts it and on from there; None when none
    is found."""
    state = PlanState(first.configuration, _faces(first.topology, relocked, first.touching))
    tree = state.topology.tree
    order = sorted(targets, key=lambda m: -tree.depth[state.topology.index_of(m)])
    drafts: list[StepDraft] = []
    current = state
    try:
        for module in order:
            current, draft = realize_rotation(ctx, current, {module: targets[module]}, _JOIN_NOTE)
            drafts.append(draft)
        return drafts
    except NoPlanFound:
        pass  # a module's rotation alone collides on the way: all of them together
    except PlanningTimeout:
        return None
    try:
        return [realize_rotation(ctx, state, targets, _JOIN_NOTE)[1]]
    except NoPlanFound:
        pass
    except PlanningTimeout:
        return None
    if state.touching >= first.touching:
        return None  # no face of the start is in the way
    poses = first.poses
    for fraction in JOIN_VIA_FRACTIONS:
        via = {
            m: (1.0 - fraction) * poses[first.topology.index_of(m)] + fraction * q
            for m, q in targets.items()
        }
        try:
            parted, leg = realize_rotation(ctx, first, via, _JOIN_NOTE)
            onward = PlanState(
                parted.configuration, _faces(parted.topology, relocked, parted.touching)
            )
            return [leg, realize_rotation(ctx, onward, targets, _JOIN_NOTE)[1]]
        except NoPlanFound:
            continue
        except PlanningTimeout:
            return None
    return None


def _faces(
    topology: Topology, relocked: list[Connection], touching: frozenset[Connection]
) -> frozenset[Connection]:
    """``relocked``'s faces and then those of ``touching``, each only where it can be
    mated beside the others (a face touches one other at a time, two modules join
    once): the faces a rotation may find touching."""
    faces: list[Connection] = []
    for conn in (*relocked, *sorted(touching, key=str)):
        if conn in faces:
            continue
        try:
            Topology(topology.module_ids, topology.docks, (*topology.connections, *faces, conn))
        except StructureError:
            continue
        faces.append(conn)
    return frozenset(faces)


def _joint_states_after(
    start: Configuration, plan_back: PlanDocument
) -> Iterator[tuple[PlanStep, dict[str, np.ndarray]]]:
    """Each step of ``plan_back`` with every module's joint state after it (rad)."""
    joints = {m: start.slg_of(m) for m in start.module_ids}
    for step in plan_back.steps:
        for waypoint in step.waypoints:
            for module, angles in waypoint.slg_deg.items():
                joints[module] = deg_to_rad(np.asarray(angles, dtype=float))
        yield step, dict(joints)


def _end_joint_states(start: Configuration, plan_back: PlanDocument) -> dict[str, np.ndarray]:
    """Every module's joint state where ``plan_back`` ends (rad)."""
    after = [joints for _, joints in _joint_states_after(start, plan_back)]
    return after[-1] if after else {m: start.slg_of(m) for m in start.module_ids}


#: Time left of the run that the plan back may not use: the join and the replay of
#: the turned plan (s).
REVERSE_RESERVE_S = 3.0


def _turned_round(
    turn: _Turn, forward_transitions: int, allowance_s: float
) -> list[StepDraft] | None:
    """The drafts of a plan from the goal back to the start turned round
    (:mod:`planner.reverse`), when it has fewer than ``forward_transitions`` and the
    simulator replays it without a violation; else None, and when the plan back is
    shorter but its turned plan cannot be joined to the start or replayed, its moves
    realised forward may be ``turn.followed``. The plan back may take ``allowance_s``
    (none below 1 s), the join and the moves followed what is left of it and
    ``REVERSE_RESERVE_S``; the run's ``progress`` gets the plan back's reports marked
    ``"direction": "back"``."""
    ctx, first, start, goal, options = turn.ctx, turn.first, turn.start, turn.goal, turn.options
    t_begin = time.perf_counter()
    if allowance_s < 1.0:
        turn.outcome = "no time"
        return None
    back_options = replace(options, goal_joint_states=(), time_limit_s=allowance_s, reverse=False)
    back_progress = None
    if turn.progress is not None:
        report_to = turn.progress

        def back_progress(report: dict[str, Any]) -> None:
            report_to({**report, "direction": "back"})

    try:
        back = plan(goal, start, back_options, should_stop=turn.should_stop, progress=back_progress)
    except (NoPlanFound, PlanningTimeout, InvalidProblem):
        turn.outcome = "no plan back"
        return None
    if back.stats["transitions"] >= forward_transitions:
        turn.outcome = "not shorter"
        return None
    end = final_topology(goal.topology, back)
    start_topology = start.topology.locked_only()
    rename = {m: m for m in end.module_ids} if end == start_topology else None
    if rename is None and options.match == "renaming":
        rename = module_mapping(end, start_topology)
    if rename is None:  # pragma: no cover - the search back ended on the start
        return None
    drafts = reversed_drafts(back, rename)
    guide = _guide(first.topology, drafts, _mating_joint_states(goal, back, rename))
    targets = {}
    for module, q in _end_joint_states(goal, back).items():
        own = rename[module]
        if np.max(np.abs(start.slg_of(own) - q)) > SAME_JOINT_STATE_RAD:
            inp = first.model.input_connector[first.topology.index_of(own)]
            targets[own] = slg_to_pose(q, inp)[0]
    if targets:
        # to where the turned plan begins: the faces its transitions lock again meet
        # there (the plan back released them)
        relocked = [replace(d.connect, locked=False) for d in drafts if d.connect is not None]
        # the moves followed forward first, on half of what is left of the allowance
        # (with the reserve): a forward plan needs no join and replays as any does;
        # else the join, on the rest
        if _followed(turn, guide, 0.5 * _left_s(turn, allowance_s, t_begin)):
            return None
        join_s = _left_s(turn, allowance_s, t_begin)
        if join_s <= 0.0:
            turn.outcome = "no time"
            return None
        with ctx.within(join_s, turn.should_stop):
            joins = _join(ctx, first, relocked, targets)
        if joins is None:
            turn.outcome = "no join"
            return None
        last = joins[-1]
        if drafts and drafts[0].kind == "transition" and not drafts[0].module_ids:
            drafts[0] = replace(
                drafts[0],
                module_ids=last.module_ids,
                times_s=last.times_s,
                slg_rad=last.slg_rad,
            )
            joins = joins[:-1]
        drafts[:0] = joins
    document = build_document(
        start,
        goal,
        drafts,
        stats={},
        seed=options.seed,
        motion=ctx.settings.motion,
        goal_match=GoalMatch(match=options.match, joint_states=list(options.goal_joint_states)),
    )
    if not replay(document, motion=ctx.settings.motion).ok:
        if not targets and _followed(turn, guide, _left_s(turn, allowance_s, t_begin)):
            return None
        turn.outcome = "did not replay"
        return None
    turn.outcome = "turned"
    return drafts


def _left_s(turn: _Turn, allowance_s: float, t_begin: float) -> float:
    """What is left of the plan back's ``allowance_s`` and the reserve, begun at
    ``t_begin``, within the run's limit (s)."""
    spent_s = time.perf_counter() - t_begin
    return min(turn.ctx.budget.remaining_s(), allowance_s + REVERSE_RESERVE_S - spent_s)


@dataclass(frozen=True)
class Guide:
    """A plan's moves as a guide: the topologies it passes through (the start's
    first) and, per move, the joint states (module id -> SLG angles, rad) at which it
    mates its faces."""

    topologies: list[Topology]
    joint_states: list[dict[str, np.ndarray]]


def _guide(
    start: Topology, drafts: list[StepDraft], joint_states: list[dict[str, np.ndarray]]
) -> Guide:
    """The guide of the transitions of ``drafts`` from ``start``, with ``joint_states``
    (one per transition) where each mates its faces."""
    topologies = [start]
    for d in drafts:
        if d.kind == "transition" and d.connect is not None and d.release is not None:
            made = topologies[-1].connect(
                d.connect.a, d.connect.b, deflection_quarters=d.connect.deflection_quarters
            )
            topologies.append(made.disconnect(d.release.a))
    assert len(joint_states) == len(topologies) - 1
    return Guide(topologies, joint_states)


def _mating_joint_states(
    start: Configuration, plan_back: PlanDocument, rename: Mapping[str, str]
) -> list[dict[str, np.ndarray]]:
    """Per transition of ``plan_back`` turned round (in the turned order), the joint
    states, renamed, where it locks its faces again: where the plan back's transition
    released them, at the end of its motion."""
    after = [
        {rename.get(m, m): q for m, q in joints.items()}
        for step, joints in _joint_states_after(start, plan_back)
        if step.kind == "transition" and step.connect is not None and step.release is not None
    ]
    return after[::-1]


def _followed(turn: _Turn, guide: Guide, left_s: float) -> bool:
    """Whether the moves of ``guide`` were realised forward, one after the other from
    the start, within ``left_s``: then they are ``turn.followed``."""
    if turn.follow is None or left_s <= 0.0:
        return False
    nodes = turn.follow(guide, left_s)
    if nodes is None:
        return False
    turn.followed, turn.outcome = nodes, "followed"
    return True
