"""Simulated modules that run the real firmware image in simavr.

The harness (``firmware/sim/``, built by ``firmware/Makefile``) runs the ATmega2560
image at 16 MHz with UART0 on a pseudo-terminal and the module model of
docs/simulated-device.md around the chip. :func:`start_firmware_device` builds what
is missing, starts one harness process per module and returns once its port exists;
the host then talks to ``device.port`` exactly as to a Mega on USB (opening the port
resets the chip, as DTR does, and HELLO follows after the boot delay).

The harness reports on its stdout as JSON lines (``ready``, ``relays``, ``reset``,
``state``) and takes fault knobs on its stdin (``stuck I``, ``sensor_fail I:CODE``,
``sensor_ok I``, ``mux off``, ``stall I``, ``hang``, ...); :class:`FirmwareDevice`
keeps every event with its simulated time in nanoseconds.
"""

from __future__ import annotations

import contextlib
import fcntl
import json
import os
import re
import shutil
import subprocess
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from kinematics.constants import TABLE_I
from topology.errors import InputError, LinkError
from topology.units import rad_to_deg

from .channel_map import DEFAULT_CHANNEL_MAP_PATH, load_channel_map
from .sim.mechanics import MODEL_PARAMS_PATH

__all__ = [
    "FIRMWARE_DIR",
    "FirmwareBuild",
    "FirmwareDevice",
    "build_firmware",
    "start_firmware_device",
]

FIRMWARE_DIR = Path(__file__).resolve().parent.parent / "firmware"
_TOOLS = ("make", "avr-gcc", "avr-objcopy", "cc")
_READY_TIMEOUT_S = 10.0
_MODULE_ID = re.compile(r"[A-Za-z0-9_-]{1,16}")

Event = dict[str, Any]


@dataclass(frozen=True)
class FirmwareBuild:
    """Paths of one build: the AVR image, the harness and the host codec library."""

    build_dir: Path
    elf: Path
    harness: Path
    codec_library: Path


def _variant_map(channel_map: Path, unfitted: frozenset[int], out: Path) -> Path:
    """A copy of ``channel_map`` with the given motors marked absent, in ``out``."""
    cmap = load_channel_map(channel_map).with_unfitted(*sorted(unfitted))
    path = out / "channel_map.json"
    text = json.dumps(cmap.model_dump(mode="json"), indent=2) + "\n"
    if not path.is_file() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")  # unchanged text keeps make's timestamps
    return path


def build_firmware(
    *,
    channel_map: Path | None = None,
    unfitted: Sequence[int] = (),
    build_dir: Path | None = None,
    firmware_dir: Path = FIRMWARE_DIR,
) -> FirmwareBuild:
    """Build (or bring up to date) the image, the harness and the host codec.

    Runs ``make`` in ``firmware_dir``; a lock file serialises concurrent builds.
    ``channel_map`` (default: the host's default map) is compiled into the image;
    ``unfitted`` motor indices are marked absent in it first (a build of its own,
    under ``build/unfitted-...`` unless ``build_dir`` says otherwise).

    Raises:
        LinkError: the sources or the toolchain are missing, or the build failed
            (the message carries the compiler's last lines).
        ConfigurationError: the channel map is invalid (from ``load_channel_map``).
    """
    if not (firmware_dir / "Makefile").is_file():
        raise LinkError(f"no firmware sources at {firmware_dir} (a source checkout is needed)")
    missing = [tool for tool in _TOOLS if shutil.which(tool) is None]
    if missing:
        raise LinkError(
            f"cannot build the firmware: {', '.join(missing)} not installed "
            "(scripts/bootstrap --system installs the AVR toolchain and simavr)"
        )
    gone = frozenset(int(i) for i in unfitted)
    default_dir = firmware_dir / "build"
    if gone:
        default_dir = default_dir / ("unfitted-" + "-".join(str(i) for i in sorted(gone)))
    out = (build_dir or default_dir).resolve()
    out.mkdir(parents=True, exist_ok=True)
    cmap = (channel_map or DEFAULT_CHANNEL_MAP_PATH).resolve()
    if gone:
        cmap = _variant_map(cmap, gone, out)
    with open(out / ".build-lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        result = subprocess.run(
            [
                "make",
                "-s",
                "-C",
                str(firmware_dir),
                f"BUILD={out}",
                f"CHANNEL_MAP={cmap}",
                f"MODEL_PARAMS={MODEL_PARAMS_PATH}",
            ],
            capture_output=True,
            text=True,
            check=False,
        )
    if result.returncode != 0:
        tail = "\n".join((result.stdout + result.stderr).strip().splitlines()[-15:])
        raise LinkError(f"firmware build failed in {firmware_dir}:\n{tail}")
    return FirmwareBuild(
        build_dir=out,
        elf=out / "modur-fw.elf",
        harness=out / "modur-fw-sim",
        codec_library=out / "libmodur_fw_codec.so",
    )


