"""A module whose clock falls behind the host's estimate of it: the segment placed by
the estimate ends past the module's horizon and is refused; it is placed again by a
fresh reading of that clock, and the motion goes on (no false failure)."""

from __future__ import annotations

from typing import Any

from hw_bridge.codes import MsgType
from hw_bridge.execute import PlanExecutor
from hw_bridge.framing import FrameDecoder
from hw_bridge.plan_input import parse_plan
from hw_bridge.sim.engine import SimEngine
from hw_bridge.sim.fleet import SimModuleSpec, virtual_clients
from hw_bridge.transport import VirtualClock
from tests.bridge_plans import rotation_plan

LAG_S = 0.4  # the module's clock stands still this long (a starved simulated chip)


def _lag_before_a_segment(engine: SimEngine, clock: VirtualClock, after_s: float) -> list[int]:
    """From the first SEGMENT that arrives after ``after_s`` on, the module's clock
    runs ``LAG_S`` behind: it stood still just before that segment came in. Returns
    the list the refusals of segments are counted in."""
    feed, poll = engine.feed, engine.poll
    lag, decoder, refused = [0.0], FrameDecoder(), [0]

    def lagging_feed(data: bytes, now: float) -> bytes:
        frames = decoder.feed(data)
        if not lag[0] and now > after_s and any(f.type == MsgType.SEGMENT for f in frames):
            lag[0] = LAG_S
        out = feed(data, now - lag[0])
        refused[0] += any(f.type == MsgType.NACK for f in FrameDecoder().feed(out))
        return out

    engine.feed = lagging_feed  # type: ignore[method-assign]
    engine.poll = lambda now: poll(now - lag[0])  # type: ignore[method-assign]
    return refused


def test_a_segment_refused_past_the_horizon_is_placed_again_and_the_run_succeeds() -> None:
    plan = parse_plan(rotation_plan(("m1",)))
    clock = VirtualClock()
    start = plan.start_slg_rad()
    clients, engines = virtual_clients(
        [SimModuleSpec("m1", start["m1"])], clock, seed=1, reference=start
    )
    refused = _lag_before_a_segment(engines["m1"], clock, after_s=clock.now() + 1.0)
    result: Any = PlanExecutor(plan, clients, clock=clock).run()
    assert refused[0] >= 1  # the lag did make the module refuse a segment
    assert result.status.value == "succeeded", result.error
