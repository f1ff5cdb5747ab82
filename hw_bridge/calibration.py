"""Calibrating a module's sensors (eq. 7) and storing the offsets.

The offset ``2 alpha`` of each SLG is measured at a known reference shape (a jig, or
a state the robot is known to be in): ``offset = reference - mean(delta_s)``. The
unfold error ``delta_e`` is not calibrated: it depends on the load, and
:func:`kinematics.calibration.estimate_unfold_error` estimates it from the redundant
sixth angle at run time.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import numpy.typing as npt

from kinematics.calibration import SlgCalibration
from kinematics.constants import SLG_NAMES
from topology.errors import ConfigurationFormatError
from topology.units import deg_to_rad, rad_to_deg

from .client import ModuleClient

__all__ = ["calibrate", "load_calibrations", "save_calibrations"]

_FORMAT = "modur-calibration"


def calibrate(
    client: ModuleClient, reference_slg_rad: npt.ArrayLike, *, samples: int = 20
) -> SlgCalibration:
    """Offsets from ``samples`` readings taken while the module holds the reference.

    Raises:
        SensorFault: a sensor failed during the readings.
    """
    nominal = client.calibration
    sensed = []
    for _ in range(samples):
        reading = client.read()
        reading.require_sensors(range(6))
        sensed.append(nominal.sensed_from_actual(reading.slg_rad))
    mean = np.mean(np.asarray(sensed), axis=0)
    calibration = SlgCalibration.from_reference(mean, reference_slg_rad)
    client.calibration = calibration
    return calibration


def save_calibrations(path: Path | str, calibrations: dict[str, SlgCalibration]) -> None:
    """Write ``{"format", "version", "modules": {id: {"offset_deg": {AB: .., ...}}}}``."""
    doc = {
        "format": _FORMAT,
        "version": 1,
        "modules": {
            mid: {
                "offset_deg": {
                    n: round(float(rad_to_deg(o)), 4)
                    for n, o in zip(SLG_NAMES, cal.offset_rad, strict=True)
                }
            }
            for mid, cal in calibrations.items()
        },
    }
    Path(path).write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")


def load_calibrations(path: Path | str) -> dict[str, SlgCalibration]:
    """Read a calibration file written by :func:`save_calibrations`.

    Raises:
        ConfigurationFormatError: unreadable, or a field missing (the JSON path named).
    """
    file = Path(path)
    try:
        doc = json.loads(file.read_text(encoding="utf-8"))
    except (OSError, json.JSONDecodeError) as exc:
        raise ConfigurationFormatError(f"{file}: cannot read calibration: {exc}") from exc
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT or doc.get("version") != 1:
        raise ConfigurationFormatError(f"{file}: not a {_FORMAT} version 1 document")
    out: dict[str, SlgCalibration] = {}
    modules = doc.get("modules")
    if not isinstance(modules, dict):
        raise ConfigurationFormatError(f"{file}: modules: expected an object")
    for mid, entry in modules.items():
        offsets = entry.get("offset_deg") if isinstance(entry, dict) else None
        if not isinstance(offsets, dict):
            raise ConfigurationFormatError(f"{file}: modules.{mid}.offset_deg: expected an object")
        values = []
        for name in SLG_NAMES:
            value = offsets.get(name)
            if not isinstance(value, int | float):
                raise ConfigurationFormatError(
                    f"{file}: modules.{mid}.offset_deg.{name}: expected a number"
                )
            values.append(float(deg_to_rad(float(value))))
        out[mid] = SlgCalibration(tuple(values))
    return out
