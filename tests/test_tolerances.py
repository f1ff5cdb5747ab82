"""The document comparison that golden-file tests use: structure exact, numbers within
the tolerance of their unit."""

from __future__ import annotations

import copy
from typing import Any

import pytest

from tests.tolerances import GEOMETRY, assert_close_documents, differences

DOC = {
    "modules": [{"id": "M_P", "slg_deg": [115.368554968, 90.0]}],
    "waypoints": [{"t_s": 0.5, "slg_deg": {"M_P": [60.0, 180.0]}}],
    "closure_mm": 1.0e-6,
    "count": 3,
    "locked": True,
}


def _with(path: list[str | int], value: object) -> dict[str, Any]:
    doc = copy.deepcopy(DOC)
    node: Any = doc
    for p in path[:-1]:
        node = node[p]
    node[path[-1]] = value
    return doc


def test_last_digits_of_computed_angles_lengths_and_times_are_tolerated() -> None:
    assert_close_documents(_with(["modules", 0, "slg_deg", 0], 115.368554879), DOC)
    assert_close_documents(_with(["waypoints", 0, "slg_deg", "M_P", 1], 180.00001), DOC)
    assert_close_documents(_with(["closure_mm"], 2.0e-6), DOC)
    assert_close_documents(_with(["waypoints", 0, "t_s"], 0.5 + 1e-9), DOC)


@pytest.mark.parametrize(
    ("path", "value", "where"),
    [
        (["modules", 0, "slg_deg", 1], 90.001, "/modules/0/slg_deg/1"),  # 1e-3 deg: too far
        (["waypoints", 0, "slg_deg", "M_P", 0], 60.01, "/waypoints/0/slg_deg/M_P/0"),
        (["closure_mm"], 0.01, "/closure_mm"),
        (["modules", 0, "id"], "M_Q", "/modules/0/id"),  # names are structure
        (["count"], 4, "/count"),  # counts are structure
        (["locked"], 1, "/locked"),  # a bool is not a number
        (["modules", 0, "slg_deg"], [115.368554968], "/modules/0/slg_deg"),  # lengths
    ],
)
def test_structure_and_real_differences_are_reported_with_their_place(
    path: list[str | int], value: object, where: str
) -> None:
    found = differences(_with(path, value), DOC, GEOMETRY)
    assert len(found) == 1 and found[0].startswith(where + ":"), found
    with pytest.raises(AssertionError, match=where):
        assert_close_documents(_with(path, value), DOC)


def test_a_missing_key_is_named() -> None:
    doc = _with(["count"], 3)
    del doc["locked"]
    assert differences(doc, DOC) == ["/: keys ['locked'] differ"]
