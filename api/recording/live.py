"""The recording's channels served live over the Foxglove WebSocket protocol.

``modur serve --foxglove-port P`` starts a :class:`LiveView` in the bridge's process:
the SDK's WebSocket server on its own Foxglove context, and one persistent set of
channels on it (:class:`~api.recording.writer.ChannelSet`). Every execution's recorder
writes each message to its file and to these channels, so Foxglove connected to
``ws://HOST:P`` shows the same topics as the recordings while an execution runs.

The protocol has no authentication, and the view only publishes (it advertises no
services and takes no parameters): it listens on loopback unless the service has a
token, and then on the service's own address.
"""

from __future__ import annotations

import foxglove

from api.recording.writer import ChannelSet

__all__ = ["LiveView"]


class LiveView:
    """A WebSocket server for Foxglove on ``host``:``port`` (0: any free port).

    Raises:
        OSError: the port cannot be bound.
    """

    def __init__(self, host: str, port: int) -> None:
        context = foxglove.Context()
        try:
            self._server = foxglove.start_server(
                name="MODUR", host=host, port=port, context=context
            )
        except Exception as exc:  # the SDK's own error types
            raise OSError(f"cannot serve Foxglove on {host}:{port}: {exc}") from exc
        self.host = host
        self.channels = ChannelSet(context)

    @property
    def port(self) -> int:
        return int(self._server.port)

    def close(self) -> None:
        self.channels.close()
        self._server.stop()
