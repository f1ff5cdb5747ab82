"""``modur validate`` and ``modur fk``: exit codes, messages, the JSON shape."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from api.cli.main import main

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = ROOT / "examples"
L = 98.26


def write(tmp_path: Path, name: str, text: str) -> str:
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def test_validate_accepts_the_examples(capsys: pytest.CaptureFixture[str]) -> None:
    path = str(EXAMPLES / "paper_transition/goal.json")
    assert main(["validate", path]) == 0
    assert (
        capsys.readouterr().out
        == f"{path}: valid configuration (3 modules, 2 docks, 5 connections)\n"
    )


def test_validate_lists_every_problem_and_exits_1(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads((EXAMPLES / "loop.json").read_text())
    data["connections"][1]["deflection_deg"] = 45
    data["connections"][2]["b"]["module"] = "M_X"
    data["connections"][3]["locked"] = False  # M_C now hangs from nothing
    path = write(tmp_path, "bad.json", json.dumps(data))
    assert main(["validate", path]) == 1
    err = capsys.readouterr().err.splitlines()
    assert err[0] == f"modur validate: {path}: invalid configuration, 3 problems"
    assert err[1:] == [
        "  - $.connections[1].deflection_deg: deflection 45 deg of M_P.A - M_R.A "
        "is not a multiple of 90",
        "  - $.connections[2].b: unknown module 'M_X'",
        "  - $.modules[2]: module 'M_C' is not linked to any dock by locked connections "
        "(only through released connections)",
    ]
    assert main(["validate", path, "--json"]) == 1
    out = json.loads(capsys.readouterr().out)
    assert out["valid"] is False and [p["code"] for p in out["problems"]] == [
        "bad_deflection",
        "unknown_module",
        "unlinked_module",
    ]


def test_validate_geometry_and_structure_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    data = json.loads((EXAMPLES / "chains/chain_2.json").read_text())
    data["modules"][1]["slg_deg"][0] = 20.0
    path = write(tmp_path, "bent.json", json.dumps(data))
    assert main(["validate", path]) == 1
    assert "$.modules[1].slg_deg: module 'm2'" in capsys.readouterr().err
    assert main(["validate", path, "--structure-only"]) == 0
    assert "valid structure" in capsys.readouterr().out


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("{", "not valid JSON"),
        ('{"format": "modur-configuration", "version": 7}', "unsupported configuration version 7"),
        (
            '{"format": "modur-configuration", "version": 1, "modules": [{"id": "m"}]}',
            "$.modules[0].slg_deg: Field required",
        ),
    ],
)
def test_validate_exits_2_on_unreadable_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], text: str, message: str
) -> None:
    path = write(tmp_path, "x.json", text)
    assert main(["validate", path]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"modur validate: error: {path}: ") and message in err
    assert main(["validate", str(tmp_path / "missing.json")]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_fk_json_shape(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["fk", str(EXAMPLES / "paper_transition/connected.json"), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [m["id"] for m in out["modules"]] == ["M_P", "M_R", "M_C"]
    m_p = out["modules"][0]
    assert m_p["center_mm"] == [0.0, 0.0, L]
    assert m_p["rotation"] == [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]
    assert set(m_p["connectors"]) == {"A", "B", "C", "D"}
    assert m_p["connectors"]["D"] == {
        "position_mm": [0.0, 0.0, 0.0],
        "z": [0.0, 0.0, -1.0],
        "x": [1.0, 0.0, 0.0],
    }
    assert m_p["connectors"]["A"]["position_mm"] == [L, 0.0, L]
    rotation = np.array(out["modules"][2]["rotation"])
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-5)
    new = out["connections"][4]
    assert new["modules"] == ["M_C", "M_R"] and new["connectors"] == ["C", "B"]
    assert new["deflection_deg"] == 180 and new["locked"] is True and new["closure_mm"] < 1e-5
    dock = out["connections"][0]
    assert dock["modules"] == ["dock_P", "M_P"] and dock["connectors"] == [None, "D"]


def test_fk_table_prints_centres_connector_frames_and_every_closure(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from kinematics.assembly import forward_kinematics
    from kinematics.constants import CONNECTORS
    from topology.convert import parse_configuration

    # M_C's SLG_AB 1 deg off: the loop M_C.C - M_R.B opens, the tree stays closed
    data = json.loads((EXAMPLES / "paper_transition/connected.json").read_text())
    m_c = next(m for m in data["modules"] if m["id"] == "M_C")
    m_c["slg_deg"][0] += 1.0
    path = write(tmp_path, "open.json", json.dumps(data))
    assert main(["fk", path]) == 0
    out = capsys.readouterr().out.splitlines()
    fk = forward_kinematics(parse_configuration(json.dumps(data)))
    rows = {line.split()[0]: line for line in out if line.split()}
    for i, module_id in enumerate(fk.configuration.module_ids):
        centre = [float(v) for v in rows[module_id].split()[2:5]]
        np.testing.assert_allclose(centre, fk.centers_mm[i], atol=0.006)  # printed to 0.01 mm
        for k, c in enumerate(CONNECTORS):
            fields = rows[f"{module_id}.{c}"].replace("(", " ").replace(")", " ").replace(",", " ")
            values = [float(v) for v in fields.split()[1:]]
            frame = fk.connector_frames[i, k]
            np.testing.assert_allclose(values[:3], frame[:3, 3], atol=0.006)
            np.testing.assert_allclose(values[3:6], frame[:3, 2], atol=6e-4)  # to 0.001
            np.testing.assert_allclose(values[6:9], frame[:3, 0], atol=6e-4)
    closures = [line for line in out if line.startswith(("tree ", "loop "))]
    assert len(closures) == len(fk.configuration.connections) == 5
    assert sum(line.startswith("loop ") for line in closures) == 2
    opened = next(line for line in closures if "M_C.C - M_R.B" in line)
    assert opened.startswith("loop ") and float(opened.split(": ")[1].split()[0]) > 0.5
    assert all(": 0.000 mm, axis 0.000 deg, twist 0.000 deg" in line for line in closures[:2])


def test_fk_reports_an_unlinked_module(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    data = json.loads((EXAMPLES / "chains/chain_2.json").read_text())
    data["connections"][1]["locked"] = False
    assert main(["fk", write(tmp_path, "loose.json", json.dumps(data))]) == 1
    assert "module 'm2' is not linked to any dock" in capsys.readouterr().err


def test_the_installed_command_keeps_its_exit_codes(tmp_path: Path) -> None:
    modur = [sys.executable, "-m", "api.cli.main"]
    good = subprocess.run(
        [*modur, "validate", str(EXAMPLES / "loop.json")], capture_output=True, text=True, cwd=ROOT
    )
    assert good.returncode == 0, good.stderr
    bad = subprocess.run(
        [*modur, "validate", write(tmp_path, "b.json", "[")],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr
    table = subprocess.run(
        [*modur, "fk", str(EXAMPLES / "chains/chain_2.json")],
        capture_output=True,
        text=True,
        cwd=ROOT,
    )
    assert table.returncode == 0 and table.stdout.splitlines()[1].split()[:2] == ["m1", "D"]
