"""The simulated Mega's firmware, sans I/O: exactly the behaviour docs/protocol.md specifies.

The firmware in C implements the same rules; these tests are the executable reading of
sections 3 (sequence window), 4 (messages) and 5 (dead-man).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

from hw_bridge.codes import (
    ConnectorAction,
    ConnectorPhase,
    Direction,
    Fault,
    NackReason,
    ResetCause,
)
from hw_bridge.framing import Frame, FrameDecoder, encode_frame
from hw_bridge.messages import (
    Ack,
    ClearFaults,
    ConnectorCommand,
    Drive,
    Event,
    Hello,
    Info,
    Message,
    Nack,
    Open,
    Ping,
    ReadState,
    SetId,
    State,
    Stop,
    decode_message,
    encode_message,
)
from hw_bridge.sim.engine import SimEngine
from hw_bridge.sim.mechanics import ModuleMechanics

VECTORS = json.loads((Path(__file__).parents[1] / "docs" / "protocol_vectors.json").read_text())
OFF = (Direction.OFF, 0)


class Device:
    """An engine plus a host-side decoder, on an explicit device clock."""

    def __init__(self, motor_mask: int = 0x3FF) -> None:
        self.engine = SimEngine("m1", ModuleMechanics(), motor_mask=motor_mask)
        self.decoder = FrameDecoder()
        self.t = 0.0
        self.unsolicited: list[Message] = []
        self.at(0.06)  # past the boot delay: HELLO sent

    def _decode(self, data: bytes) -> list[tuple[int, Message]]:
        out: list[tuple[int, Message]] = []
        for frame in self.decoder.feed(data):
            msg = decode_message(frame)
            if isinstance(msg, Hello | Event) and not isinstance(msg, Info):
                self.unsolicited.append(msg)
            else:
                out.append((frame.seq, msg))
        return out

    def at(self, t: float) -> list[tuple[int, Message]]:
        self.t = t
        return self._decode(self.engine.poll(t))

    def send(self, seq: int, message: Message, dt: float = 0.001) -> list[tuple[int, Message]]:
        self.t += dt
        return self._decode(self.engine.feed(encode_message(seq, message), self.t))

    def raw(self, wire: bytes, dt: float = 0.001) -> list[tuple[int, Message]]:
        self.t += dt
        return self._decode(self.engine.feed(wire, self.t))

    def one(self, seq: int, message: Message) -> Message:
        (reply,) = self.send(seq, message)
        assert reply[0] == seq
        return reply[1]


def drive(*entries: tuple[Direction, int]) -> Drive:
    return Drive(tuple(entries) + (OFF,) * (6 - len(entries)))


def test_hello_after_boot_names_id_cause_and_motors() -> None:
    dev = Device(motor_mask=0x3F7)
    (hello,) = dev.unsolicited
    assert isinstance(hello, Hello)
    assert (hello.module_id, hello.reset_cause, hello.motor_mask) == (
        "m1",
        ResetCause.POWER_ON,
        0x3F7,
    )


def test_bytes_during_boot_are_lost() -> None:
    engine = SimEngine("m1", ModuleMechanics(), now=0.0)
    assert engine.feed(encode_message(1, Ping()), 0.01) == b""
    assert engine.executed == []


def test_open_answers_info_and_every_command_is_acknowledged_once() -> None:
    dev = Device()
    assert isinstance(dev.one(7, Open()), Info)
    assert dev.one(8, Ping()) == Ack(0x02, Fault.NONE)
    assert isinstance(dev.one(9, ReadState()), State)


def test_duplicate_seq_gets_the_stored_reply_and_is_not_executed_again() -> None:
    dev = Device()
    dev.one(1, Open())
    first = dev.one(2, drive((Direction.EXTEND, 500)))
    again = dev.one(2, drive((Direction.EXTEND, 500)))
    assert first == again == Ack(0x11, Fault.NONE)
    assert [s for s, t in dev.engine.executed if t == 0x11] == [2]


def test_stale_seq_is_refused_without_executing() -> None:
    dev = Device()
    dev.one(100, Open())
    dev.one(101, Ping())
    reply = dev.one(90, drive((Direction.EXTEND, 500)))
    assert isinstance(reply, Nack) and reply.reason == NackReason.STALE_SEQ
    assert dev.engine.energised()[0] == 0
    assert dev.one(102, Ping()) == Ack(0x02, Fault.NONE)  # the window did not move


def test_window_wraps_around_255() -> None:
    dev = Device()
    dev.one(254, Open())
    assert dev.one(255, Ping()) == Ack(0x02)
    assert dev.one(0, Ping()) == Ack(0x02)
    assert isinstance(dev.one(200, Ping()), Nack)


def test_stop_runs_on_every_receipt_and_latches_estop() -> None:
    dev = Device()
    dev.one(1, Open())
    dev.one(2, drive((Direction.EXTEND, 1000)))
    assert dev.engine.energised()[0] == 1
    assert dev.one(3, Stop()) == Ack(0x10, Fault.ESTOP)
    assert dev.engine.energised() == [0] * 10
    # a stale STOP still stops (and is acknowledged), and a moving command is refused
    reply = dev.one(4, drive((Direction.EXTEND, 1000)))
    assert isinstance(reply, Nack) and reply.reason == NackReason.FAULT_LATCHED
    assert dev.one(1, Stop()) == Ack(0x10, Fault.ESTOP)
    assert dev.one(5, ClearFaults()) == Ack(0x04, Fault.NONE)
    assert dev.one(6, drive((Direction.EXTEND, 100))) == Ack(0x11)


def test_motor_stops_by_itself_at_its_duration() -> None:
    dev = Device()
    dev.one(1, Open())
    t0 = dev.t + 0.001
    dev.one(2, drive((Direction.CONTRACT, 2000), OFF, (Direction.EXTEND, 100)))
    for t in (0.05, 0.095):
        dev.at(t0 + t)
        dev.one(3 + int(t * 100), Ping())  # keep the dead-man fed
    assert dev.engine.energised()[:3] == [-1, 0, 1]
    dev.at(t0 + 0.110)
    assert dev.engine.energised()[:3] == [-1, 0, 0]


def test_reversal_keeps_both_relays_open_for_the_dead_time() -> None:
    dev = Device()
    dev.one(1, Open())
    dev.one(2, drive((Direction.EXTEND, 500)))
    dev.one(3, drive((Direction.CONTRACT, 500)))
    assert dev.engine.energised()[0] == 0
    dev.at(dev.t + 0.015)
    assert dev.engine.energised()[0] == 0
    dev.at(dev.t + 0.011)  # 20 ms dead time plus at most one 5 ms tick
    assert dev.engine.energised()[0] == -1


def test_deadman_opens_every_relay_after_the_horizon_and_latches() -> None:
    dev = Device()
    dev.one(1, Open())
    dev.one(2, drive(*[(Direction.EXTEND, 2000)] * 6))
    dev.one(3, ConnectorCommand(1, ConnectorAction.LOCK, 1500, 1000, 500))
    last = dev.t
    dev.at(last + 1.495)
    assert all(dev.engine.energised()[i] for i in (0, 5, 7))
    dev.at(last + 1.505)
    assert dev.engine.energised() == [0] * 10
    assert dev.engine.latched == Fault.DEADMAN
    assert dev.engine.phases()[1] == ConnectorPhase.ABORTED
    assert any(isinstance(m, Event) for m in dev.unsolicited)
    reply = dev.one(4, drive((Direction.EXTEND, 100)))
    assert isinstance(reply, Nack) and reply.reason == NackReason.FAULT_LATCHED
    assert dev.one(5, drive()) == Ack(0x11, Fault.DEADMAN)  # all-off is still accepted


def test_deadman_is_not_armed_before_the_first_frame() -> None:
    dev = Device()
    dev.at(5.0)
    assert dev.engine.latched == Fault.NONE


def test_invalid_frames_feed_nothing_and_get_no_reply() -> None:
    dev = Device()
    dev.one(1, Open())
    last = dev.t
    bad = VECTORS["invalid"][0]["wire_hex"]  # CRC flipped
    dev.at(last + 1.4)
    assert dev.raw(bytes.fromhex(bad)) == []
    dev.at(last + 1.51)
    assert dev.engine.latched == Fault.DEADMAN


@pytest.mark.parametrize(
    "case", [c for c in VECTORS["invalid"] if c["reply"]], ids=lambda c: c["name"]
)
def test_published_replies_to_invalid_commands(case: dict[str, Any]) -> None:
    dev = Device()
    dev.one(1, Open())
    (reply,) = dev.raw(bytes.fromhex(case["wire_hex"]))
    want = case["reply"]
    assert encode_message(reply[0], reply[1]).hex() == want["wire_hex"]


def test_unfitted_motor_is_refused() -> None:
    dev = Device(motor_mask=0x3FF & ~(1 << 3))
    dev.one(1, Open())
    bc = drive(OFF, OFF, OFF, (Direction.EXTEND, 100))
    reply = dev.one(2, bc)
    assert isinstance(reply, Nack) and reply.reason == NackReason.NO_MOTOR


def test_connector_lock_runs_its_phases_then_locks() -> None:
    dev = Device()
    dev.one(1, Open())
    t0 = dev.t + 0.001
    dev.one(2, ConnectorCommand(2, ConnectorAction.LOCK, 100, 100, 50))
    busy = dev.one(3, ConnectorCommand(2, ConnectorAction.RELEASE, 100))
    assert isinstance(busy, Nack) and busy.reason == NackReason.BUSY
    seen = []
    seq = 4
    for dt in (0.05, 0.15, 0.22, 0.26):
        dev.at(t0 + dt)
        reply = dev.one(seq, ReadState())
        seq += 1
        assert isinstance(reply, State)
        seen.append(reply.phases[2])
    assert seen == [
        ConnectorPhase.THRUST,
        ConnectorPhase.ROTATE,
        ConnectorPhase.HOLD,
        ConnectorPhase.LOCKED,
    ]
    assert dev.engine.energised()[8] == 0


def test_set_id_changes_the_next_info() -> None:
    dev = Device()
    dev.one(1, Open())
    assert dev.one(2, SetId("arm-3")) == Ack(0x05)
    info = dev.one(3, Open())
    assert isinstance(info, Info) and info.module_id == "arm-3"


def test_version_1_frame_is_refused_in_version_2() -> None:
    dev = Device()
    wire = encode_frame(Frame(seq=5, type=0x02, version=1))
    (reply,) = dev.raw(wire)
    assert isinstance(reply[1], Nack) and reply[1].reason == NackReason.VERSION
