"""The firmware image's own SLG loop in simavr: streamed segments and the queue-dry
stop, burst-read encoders without torn values, spike rejection, a stuck encoder, and
200 back-to-back frames without a watchdog reset. Device-side times come from the
harness's events (simulated nanoseconds)."""

from __future__ import annotations

import time

import pytest

from hw_bridge.codes import Fault, NackReason, SensorStatus
from hw_bridge.firmware_sim import FirmwareDevice
from hw_bridge.framing import Frame, encode_frame
from hw_bridge.link import Link
from hw_bridge.messages import Ack, Direction, Drive, Nack, Ping, ReadState, Segment, State
from hw_bridge.sim.tracker import wrap_counts

pytestmark = pytest.mark.firmware
OFF = (Direction.OFF, 0)


def _state(link: Link) -> State:
    state = link.request(ReadState())
    assert isinstance(state, State)
    return state


def _stream(link: Link, state: State, target: tuple[int, ...], mask: int, ms: int) -> int:
    """Segments of 200 ms from 50 ms on, ``ms`` in all; returns the last t1 (device ms)."""
    t = state.uptime_ms + 50
    for k in range(ms // 200):
        reply = link.request(Segment(k + 1, t, t + 200, mask, target))
        assert isinstance(reply, Ack), reply
        t += 200
    return t


def _to_device_ms(device: FirmwareDevice, t_ns: int) -> float:
    """Harness time to the chip's clock: it counts from the last reset."""
    resets = [e for e in device.events if e.get("event") == "reset" and e["t_ns"] <= t_ns]
    return (t_ns - resets[-1]["t_ns"]) / 1e6


def test_streamed_segments_move_the_slg_and_the_queue_running_dry_stops_it(
    device: FirmwareDevice, link: Link
) -> None:
    state = _state(link)
    target = tuple((s.raw + (150 if i == 1 else 0)) % 4096 for i, s in enumerate(state.sensors))
    t1 = _stream(link, state, target, 0b10, 1000)
    while _state(link).queued:
        time.sleep(0.1)
    time.sleep(0.1)
    on = [e for e in device.relay_events() if e["on"] & 0b10]
    assert on, "the tracker never drove SLG_AC"
    first_on = _to_device_ms(device, on[0]["t_ns"])
    assert first_on >= state.uptime_ms + 50 - 1  # not before its window
    off = next(e for e in device.relay_events() if e["t_ns"] > on[-1]["t_ns"])
    assert off["on"] == 0 and _to_device_ms(device, off["t_ns"]) <= t1 + 50
    after = _state(link)
    assert after.queued == 0 and after.faults == Fault.NONE and after.loops > 0
    moved = wrap_counts(after.sensors[1].raw - state.sensors[1].raw)
    assert 80 < moved <= 155  # 12 deg/s for about 0.95 s is 130 counts; no overshoot


def test_burst_reads_are_never_torn_while_an_slg_moves(link: Link) -> None:
    before = _state(link)
    link.request(Drive(((Direction.CONTRACT, 2000),) + (OFF,) * 5))
    raws = []
    for _ in range(60):
        state = _state(link)
        assert state.sensors[0].status == SensorStatus.OK
        raws.append(state.sensors[0].raw)
        time.sleep(0.03)
    # crossing a multiple of 256 counts (796 down to about 570) tears a byte-wise read
    assert any(r < 768 for r in raws) and raws[0] > 768
    assert _state(link).rejected == before.rejected  # no implausible reading at all


def test_spikes_are_rejected_and_never_drive_the_wrong_way(
    device: FirmwareDevice, link: Link
) -> None:
    device.knob("spike 0.05")
    state = _state(link)
    target = tuple((s.raw + (100 if i == 2 else 0)) % 4096 for i, s in enumerate(state.sensors))
    _stream(link, state, target, 0b100, 1400)
    while _state(link).queued:
        time.sleep(0.1)
    after = _state(link)
    assert after.faults == Fault.NONE and after.rejected > 0
    assert abs(wrap_counts(after.sensors[2].raw - target[2])) <= 6
    reversed_ = [e for e in device.relay_events() if e["reverse"] & 0b100]
    assert reversed_ == []  # only ever towards the target (extend)


def test_a_stuck_encoder_is_caught_within_200_ms_and_2_5_degrees(
    device: FirmwareDevice, link: Link
) -> None:
    state = _state(link)
    target = tuple((s.raw + (170 if i == 3 else 0)) % 4096 for i, s in enumerate(state.sensors))
    _stream(link, state, target, 0b1000, 1400)
    time.sleep(0.4)
    stuck = device.state()
    device.knob("stuck 3")
    deadline = time.monotonic() + 3
    while not _state(link).faults and time.monotonic() < deadline:
        time.sleep(0.05)
    after = _state(link)
    assert after.faults == Fault.STALL and after.fault_slg == 3 and after.queued == 0
    off = next(e for e in device.relay_events() if e["t_ns"] > stuck["t_ns"] and e["on"] == 0)
    final = device.state()
    caught_ms = (off["t_ns"] - stuck["t_ns"]) / 1e6
    travel = final["drive_deg"][3] - stuck["drive_deg"][3]
    assert caught_ms <= 200 and travel <= 2.5, (caught_ms, travel)
    refused = link.request(Segment(99, after.uptime_ms + 100, after.uptime_ms + 200, 8, target))
    assert isinstance(refused, Nack) and refused.reason == NackReason.FAULT_LATCHED


def test_200_back_to_back_frames_cause_no_watchdog_reset(
    device: FirmwareDevice, link: Link
) -> None:
    first = link.stats.sent[-1][0]
    burst = b"".join(encode_frame(Frame(seq=(first + 1 + k) & 0xFF, type=0x03)) for k in range(200))
    link.transport.write(burst)
    time.sleep(1.5)
    link.transport.read(0.2)  # the replies, not needed one by one
    assert [e for e in device.events if e.get("event") == "reset"][-1]["cause"] != 8
    link._seq = (first + 200) & 0xFF  # the burst used the link's next numbers
    assert isinstance(link.request(Ping()), Ack)
    state = _state(link)
    assert state.uptime_ms > 1500  # no reset since the session started


def test_the_control_passes_keep_100_hz_while_frames_arrive_back_to_back(link: Link) -> None:
    """The 100 Hz tracker is on a fixed grid of the module's clock: a pass that starts a
    tick late because a READ_STATE (six sensor reads) was being answered does not push
    the next one back, so the count over a window is the window's length over 10 ms
    (one pass less at most: STATE's clock is whole ms). Drifting by those late starts,
    the count fell 4 % short here (288 passes in 3003 ms)."""
    first = _state(link)
    target = tuple((s.raw + 5) % 4096 for s in first.sensors)
    t_next, k, last, passes = first.uptime_ms + 20, 0, first, 0
    while last.uptime_ms < first.uptime_ms + 3000:  # frames back to back, six SLGs tracked
        if t_next < last.uptime_ms + 1000:  # kept queued ahead; a stalled host skips ahead
            t_next, k = max(t_next, last.uptime_ms + 20), k + 1
            reply = link.request(Segment(k, t_next, t_next + 200, 0x3F, target))
            late = isinstance(reply, Nack) and reply.reason == NackReason.LATE
            assert isinstance(reply, Ack) or late, reply
            t_next += 200
        reply = _state(link)
        passes += (reply.loops - last.loops) & 0xFFFF
        last = reply
    assert last.faults == Fault.NONE
    window_ms = last.uptime_ms - first.uptime_ms
    assert passes >= window_ms // 10 - 1, (passes, window_ms)
