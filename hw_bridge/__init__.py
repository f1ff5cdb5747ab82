"""The hardware bridge: protocol codec, serial links, control loop and simulated devices.

Sans-I/O protocol (docs/protocol.md): :mod:`.framing` (COBS, CRC, frames),
:mod:`.codes` and :mod:`.messages` (types and payloads), :mod:`.vectors` (the
published test vectors), :mod:`.channel_map` (motors to relays and pins).

Host side: :mod:`.transport` (pyserial ports, in-process loopback, clocks),
:mod:`.link` (sessions, acknowledged commands, keep-alive), :mod:`.discovery`,
:mod:`.client` (calibrated readings, relay commands), :mod:`.calibration`,
:mod:`.hapid` (staging and relay decisions), :mod:`.control` (the multi-module loop),
:mod:`.connectors` (lock and release sequences), :mod:`.plan_input` and
:mod:`.execute` (plans with a journal), :mod:`.helix` (the paper's experiment).

The simulated Mega2560 (docs/simulated-device.md): :mod:`.sim`.
"""
