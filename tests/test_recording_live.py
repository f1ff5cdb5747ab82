"""The live view: a recording's channels served over the Foxglove WebSocket protocol,
read by a plain WebSocket client (RFC 6455 framing written out here)."""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
from pathlib import Path

from api.cli.cmd_serve import register as register_serve
from api.recording.live import LiveView
from api.recording.writer import McapRecording
from api.service.bridge_robot import _foxglove_address
from api.service.settings import ServiceSettings


class _Client:
    def __init__(self, port: int) -> None:
        self.sock = socket.create_connection(("127.0.0.1", port), timeout=10)
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall(
            (
                f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
                f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\n"
                "Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
            ).encode()
        )
        head = b""
        while b"\r\n\r\n" not in head:
            head += self.sock.recv(1)
        self.status = head.split(b"\r\n")[0]
        self._buf = head.split(b"\r\n\r\n", 1)[1]

    def _need(self, n: int) -> None:
        while len(self._buf) < n:
            data = self.sock.recv(65536)
            assert data, "the server closed the connection"
            self._buf += data

    def frame(self) -> tuple[int, bytes]:
        self._need(2)
        opcode, size, offset = self._buf[0] & 0x0F, self._buf[1] & 0x7F, 2
        if size == 126:
            self._need(4)
            size, offset = struct.unpack(">H", self._buf[2:4])[0], 4
        elif size == 127:
            self._need(10)
            size, offset = struct.unpack(">Q", self._buf[2:10])[0], 10
        self._need(offset + size)
        payload = self._buf[offset : offset + size]
        self._buf = self._buf[offset + size :]
        return opcode, payload

    def send_json(self, message: dict[str, object]) -> None:
        data = json.dumps(message).encode()
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(data))
        assert len(data) < 126
        self.sock.sendall(bytes([0x81, 0x80 | len(data)]) + mask + masked)


def test_a_recording_is_served_live_to_foxglove(tmp_path: Path) -> None:
    live = LiveView("127.0.0.1", 0)
    try:
        client = _Client(live.port)
        assert client.status == b"HTTP/1.1 101 Switching Protocols"
        opcode, info = client.frame()
        assert opcode == 1 and json.loads(info)["op"] == "serverInfo"
        rec = McapRecording(
            tmp_path / "run.mcap", metadata={"kind": "execution"}, live=live.channels
        )
        t_ns = 1_700_000_000 * 10**9
        rec.entry(t_ns, {"index": 0, "t_s": 0.0, "event": "started", "step": None})
        advertised: dict[str, int] = {}
        while "/journal/entries" not in advertised:
            opcode, data = client.frame()
            message = json.loads(data)
            assert message["op"] == "advertise"
            advertised.update({c["topic"]: c["id"] for c in message["channels"]})
        assert set(advertised) == {"/journal", "/journal/entries"}
        client.send_json(
            {
                "op": "subscribe",
                "subscriptions": [{"id": 7, "channelId": advertised["/journal/entries"]}],
            }
        )
        # once subscribed, the next entry arrives as message data: op 1, subscription,
        # log time, then the message (here JSON)
        for _ in range(50):
            rec.entry(t_ns + 1, {"index": 1, "t_s": 1e-9, "event": "lock_started", "step": 0})
            client.sock.settimeout(0.2)
            try:
                opcode, data = client.frame()
                break
            except TimeoutError:
                continue
        assert opcode == 2 and data[0] == 1
        subscription, log_time = struct.unpack("<IQ", data[1:13])
        assert subscription == 7 and log_time == t_ns + 1
        assert json.loads(data[13:])["event"] == "lock_started"
        rec.close()
        client.sock.close()
    finally:
        live.close()


def test_the_live_view_listens_on_loopback_unless_a_token_is_set(tmp_path: Path) -> None:
    import argparse

    parser = argparse.ArgumentParser()
    register_serve(parser.add_subparsers())
    args = parser.parse_args(["serve", "--foxglove-port", "8765"])
    assert args.foxglove_port == 8765
    base = ServiceSettings(db_path=tmp_path / "db.sqlite3", host="0.0.0.0", token="secret-token")
    assert _foxglove_address(base) is None
    assert _foxglove_address(base.with_(foxglove_port=8765)) == ("0.0.0.0", 8765)
    open_ = ServiceSettings(db_path=tmp_path / "db.sqlite3", foxglove_port=8765)
    assert _foxglove_address(open_) == ("127.0.0.1", 8765)
