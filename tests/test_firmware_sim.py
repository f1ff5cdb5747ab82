"""The real firmware image in simavr, driven by the host bridge over a pseudo-terminal.

Each test starts the harness (``firmware/sim``) on the AVR image built from
``firmware/``, opens its port with the bridge's own transport and link, and checks
what the protocol promises. Times measured on the device side are simulated time
from the harness's events (nanoseconds), so they do not depend on the host's load.
"""

from __future__ import annotations

import itertools
import json
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from hw_bridge.codes import ConnectorPhase, Fault, NackReason, ResetCause, SensorStatus
from hw_bridge.firmware_sim import FirmwareDevice
from hw_bridge.framing import Frame, FrameDecoder, encode_frame
from hw_bridge.link import Link
from hw_bridge.messages import (
    Ack,
    ClearFaults,
    ConnectorAction,
    ConnectorCommand,
    Direction,
    Drive,
    Event,
    Hello,
    Info,
    Nack,
    Open,
    Ping,
    ReadState,
    State,
    Stop,
    decode_message,
)
from hw_bridge.sim.mechanics import MechanicsParams
from hw_bridge.transport import SerialTransport
from topology.errors import DeviceRebooted

pytestmark = pytest.mark.firmware

VECTORS: dict[str, Any] = json.loads(
    (Path(__file__).resolve().parents[1] / "docs" / "protocol_vectors.json").read_text()
)
OFF = (Direction.OFF, 0)
LSB_DEG = 360.0 / 4096.0
#: The module model's tick (firmware/sim/module_model.h): it samples the relays once a tick.
MODEL_TICK_S = 0.005


class RawPort:
    """The port without a Link: exact bytes out, decoded frames in."""

    def __init__(self, device: FirmwareDevice) -> None:
        self.transport = SerialTransport(device.port)
        self.decoder = FrameDecoder()
        # Opening resets the chip; its HELLO follows the boot delay. On a loaded
        # machine the HELLO can land before pyserial's open flushes the input, which
        # is why the host's session start does not depend on it either.
        for hello in self.frames(0.5, want=1):
            assert isinstance(decode_message(hello), Hello)

    def send(self, wire: bytes) -> None:
        self.transport.write(wire)

    def frames(self, timeout_s: float, *, want: int | None = None) -> list[Frame]:
        got: list[Frame] = []
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline and (want is None or len(got) < want):
            data = self.transport.read(0.02)
            got += self.decoder.feed(data) if data else []
        return got

    def command(self, seq: int, message: Any) -> Frame:
        """Send one command and return the frame that answers it (same seq, not
        unsolicited: a late HELLO or an EVENT is skipped, as the host's link does)."""
        self.send(encode_frame(Frame(seq=seq, type=int(message.TYPE), payload=message.pack())))
        deadline = time.monotonic() + 2.0  # room for a loaded host
        while time.monotonic() < deadline:
            for frame in self.frames(0.05):
                if frame.seq == seq and frame.type not in (0x82, 0x85):
                    return frame
        raise AssertionError(f"no reply to {message!r} (seq {seq})")


