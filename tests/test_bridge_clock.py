"""A module whose clock falls behind the host's estimate of it: the segment placed by
the estimate ends past the module's horizon and is refused; it is placed again by a
fresh reading of that clock, and the motion goes on (no false failure), also when
the module queued more than the schedule sends next."""

from __future__ import annotations

from typing import Any

import pytest

from hw_bridge.codes import MsgType
from hw_bridge.execute import PlanExecutor
from hw_bridge.framing import FrameDecoder
from hw_bridge.plan_input import parse_plan
from hw_bridge.sim.engine import SimEngine
from hw_bridge.sim.fleet import SimModuleSpec, virtual_clients
from hw_bridge.transport import VirtualClock
from tests.bridge_plans import rotation_plan, transition_plan


def _lag_before_a_segment(
    engine: SimEngine, clock: VirtualClock, after_s: float, lag_s: float
) -> list[int]:
    """From the first SEGMENT that arrives after ``after_s`` on, the module's clock
    runs ``lag_s`` behind: it stood still just before that segment came in (a
    starved simulated chip). Returns the list the refusals of segments are counted
    in."""
    feed, poll = engine.feed, engine.poll
    lag, decoder, refused = [0.0], FrameDecoder(), [0]

    def lagging_feed(data: bytes, now: float) -> bytes:
        frames = decoder.feed(data)
        if not lag[0] and now > after_s and any(f.type == MsgType.SEGMENT for f in frames):
            lag[0] = lag_s
        out = feed(data, now - lag[0])
        refused[0] += any(f.type == MsgType.NACK for f in FrameDecoder().feed(out))
        return out

    engine.feed = lagging_feed  # type: ignore[method-assign]
    engine.poll = lambda now: poll(now - lag[0])  # type: ignore[method-assign]
    return refused


@pytest.mark.parametrize("lag_s", [0.4, 1.2])
def test_a_segment_refused_past_the_horizon_is_placed_again_and_the_run_succeeds(
    lag_s: float,
) -> None:
    # 1.2 s: the queue the module holds then reaches past what the host's schedule
    # sends next; those windows are not sent (they are covered), instead of windows
    # of a millisecond past the horizon.
    plan = parse_plan(rotation_plan(("m1",)))
    clock = VirtualClock()
    start = plan.start_slg_rad()
    clients, engines = virtual_clients(
        [SimModuleSpec("m1", start["m1"])], clock, seed=1, reference=start
    )
    refused = _lag_before_a_segment(engines["m1"], clock, clock.now() + 1.0, lag_s)
    result: Any = PlanExecutor(plan, clients, clock=clock).run()
    assert refused[0] >= 1  # the lag did make the module refuse a segment
    assert result.status.value == "succeeded", result.error


FREEZE_S = 1.5  # longer than the connector sequence's 1 s of slack


def _freeze_at_a_connector(engine: SimEngine) -> None:
    """When the first CONNECTOR command arrives, the module's clock stands still for
    ``FREEZE_S`` of the host's time, then runs on that much behind."""
    feed, poll = engine.feed, engine.poll
    start: list[float] = []

    def device_time(now: float) -> float:
        if not start:
            return now
        return start[0] if now < start[0] + FREEZE_S else now - FREEZE_S

    def freezing_feed(data: bytes, now: float) -> bytes:
        if not start and any(f.type == MsgType.CONNECTOR for f in FrameDecoder().feed(data)):
            start.append(now)
        return feed(data, device_time(now))

    engine.feed = freezing_feed  # type: ignore[method-assign]
    engine.poll = lambda now: poll(device_time(now))  # type: ignore[method-assign]


def test_a_lock_is_timed_on_the_module_clock() -> None:
    plan = parse_plan(transition_plan())
    clock = VirtualClock()
    start = plan.start_slg_rad()
    specs = [SimModuleSpec(m, start[m]) for m in plan.module_ids]
    clients, engines = virtual_clients(specs, clock, seed=1, reference=start)
    _freeze_at_a_connector(engines["m3"])
    result: Any = PlanExecutor(plan, clients, clock=clock).run()
    assert result.status.value == "succeeded", result.error
    events = [e.event for e in result.journal]
    assert events.index("lock_started") < events.index("locked")
