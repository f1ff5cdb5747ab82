"""``modur pose check`` as a user runs it: a real process, JSON on stdin."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

MODUR = [sys.executable, "-m", "api.cli.main"]


def run(args: list[str], stdin: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*MODUR, *args], input=stdin, capture_output=True, text=True, timeout=60)


def test_pose_check_reports_each_pose() -> None:
    poses = [[0, 11.6, -175.4, 33.8, 53.0], [0, 0, 240, 0, 120], [30, 30, 240, -32, 120]]
    out = run(["pose", "check"], json.dumps(poses))
    assert out.returncode == 0, out.stderr
    assert json.loads(out.stdout) == [
        {"valid": True, "violations": []},
        {"valid": False, "violations": ["clearance"]},
        {"valid": False, "violations": ["edge_range"]},
    ]


def test_pose_check_limit_flags_change_the_verdict() -> None:
    out = run(["pose", "check", "--delta-min", "50"], "[[30, 30, 240, -32, 120]]")
    assert json.loads(out.stdout) == [{"valid": True, "violations": []}]
    out = run(["pose", "check", "--no-centre-inside"], "[[0, 0, 240, 0, 120]]")
    assert json.loads(out.stdout)[0]["valid"] is True


@pytest.mark.parametrize(
    ("args", "stdin", "message"),
    [
        ([], "not json", "stdin: not valid JSON"),
        ([], '{"a": 1}', "expected a JSON array of poses"),
        ([], "[[1, 2, 3]]", "stdin[0]: expected [phi_A"),
        ([], "[[0, 0, 0, 0, NaN]]", "NaN is not allowed"),
        ([], '[[0, 0, 0, 0, "x"]]', "stdin[0][4]"),
        (["--delta-min", "200"], "[]", "--delta-min 200"),
        (["--delta-min", "90", "--delta-max", "80"], "[]", "larger than --delta-max"),
        (["--gap-min", "nan"], "[]", "--gap-min nan"),
    ],
)
def test_pose_check_bad_input_exits_2_with_a_message(
    args: list[str], stdin: str, message: str
) -> None:
    out = run(["pose", "check", *args], stdin)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr
