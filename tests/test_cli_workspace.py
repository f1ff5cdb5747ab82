"""``modur workspace`` as a user runs it: JSON contract, plots, figures, bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import matplotlib.image
import pytest

from api.cli.main import main
from tests.tty import run_with_terminal

MODUR = [sys.executable, "-m", "api.cli.main", "workspace"]


def run(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*MODUR, *args], capture_output=True, text=True, timeout=120)


def test_json_contract() -> None:
    out = run("--connector", "C", "--resolution", "10", "--json", "--seed", "3")
    assert out.returncode == 0, out.stderr
    doc = json.loads(out.stdout)
    assert doc["connector"] == "C"
    assert 0.3 < doc["ws"] < 0.4 and doc["ws_percent"] == pytest.approx(100 * doc["ws"], abs=1e-3)
    assert doc["resolution_deg"] == 10 and doc["grid"] == {
        "rows": 18,
        "columns": 36,
        "cells": "latitude-longitude, area-weighted; a cell counts once reached",
    }
    assert doc["seed"] == 3 and doc["samples"] > 0 and doc["converged"] is True
    assert doc["method"] == "sampled" and doc["fixed"] == {"A": None, "B": None}
    assert doc["limits"]["delta_min_deg"] == 60 and doc["limits"]["require_centre_inside"]
    assert doc["convergence"]["tolerance_pp"] == 0.1
    assert doc["convergence"]["history"][-1]["ws"] == doc["ws"]


def test_limit_flags_and_fixed_connectors_reach_the_result() -> None:
    base = json.loads(run("--resolution", "5", "--json").stdout)
    wider = json.loads(run("--resolution", "5", "--json", "--delta-min", "50").stdout)
    off = json.loads(run("--resolution", "5", "--json", "--no-centre-inside").stdout)
    assert base["ws"] < wider["ws"] < off["ws"]
    assert off["limits"]["require_centre_inside"] is False
    b = json.loads(run("--connector", "B", "--resolution", "5", "--json").stdout)
    assert b["ws"] == pytest.approx(base["ws"], abs=1e-3)  # mirror image of C
    fixed = json.loads(run("--fix-a", "0", "--fix-b", "0,240", "--json").stdout)
    assert fixed["method"] == "cell-centre" and fixed["seed"] is None
    assert fixed["fixed"] == {"A": {"phi_deg": 0.0}, "B": {"phi_deg": 0.0, "theta_deg": 240.0}}
    assert fixed["ws"] == pytest.approx(1 / 6, abs=1e-6)
    mirrored = json.loads(
        run("--connector", "B", "--fix-a", "0", "--fix-c", "0,120", "--json").stdout
    )
    assert mirrored["ws"] == pytest.approx(fixed["ws"], abs=1e-6)


def test_text_output_and_plot(tmp_path: Path) -> None:
    png = tmp_path / "ws.png"
    out = run("--resolution", "10", "--fix-a", "30", "--plot", str(png))
    assert out.returncode == 0, out.stderr
    assert "WS of C (A at phi 30, B free):" in out.stdout and "converged" in out.stdout
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert matplotlib.image.imread(png).shape[:2] == (504, 900)


def test_figures_writes_five_panels_and_their_data(tmp_path: Path) -> None:
    # stderr on a terminal: the progress shows there, and --json on stdout stays clean
    args = ["--figures", str(tmp_path / "fig"), "--resolution", "10", "--sweep-resolution", "10"]
    out = run_with_terminal([*MODUR, *args, "--json"])
    assert out.returncode == 0, out.terminal
    assert "Fig. 4" in out.terminal and "workspace map " in out.terminal
    summary = json.loads(out.stdout)
    names = sorted(Path(f).name for f in summary["figures"])
    assert names == [
        "fig4a_wsb.png",
        "fig4b_wsa.png",
        "fig4c_ws_free.png",
        "fig4d_heatmaps.png",
        "fig4e_diagrams.png",
    ]
    for f in summary["figures"]:
        assert Path(f).read_bytes()[:4] == b"\x89PNG"
    data = json.loads((tmp_path / "fig" / "fig4.json").read_text("utf-8"))
    assert data["grids"]["B"]["resolution_deg"] == 10
    assert len(data["b_wsa"]["wsa"]) == len(data["grids"]["A"]["phi_deg"]) == 12
    assert data["c_free"]["ws"] == summary["ws_free"]
    assert len(data["a_wsb"]["wsb"]) == 18 and len(data["e_diagrams"]["ws_b_fixed"]) == 4


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--resolution", "7"], "--resolution 7: must divide 180"),
        (["--resolution", "0"], "--resolution 0:"),
        (["--resolution", "nan"], "--resolution nan:"),
        (["--fix-a", "95"], "--fix-a 95: A's arc is phi in [-30, 90]"),
        (["--fix-a", "-35", "--delta-min", "60"], "--fix-a -35"),
        (["--fix-b", "abc"], "--fix-b 'abc': expected PHI,THETA"),
        (["--fix-b", "1,2,3"], "--fix-b '1,2,3'"),
        (["--fix-b", "95,10"], "-90 <= PHI <= 90"),
        (["--fix-b", "nan,10"], "--fix-b 'nan,10'"),
        (["--connector", "B", "--fix-b", "0,240"], "B is the connector being measured"),
        (["--fix-c", "0,120"], "C is the connector being measured"),
        (["--seed", "-1"], "--seed -1"),
        (["--tolerance", "0"], "--tolerance 0"),
        (["--max-samples", "0"], "--max-samples 0"),
        (["--delta-min", "90", "--delta-max", "80"], "larger than --delta-max"),
        (["--gap-min", "130"], "--gap-min 130"),
        (["--plot", "out.jpg"], "--plot out.jpg: the file name must end in .png"),
        (["--plot", "/no/such/dir/x.png"], "the directory /no/such/dir does not exist"),
        (["--figures", "/proc/no/such"], "--figures /proc/no/such: cannot create"),
        (["--figures", "d", "--fix-a", "0"], "--fix-a: not used with --figures"),
        (["--figures", "d", "--connector", "B"], "Fig. 4 is about connector C"),
        (["--figures", "d", "--sweep-resolution", "7"], "--sweep-resolution 7"),
    ],
)
def test_bad_input_exits_2_with_a_message(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str], tmp_path: Path
) -> None:
    args = [str(tmp_path / a) if a == "d" else a for a in args]
    assert main(["workspace", *args]) == 2
    err = capsys.readouterr().err
    assert message in err and err.startswith("modur workspace: error:")


@pytest.mark.parametrize(
    "args", [["--connector", "D"], ["--resolution", "two"], ["--seed", "1.5"], ["--fix-a", "x"]]
)
def test_unparsable_flags_exit_2_without_a_traceback(args: list[str]) -> None:
    out = run(*args)
    assert out.returncode == 2
    assert "error: argument" in out.stderr and "Traceback" not in out.stderr


def test_result_does_not_depend_on_the_number_of_threads() -> None:
    docs = []
    for threads in ("1", "2"):
        env = {**os.environ, "NUMBA_NUM_THREADS": threads}
        out = subprocess.run(
            [*MODUR, "--resolution", "5", "--no-centre-inside", "--json", "--seed", "4"],
            capture_output=True,
            text=True,
            timeout=120,
            env=env,
        )
        assert out.returncode == 0, out.stderr
        docs.append(json.loads(out.stdout))
    assert docs[0]["ws"] == docs[1]["ws"] and docs[0]["samples"] == docs[1]["samples"]
