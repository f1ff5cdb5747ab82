"""Figures of the module firmware: flash and RAM use, command round trips through
simavr (against the Python simulated device as the baseline), and the dead-man's
measured delay in simulated time.

Usage: .venv/bin/python bench/bench_firmware.py [--repeats N] [--trials N]
Prints medians of several runs; the numbers go into docs/benchmarks.md ("Firmware").
"""

from __future__ import annotations

import argparse
import re
import statistics
import subprocess
import time
from collections.abc import Callable

from hw_bridge.firmware_sim import build_firmware, start_firmware_device
from hw_bridge.link import Link
from hw_bridge.messages import Direction, Drive, Message, Ping, ReadState
from hw_bridge.sim.fleet import SimModuleSpec, start_sim_server
from hw_bridge.transport import SerialTransport

FLASH_BYTES = 256 * 1024
SRAM_BYTES = 8 * 1024


def sizes(elf: str) -> tuple[int, int]:
    """(flash, static RAM) bytes of the image, from avr-size's section table."""
    out = subprocess.run(["avr-size", "-A", elf], capture_output=True, text=True, check=True)
    sec = {m[0]: int(m[1]) for m in re.findall(r"^\.(\w+)\s+(\d+)", out.stdout, re.MULTILINE)}
    data = sec.get("data", 0)
    return sec["text"] + data, data + sec.get("bss", 0) + sec.get("noinit", 0)


def round_trips_ms(link: Link, make: Callable[[], Message], n: int) -> list[float]:
    times = []
    for _ in range(n):
        t0 = time.perf_counter()
        link.request(make())
        times.append((time.perf_counter() - t0) * 1e3)
    return times


def python_device_round_trips(n: int) -> tuple[float, float]:
    server = start_sim_server([SimModuleSpec("py1")])
    try:
        port = server.modules["py1"].port
        assert port is not None
        link = Link(SerialTransport(port))
        link.open()
        ping = statistics.median(round_trips_ms(link, Ping, n))
        state = statistics.median(round_trips_ms(link, ReadState, n))
        link.close()
    finally:
        server.stop()
    return ping, state


def deadman_delays_ms(trials: int) -> list[float]:
    """Simulated ms from the last byte the host sent to every relay open."""
    delays = []
    for _ in range(trials):
        with start_firmware_device("bench") as device:
            link = Link(SerialTransport(device.port))
            link.open()
            link.request(Drive(((Direction.EXTEND, 2000), *[(Direction.OFF, 0)] * 5)))
            link.request(Ping())
            off = device.wait_for(
                lambda e: e.get("event") == "relays" and e["on"] == 0, timeout_s=4.0
            )
            link.close()
        assert off is not None
        delays.append((off["t_ns"] - off["last_rx_ns"]) / 1e6)
    return delays


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300, help="round trips per kind")
    parser.add_argument("--trials", type=int, default=7, help="dead-man trials")
    args = parser.parse_args()

    build = build_firmware()
    flash, ram = sizes(str(build.elf))
    print(f"flash {flash} B ({100 * flash / FLASH_BYTES:.1f} % of 256 KiB)")
    print(f"static RAM {ram} B ({100 * ram / SRAM_BYTES:.1f} % of 8 KiB)")

    py_ping, py_state = python_device_round_trips(args.repeats)
    for name, make, py in (("PING", Ping, py_ping), ("READ_STATE", ReadState, py_state)):
        with start_firmware_device("bench", build=build) as device:
            link = Link(SerialTransport(device.port))
            link.open()
            fw = round_trips_ms(link, make, args.repeats)
            latency = device.state()["reply_latency_us"]  # simulated, on the chip's pins
            link.close()
        med = statistics.median(fw)
        p95 = sorted(fw)[int(0.95 * len(fw))]
        print(
            f"{name} round trip through simavr: median {med:.2f} ms, p95 {p95:.2f} ms "
            f"(Python device {py:.2f} ms, ratio {med / py:.1f}); on the chip, delimiter to "
            f"first reply byte: mean {latency['mean']:.0f} us, max {latency['max']:.0f} us"
        )
    delays = deadman_delays_ms(args.trials)
    print(
        f"dead-man delay (simulated): median {statistics.median(delays):.2f} ms, "
        f"min {min(delays):.2f}, max {max(delays):.2f} over {len(delays)} trials"
    )


if __name__ == "__main__":
    main()