def keep_alive(link: Link, seconds: float) -> None:
    """Ping every 50 ms (the protocol asks for 100 ms; half leaves room on a busy host)."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        time.sleep(0.05)
        link.request(Ping())


def drive(slg: int, direction: Direction, ms: int) -> Drive:
    return Drive(tuple((direction, ms) if i == slg else OFF for i in range(6)))


def expected_raw(deg: float, slg: int) -> float:
    offset = 40.0 + (0.8, -0.5, 0.3, -0.9, 0.6, -0.2)[slg]
    return (deg - offset) / LSB_DEG


def test_hello_on_port_open_then_session(device: FirmwareDevice, link: Link) -> None:
    assert link.hello is not None
    assert link.hello.module_id == "m7"
    assert link.hello.reset_cause == ResetCause.EXTERNAL  # opening the port is a DTR reset
    assert link.hello.motor_mask == 0x3FF
    assert link.hello.firmware == (2, 0, 0)
    assert isinstance(link.request(Ping()), Ack)


def test_read_state_reports_the_model_angles(device: FirmwareDevice, link: Link) -> None:
    state = link.request(ReadState())
    assert isinstance(state, State)
    model = device.state()
    for k, reading in enumerate(state.sensors):
        assert reading.status == SensorStatus.OK
        assert abs(reading.raw - expected_raw(model["drive_deg"][k], k)) < 5  # 1 LSB noise
    assert state.motors_on == 0 and state.faults == Fault.NONE
    assert state.phases == (ConnectorPhase.IDLE,) * 4


def test_drive_runs_for_its_duration_and_moves_the_slg(device: FirmwareDevice, link: Link) -> None:
    before = device.state()["drive_deg"][1]
    assert isinstance(link.request(drive(1, Direction.CONTRACT, 300)), Ack)
    keep_alive(link, 0.45)
    on, off = device.relay_events()[:2]
    assert on["on"] == 0b10 and on["reverse"] == 0b10
    assert on["t_ns"] - on["last_rx_ns"] < 5e6  # relays close within 5 ms of the frame
    assert off["on"] == 0
    assert abs((off["t_ns"] - on["t_ns"]) / 1e6 - 300) < 3
    moved = before - device.state()["drive_deg"][1]
    rate_deg_s = np.degrees(MechanicsParams().slg_rate_rad_s)  # the one table's, 12 deg/s
    assert abs(moved - rate_deg_s * 0.3) < 0.1  # for 0.3 s


def test_duplicate_is_answered_again_but_not_executed(device: FirmwareDevice) -> None:
    port = RawPort(device)
    assert decode_message(port.command(40, Open())) is not None
    lock = ConnectorCommand(connector=1, action=ConnectorAction.LOCK, t1_ms=200)
    wire = encode_frame(Frame(seq=41, type=int(lock.TYPE), payload=lock.pack()))
    port.send(wire)
    port.send(wire)  # a retransmission: executed a second time it would be BUSY
    first, second = port.frames(0.5, want=2)
    assert first == second and isinstance(decode_message(first), Ack)
    stale = decode_message(port.command(30, Ping()))
    assert isinstance(stale, Nack) and stale.reason == NackReason.STALE_SEQ
    busy = decode_message(port.command(42, lock))
    assert isinstance(busy, Nack) and busy.reason == NackReason.BUSY


def test_deadman_opens_relays_after_the_horizon_and_latches(
    device: FirmwareDevice, link: Link
) -> None:
    link.request(drive(0, Direction.EXTEND, 2000))
    link.request(Ping())  # the host's last word
    off = device.wait_for(
        lambda e: e.get("event") == "relays" and e["on"] == 0, timeout_s=5.0, start=0
    )
    time.sleep(0.1)
    off = device.relay_events()[-1]
    assert off["on"] == 0
    # From the last byte handed to the chip's UART; the protocol allows 1500..1510 ms.
    delay_ms = (off["t_ns"] - off["last_rx_ns"]) / 1e6
    assert 1500.0 < delay_ms <= 1502.0
    refused = link.request(drive(0, Direction.EXTEND, 100))
    assert [e.code for e in link.stats.events] == [1]  # EVENT(DEADMAN_TRIPPED)
    assert isinstance(refused, Nack) and refused.reason == NackReason.FAULT_LATCHED
    assert isinstance(link.request(drive(0, Direction.OFF, 0)), Ack)  # all-off still works
    cleared = link.request(ClearFaults(Fault.DEADMAN))
    assert isinstance(cleared, Ack) and cleared.faults == Fault.NONE
    assert isinstance(link.request(drive(0, Direction.EXTEND, 50)), Ack)


def test_deadman_stays_quiet_for_a_device_nobody_talks_to(device: FirmwareDevice) -> None:
    time.sleep(0.35)
    port = RawPort(device)  # opening resets; nothing was armed before
    reply = decode_message(port.command(1, Ping()))
    assert isinstance(reply, Ack) and reply.faults == Fault.NONE


def test_garbage_and_corrupted_frames_get_no_reply(device: FirmwareDevice) -> None:
    port = RawPort(device)
    port.command(8, Open())
    stream = VECTORS["stream"]
    port.send(bytes.fromhex(stream["wire_hex"]))
    replies = port.frames(0.3, want=2)
    assert [(f.seq, f.type) for f in replies] == [(20, 0x80), (21, 0x84)]
    for case in VECTORS["invalid"]:
        # Window at 8 and no latched fault whatever the host's pace: the vectors' seqs
        # 9.. are then new and their replies carry faults = 0.
        port.command(7, Open())
        port.command(8, ClearFaults(Fault.DEADMAN | Fault.ESTOP))
        port.send(bytes.fromhex(case["wire_hex"]))
        # The dead-man may trip meanwhile (broken frames do not feed it): not a reply.
        # An expected reply is waited for (a loaded host runs the simulator late); an
        # absent one is looked for during 0.1 s.
        want = [] if case["reply"] is None else [bytes.fromhex(case["reply"]["wire_hex"])]
        wait = port.frames(2.0, want=len(want)) if want else port.frames(0.1)
        got = [f for f in wait if f.type != 0x85]
        assert [encode_frame(f) for f in got] == want, case["name"]


def test_corrupted_frames_do_not_feed_the_deadman(device: FirmwareDevice) -> None:
    port = RawPort(device)
    port.command(1, Open())
    good = encode_frame(Frame(seq=2, type=0x02, payload=b""))
    bad = good[:3] + bytes([good[3] ^ 0x01]) + good[4:]
    for _ in range(30):  # 1.5 s of broken pings
        port.send(bad)
        time.sleep(0.05)
    (event,) = port.frames(1.0, want=1)
    message = decode_message(event)
    assert isinstance(message, Event) and message.faults == Fault.DEADMAN


def test_sensor_failures_are_reported_per_channel(device: FirmwareDevice, link: Link) -> None:
    device.knob("sensor_fail 2:2")
    device.knob("sensor_fail 4:3")
    device.knob("sensor_fail 5:4")
    state = link.request(ReadState())
    assert isinstance(state, State)
    status = [s.status for s in state.sensors]
    assert status == [0, 0, SensorStatus.SENSOR_NACK, 0, SensorStatus.NO_MAGNET, 5 - 1]
    assert [s.raw == 0xFFFF for s in state.sensors] == [False, False, True, False, True, True]
    device.knob("mux off")  # nothing answers on the bus at all
    state = link.request(ReadState())
    assert isinstance(state, State)
    assert all(s.status == SensorStatus.MUX_NACK and s.raw == 0xFFFF for s in state.sensors)


def test_a_hung_bus_times_out_within_the_reply_budget(device: FirmwareDevice, link: Link) -> None:
    device.knob("bus_hang")
    state = link.request(ReadState())
    assert isinstance(state, State)
    assert all(s.status == SensorStatus.MUX_NACK and s.raw == 0xFFFF for s in state.sensors)
    # Two transactions give up after 0.5 ms each, then the bus counts as hung: the
    # reply starts well within the protocol's 5 ms.
    assert device.state()["reply_latency_us"]["max"] < 3000
    device.knob("bus_ok")
    state = link.request(ReadState())
    assert isinstance(state, State)
    assert all(s.status == SensorStatus.OK for s in state.sensors)  # the bus recovers


def test_a_stuck_sensor_reads_ok_but_frozen(device: FirmwareDevice, link: Link) -> None:
    device.knob("stuck 3")
    link.request(drive(3, Direction.EXTEND, 400))
    keep_alive(link, 0.5)
    state = link.request(ReadState())
    assert isinstance(state, State)
    model = device.state()["drive_deg"]
    moved = np.degrees(MechanicsParams().slg_rate_rad_s) * 0.4  # 4.8 deg at 12 deg/s
    assert abs(state.sensors[3].raw - expected_raw(109.4712, 3)) < 5  # not the deg it moved
    assert abs(model[3] - (109.4712 + moved)) < 0.1


def test_connector_lock_runs_its_phases_and_locks_the_hook(
    device: FirmwareDevice, link: Link
) -> None:
    # 2.0 s of forward running in all: the hook's full travel (the one table's)
    assert MechanicsParams().hook_lock_s == 2.0
    lock = ConnectorCommand(2, ConnectorAction.LOCK, t1_ms=1000, t2_ms=700, t3_ms=300)
    order = [ConnectorPhase.THRUST, ConnectorPhase.ROTATE, ConnectorPhase.HOLD]
    ends_ms = [1000, 1700, 2000]  # each phase's end from the command, on the chip's clock
    before = link.request(ReadState())
    link.request(lock)
    samples: list[tuple[int, ConnectorPhase]] = []
    deadline = time.monotonic() + 15.0
    while time.monotonic() < deadline and (not samples or samples[-1][1] != ConnectorPhase.LOCKED):
        time.sleep(0.03)
        state = link.request(ReadState())
        assert isinstance(state, State) and isinstance(before, State)
        samples.append((state.uptime_ms, state.phases[2]))
    # The command arrived between the two readings around it: each sample's phase is
    # the one its time on the chip's clock allows (+-2 ms), whatever the host's load.
    early, late = before.uptime_ms, samples[0][0]
    for uptime, phase in samples:
        allowed = {
            p
            for p, start, end in zip(order, [0, *ends_ms], ends_ms, strict=False)
            if uptime - late - 2 < end and uptime - early + 2 >= start
        }
        if uptime - early + 2 >= ends_ms[-1]:
            allowed.add(ConnectorPhase.LOCKED)
        assert phase in allowed, (uptime - early, uptime - late, phase)
    seen = [p for i, (_, p) in enumerate(samples) if i == 0 or p != samples[i - 1][1]]
    assert seen[0] == ConnectorPhase.THRUST and seen[-1] == ConnectorPhase.LOCKED
    gaps = [b[0] - a[0] for a, b in itertools.pairwise(samples)]
    if max(gaps) < 300:  # polled often enough on the chip's clock to see every phase
        assert seen == [*order, ConnectorPhase.LOCKED]
    # the module model samples the relays once per 5 ms tick (MODEL_TICK_S), so 2.000 s
    # of forward running is 399 or 400 ticks of it, as the command falls on its grid
    one_tick = MODEL_TICK_S / MechanicsParams().hook_lock_s
    assert device.state()["hooks"][2] == pytest.approx(1.0, abs=one_tick + 1e-6)
    on, off = [e for e in device.relay_events() if e["on"] & (1 << 8) or e["on"] == 0][:2]
    assert abs((off["t_ns"] - on["t_ns"]) / 1e6 - 2000) < 3


def test_stop_opens_everything_and_latches_estop(device: FirmwareDevice, link: Link) -> None:
    link.request(drive(5, Direction.EXTEND, 1500))
    link.request(ConnectorCommand(0, ConnectorAction.RELEASE, t1_ms=800))
    reply = link.request(Stop())
    assert isinstance(reply, Ack) and reply.faults == Fault.ESTOP
    state = link.request(ReadState())
    assert isinstance(state, State)
    assert state.motors_on == 0 and state.phases[0] == ConnectorPhase.ABORTED
    assert device.relay_events()[-1]["on"] == 0


def test_watchdog_resets_a_hung_loop(device: FirmwareDevice, link: Link) -> None:
    link.request(drive(2, Direction.EXTEND, 1000))
    start_ns = device.state()["t_ns"]
    device.knob("hang")
    with pytest.raises(DeviceRebooted):
        for _ in range(10):
            time.sleep(0.05)
            link.request(Ping())
    reset = device.wait_for(lambda e: e.get("event") == "reset" and e["cause"] == 8, timeout_s=1)
    assert reset is not None and (reset["t_ns"] - start_ns) / 1e6 < 100  # WDTO_60MS
    # pins released by the reset: the last relay event is "all off" (awaited: the
    # harness's events reach the test through a reader that may be behind under load)
    deadline = time.monotonic() + 2.0
    while device.relay_events()[-1]["on"] != 0 and time.monotonic() < deadline:
        time.sleep(0.01)
    assert device.relay_events()[-1]["on"] == 0, device.relay_events()[-3:]
    hello = link.open()
    assert isinstance(hello, Info | Hello)


def test_info_answers_open_with_any_seq(device: FirmwareDevice) -> None:
    port = RawPort(device)
    for seq in (200, 3):  # a window reset backwards
        info = decode_message(port.command(seq, Open()))
        assert isinstance(info, Info) and info.module_id == "m7"
