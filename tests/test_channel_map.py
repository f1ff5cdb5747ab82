"""The channel map file: the default is valid and faulty maps name the problem."""

from __future__ import annotations

import json

import pytest

from hw_bridge.channel_map import DEFAULT_CHANNEL_MAP_PATH, load_channel_map, parse_channel_map
from topology.errors import ConfigurationError, ConfigurationFormatError


def _default() -> dict:  # type: ignore[type-arg]
    return json.loads(DEFAULT_CHANNEL_MAP_PATH.read_text())


def test_default_map_fits_every_motor_and_matches_the_spec_table() -> None:
    cmap = load_channel_map()
    assert cmap.motor_mask == 0x3FF
    pins = {m.name: (m.forward.pin, m.reverse.pin) for m in cmap.motors}
    assert pins["SLG_AB"] == (22, 23)
    assert pins["SLG_CD"] == (32, 33)
    assert pins["CONN_D"] == (40, 41)
    assert [s.mux_channel for s in cmap.sensors] == list(range(6))


def test_removing_slg_bc_clears_its_mask_bit() -> None:
    assert load_channel_map().with_unfitted(3).motor_mask == 0x3FF & ~(1 << 3)


def test_a_pin_used_twice_is_named() -> None:
    data = _default()
    data["motors"][1]["forward"]["pin"] = 22
    with pytest.raises(ConfigurationError) as info:
        parse_channel_map(data)
    assert any(
        "motors[1].forward.pin: pin 22 already used by motors[0].forward" in p
        for p in info.value.problems
    )


def test_i2c_pins_are_refused() -> None:
    data = _default()
    data["motors"][4]["reverse"]["pin"] = 20
    with pytest.raises(ConfigurationError) as info:
        parse_channel_map(data)
    assert "motors[4].reverse.pin: pin 20 is the I2C bus" in info.value.problems


def test_shape_errors_give_the_json_path() -> None:
    data = _default()
    data["motors"][2]["forward_means"] = "sideways"
    with pytest.raises(ConfigurationFormatError, match=r"motors\.2\.forward_means"):
        parse_channel_map(data)
