"""``modur serve --calibration``: the hardware modules' calibration file, read at start."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from api.cli import cmd_serve
from api.service.bridge_robot import bridge_spec
from api.service.store import Store
from hw_bridge.calibration import save_calibrations
from kinematics.calibration import SlgCalibration
from topology.errors import ConfigurationFormatError


def _args(tmp_path: Path, *extra: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser()
    cmd_serve.register(parser.add_subparsers())
    return parser.parse_args(
        ["serve", "--db", str(tmp_path / "db.sqlite3"), "--ports", "m1=/dev/null", *extra]
    )


def test_an_unreadable_calibration_file_is_named_before_the_service_starts(
    tmp_path: Path,
) -> None:
    missing = tmp_path / "nowhere.json"
    with pytest.raises(ConfigurationFormatError, match=r"nowhere\.json: cannot read calibration"):
        cmd_serve.settings_from_args(_args(tmp_path, "--calibration", str(missing)))


def test_the_calibration_file_reaches_the_bridge(tmp_path: Path) -> None:
    path = tmp_path / "calibration.json"
    save_calibrations(path, {"m1": SlgCalibration((0.01,) * 6)})
    settings = cmd_serve.settings_from_args(_args(tmp_path, "--calibration", str(path)))
    store = Store(settings.db_path)
    try:
        spec = bridge_spec(settings, store)
    finally:
        store.close()
    assert spec.calibration == path and spec.hardware == {"m1": "/dev/null"}