class FirmwareDevice:
    """One harness process: the firmware image of one module in simavr.

    Use :func:`start_firmware_device` to create one. ``port`` is the pseudo-terminal
    the host opens; ``events`` holds every JSON event the harness printed.
    """

    def __init__(self, module_id: str, process: subprocess.Popen[str]) -> None:
        self.module_id = module_id
        self.events: list[Event] = []
        self._process = process
        self._cond = threading.Condition()
        self._reader = threading.Thread(target=self._read, name=f"fw-{module_id}", daemon=True)
        self._reader.start()
        ready = self.wait_for(lambda e: e.get("event") == "ready", timeout_s=_READY_TIMEOUT_S)
        if ready is None:
            self.close()
            raise LinkError(f"module {module_id}: the firmware simulator did not start")
        self.port: str = str(ready["pty"])

    def _read(self) -> None:
        assert self._process.stdout is not None
        for line in self._process.stdout:
            try:
                event = json.loads(line)
            except json.JSONDecodeError:
                continue
            with self._cond:
                self.events.append(event)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    @property
    def pid(self) -> int:
        """The harness process (a test or bench may pause it, as a busy machine does)."""
        return self._process.pid

    @property
    def running(self) -> bool:
        return self._process.poll() is None

    def wait_for(
        self, predicate: Callable[[Event], bool], *, timeout_s: float, start: int = 0
    ) -> Event | None:
        """The first event from index ``start`` on that satisfies ``predicate``, or None."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                for event in self.events[start:]:
                    if predicate(event):
                        return event
                left = deadline - time.monotonic()
                if left <= 0 or (not self.running and not self._reader.is_alive()):
                    return None
                self._cond.wait(left)

    def knob(self, command: str) -> None:
        """Send one harness command line (a fault knob, see the module docstring).

        Raises:
            LinkError: the harness has ended.
        """
        if self._process.stdin is None or not self.running:
            raise LinkError(f"module {self.module_id}: the firmware simulator is not running")
        try:
            self._process.stdin.write(command.strip() + "\n")
            self._process.stdin.flush()
        except (BrokenPipeError, OSError) as exc:
            raise LinkError(f"module {self.module_id}: simulator gone: {exc}") from exc

    def state(self, *, timeout_s: float = 2.0) -> Event:
        """The model's state now: simulated time, relays, drive and actual SLG angles (deg).

        Raises:
            LinkError: no answer from the harness.
        """
        with self._cond:
            start = len(self.events)
        self.knob("state")
        event = self.wait_for(lambda e: e.get("event") == "state", timeout_s=timeout_s, start=start)
        if event is None:
            raise LinkError(f"module {self.module_id}: the firmware simulator did not answer")
        return event

    def relay_events(self) -> list[Event]:
        with self._cond:
            return [e for e in self.events if e.get("event") == "relays"]

    def close(self) -> None:
        """End the harness (closing its stdin ends it; then SIGTERM, then SIGKILL)."""
        if self._process.stdin is not None:
            with contextlib.suppress(OSError):
                self._process.stdin.close()
        try:
            self._process.wait(timeout=2.0)
        except subprocess.TimeoutExpired:
            self._process.terminate()
            try:
                self._process.wait(timeout=2.0)
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait()
        self._reader.join(timeout=2.0)
        if self._process.stdout is not None:
            self._process.stdout.close()

    def __enter__(self) -> FirmwareDevice:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def start_firmware_device(
    module_id: str,
    *,
    start_slg_deg: Sequence[float] | None = None,
    locked: Sequence[int] = (),
    speed: float = 1.0,
    seed: int = 0,
    boot_delay_ms: int = 100,
    reset_on_open: bool = True,
    build: FirmwareBuild | None = None,
) -> FirmwareDevice:
    """Build if needed and start one simulated module on the real firmware image.

    Args:
        module_id: written to the simulated EEPROM; HELLO reports it.
        start_slg_deg: the six SLG drive angles at start (deg, order AB..CD); default
            the regular tetrahedron.
        locked: connectors (0..3 = A..D) whose hook starts locked.
        speed: simulated time per wall-clock time (1 = real time; 0 = unpaced).
        seed: the sensor noise generator's seed.
        boot_delay_ms: the bootloader's time after a DTR reset (port opened); a real
            Mega's takes about 1.5 s. Shorter than about 50 ms, HELLO can arrive before
            the host's open has flushed its input on a loaded machine.
        reset_on_open: reset the chip whenever the host opens the port, like a Mega.
        build: a build from :func:`build_firmware` (default: the default map's).

    Raises:
        InputError: a module id the EEPROM layout cannot hold (1..16 letters, digits,
            '_', '-').
        LinkError: the build failed or the harness did not come up.
    """
    if not _MODULE_ID.fullmatch(module_id):
        raise InputError(
            f"module id {module_id!r}: 1..16 ASCII letters, digits, '_' or '-' expected"
        )
    build = build or build_firmware()
    cmd = [str(build.harness), "--elf", str(build.elf), "--module-id", module_id]
    cmd += ["--speed", repr(float(speed)), "--seed", str(int(seed))]
    cmd += ["--boot-delay-ms", str(int(boot_delay_ms))]
    if start_slg_deg is not None:
        lo, hi = rad_to_deg(TABLE_I.delta_min_rad), rad_to_deg(TABLE_I.delta_max_rad)
        if len(start_slg_deg) != 6 or not all(lo <= float(a) <= hi for a in start_slg_deg):
            raise InputError(
                f"module {module_id}: start angles must be six values in {lo:g}..{hi:g} deg, "
                f"got {list(start_slg_deg)}"
            )
        cmd += ["--start-deg", ",".join(f"{float(a):.6f}" for a in start_slg_deg)]
    if locked:
        cmd += ["--locked", str(sum(1 << int(c) for c in set(locked)))]
    if not reset_on_open:
        cmd.append("--no-reset-on-open")
    process = subprocess.Popen(
        cmd,
        stdin=subprocess.PIPE,
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        bufsize=1,
        env={**os.environ, "SIMAVR_UART_XTERM": "0"},
    )
    return FirmwareDevice(module_id, process)
