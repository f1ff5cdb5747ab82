"""Recordings: an execution and a plan as MCAP files, read back with the ``mcap`` reader.

Tolerances: the journal rounds angles to 0.001 deg and times to 0.1 ms, the recording
angles to 0.0001 deg, so a recorded angle is compared with the journal's within
0.001 deg and a time within 0.1 ms. Frames are compared with the assembly kinematics
within 1e-3 mm (metres in the file, doubles) and 1e-6 in the rotation matrix.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from api.cli.main import main
from api.recording import ExecutionRecorder
from api.recording.reader import read_recording
from api.recording.scene import LOCK_COLOURS
from hw_bridge.execute import ExecutionResult, JournalEntry, PlanExecutor
from hw_bridge.plan_input import parse_plan
from hw_bridge.samples import ExecutionSample, StateSample
from hw_bridge.sim.fleet import SimModuleSpec, virtual_clients
from hw_bridge.transport import VirtualClock
from kinematics.assembly import forward_kinematics
from kinematics.replay.simulator import load_configuration
from topology.plan import PlanDocument

from .bridge_plans import rotation_plan

DATA = Path(__file__).parent / "data"
ANGLE_DEG = 1e-3
TIME_S = 1e-4
LENGTH_MM = 1e-3


class _Run:
    def __init__(self, doc: dict[str, Any], path: Path) -> None:
        plan = parse_plan(doc)
        clock = VirtualClock()
        start = plan.start_slg_rad()
        specs = [SimModuleSpec(m, start[m]) for m in plan.module_ids]
        clients, _ = virtual_clients(specs, clock, reference=start)
        recorder = ExecutionRecorder(plan, path)
        self.samples: list[ExecutionSample] = []

        def on_sample(sample: ExecutionSample) -> None:
            self.samples.append(sample)
            recorder.on_sample(sample)

        executor = PlanExecutor(
            plan, clients, clock=clock, on_event=recorder.on_event, on_sample=on_sample
        )
        self.doc = doc
        self.result: ExecutionResult = executor.run()
        self.path = recorder.close()
        self.recorder = recorder


def test_an_execution_of_the_papers_plan_is_recorded(tmp_path: Path) -> None:
    """One execution (virtual time), every check of its recording: the execution is
    what takes the time."""
    doc = json.loads((DATA / "paper_transition_plan.json").read_text())
    paper = _Run(doc, tmp_path / "paper.mcap")
    _topics_and_schemas(paper)
    _time_stamps(paper)
    _angles(paper)
    _frames_and_scene(paper)


def _messages(path: Path, topic: str) -> list[tuple[int, Any]]:
    with path.open("rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(m.log_time, d) for _, _, m, d in reader.iter_decoded_messages(topics=[topic])]


def _topics_and_schemas(paper: _Run) -> None:
    assert paper.result.status.value == "succeeded" and paper.path is not None
    assert paper.recorder.error is None and not paper.path.with_suffix(".mcap.part").exists()
    rec = read_recording(paper.path)
    modules = ("M_P", "M_R", "M_C")
    per_module = {
        f"/modules/{m}/{k}": "modur.SlgAnglesDeg"
        for m in modules
        for k in ("measured", "commanded", "planned")
    }
    per_module.update({f"/modules/{m}/relays": "modur.ModuleRelays" for m in modules})
    assert {t: s for t, (s, _) in rec.topics.items()} == {
        "/tf": "foxglove.FrameTransforms",
        "/scene": "foxglove.SceneUpdate",
        "/journal": "foxglove.Log",
        "/journal/entries": "modur.JournalEntry",
        **per_module,
    }
    journal = paper.result.journal
    polls = [s for s in paper.samples if isinstance(s, StateSample)]
    assert rec.topics["/journal"][1] == rec.topics["/journal/entries"][1] == len(journal)
    with_angles = [e for e in journal if isinstance(e.detail.get("slg_deg"), dict)]
    for m in modules:
        assert rec.topics[f"/modules/{m}/measured"][1] == len(polls) + len(with_angles)
        assert rec.topics[f"/modules/{m}/planned"][1] == len(polls)
        assert rec.topics[f"/modules/{m}/relays"][1] == len(polls)
        assert 0 < rec.topics[f"/modules/{m}/commanded"][1] <= len(polls)
    # frames at most every 0.1 s of execution time, and after every journal entry
    duration = journal[-1].t_s
    assert rec.topics["/tf"][1] == rec.topics["/scene"][1]
    assert len(journal) < rec.topics["/tf"][1] <= duration / 0.1 + len(journal) + 1
    assert rec.metadata["kind"] == "execution" and rec.metadata["modules"] == "M_P,M_R,M_C"


def _time_stamps(paper: _Run) -> None:
    assert paper.path is not None
    rec = read_recording(paper.path)
    entries = [e.to_json() for e in paper.result.journal]
    assert rec.journal == json.loads(json.dumps(entries))
    logs = _messages(paper.path, "/journal")
    for (t_ns, log), entry in zip(logs, paper.result.journal, strict=True):
        assert abs((t_ns - rec.t0_ns) / 1e9 - entry.t_s) <= TIME_S
        assert log.timestamp.seconds * 10**9 + log.timestamp.nanos == t_ns
        assert log.name == entry.event
    polls = [s for s in paper.samples if isinstance(s, StateSample)]
    measured = rec.angles["M_C"]["measured"]
    poll_times = np.array([s.t_s for s in polls])
    assert np.all(np.diff(measured.t_s) >= 0)
    assert np.all(np.isin(np.round(poll_times, 6), np.round(measured.t_s, 6)))


def _angles(paper: _Run) -> None:
    assert paper.path is not None
    rec = read_recording(paper.path)
    done = next(e for e in paper.result.journal if e.event == "motion_done")
    plan = PlanDocument.model_validate(paper.doc)
    last = plan.steps[0].waypoints[-1].slg_deg
    start = {m["id"]: m["slg_deg"] for m in plan.start["modules"]}
    for mid, angles in done.detail["slg_deg"].items():
        series = rec.angles[mid]["measured"]
        at = np.flatnonzero(np.abs(series.t_s - done.t_s) <= TIME_S)
        assert at.size >= 1
        np.testing.assert_allclose(series.deg[at[-1]], angles, atol=ANGLE_DEG)
        planned = rec.angles[mid]["planned"]
        # before the schedule begins the plan is at its start; at the end at its goal
        np.testing.assert_allclose(planned.deg[0], start[mid], atol=ANGLE_DEG)
        np.testing.assert_allclose(planned.deg[-1], last.get(mid, start[mid]), atol=ANGLE_DEG)
        commanded = rec.angles[mid]["commanded"]
        np.testing.assert_allclose(commanded.deg[-1], last.get(mid, start[mid]), atol=ANGLE_DEG)
        # the module followed its setpoints: within 1.5 deg of the goal at the end
        assert np.nanmax(np.abs(series.deg[at[-1]] - planned.deg[-1])) < 1.5


def _frames_and_scene(paper: _Run) -> None:
    assert paper.path is not None
    plan = PlanDocument.model_validate(paper.doc)
    # the last frames drawn are of the last angles the journal measured (the finished
    # entry carries the state the run ended in)
    done = [e for e in paper.result.journal if isinstance(e.detail.get("slg_deg"), dict)][-1]
    goal = load_configuration(plan.goal, where="goal")
    slg = np.radians([done.detail["slg_deg"][m] for m in goal.module_ids])
    world = forward_kinematics(goal.topology, slg_rad=slg)
    _, tf = _messages(paper.path, "/tf")[-1]
    frames = {t.child_frame_id: t for t in tf.transforms}
    assert set(frames) >= {"dock_P", "dock_R", "M_P", "M_R", "M_C", "M_C/A", "M_R/D"}
    for i, mid in enumerate(goal.module_ids):
        t = frames[mid]
        assert t.parent_frame_id == "world"
        got = np.array([t.translation.x, t.translation.y, t.translation.z]) * 1e3
        np.testing.assert_allclose(got, world.module_frames[i, :3, 3], atol=LENGTH_MM)
        q = t.rotation
        rot = _matrix(q.x, q.y, q.z, q.w)
        np.testing.assert_allclose(rot, world.module_frames[i, :3, :3], atol=1e-6)
        local = np.linalg.inv(world.module_frames[i]) @ world.connector_frames[i, 2]
        c = frames[f"{mid}/C"].translation
        np.testing.assert_allclose(np.array([c.x, c.y, c.z]) * 1e3, local[:3, 3], atol=LENGTH_MM)
    _, scene = _messages(paper.path, "/scene")[-1]
    entities = {e.id: e for e in scene.entities}
    assert set(entities) == {"M_P", "M_R", "M_C", "dock_P", "dock_R"}
    for mid in ("M_P", "M_R", "M_C"):
        e = entities[mid]
        assert (len(e.spheres), len(e.lines), len(e.cylinders)) == (1, 6, 4)
    # M_C.C locked to M_R.B by the transition: both discs are green
    locked = LOCK_COLOURS["locked"]
    for mid, c in (("M_C", 2), ("M_R", 1)):
        col = entities[mid].cylinders[c].color
        assert (col.r, col.g, col.b) == pytest.approx(locked[:3])


def _matrix(x: float, y: float, z: float, w: float) -> np.ndarray:
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def test_any_journal_kind_becomes_a_log_entry(tmp_path: Path) -> None:
    plan = parse_plan(rotation_plan(("m1",), n=3))
    recorder = ExecutionRecorder(plan, tmp_path / "kinds.mcap")
    entries = [
        JournalEntry(0, 0.0, "started", None, {"modules": ["m1"]}),
        JournalEntry(1, 0.25, "lock_started", 0, {"modules": ["m1"], "connectors": ["A"]}),
        JournalEntry(2, 0.5, "finished", None, {"status": "failed", "error": "m1: stalled"}),
    ]
    for entry in entries:
        recorder.on_event(entry)
    path = recorder.close()
    assert path is not None and recorder.error is None
    logs = [log for _, log in _messages(path, "/journal")]
    # a start without docks has no geometry: the recording says so instead of failing
    assert logs[0].name == "recording" and "no frames or scene" in logs[0].message
    names = [log.name for log in logs[1:]]
    assert names == ["started", "lock_started", "finished"]
    faults = [log.message for _, log in _messages(path, "/faults")]
    assert faults == ["m1: stalled"]
    rec = read_recording(path)
    assert [e["event"] for e in rec.journal] == names
    assert rec.topics.get("/tf", ("", 0))[1] == 0


def test_preview_exports_the_plan_on_the_same_topics(tmp_path: Path, capsys: Any) -> None:
    out = tmp_path / "plan.mcap"
    plan_path = DATA / "paper_transition_plan.json"
    code = main(["preview", str(plan_path), "-o", str(tmp_path / "p.html"), "--mcap", str(out)])
    assert code == 0, capsys.readouterr()
    rec = read_recording(out)
    assert rec.kind == "plan" and rec.t0_ns == 0
    frames = rec.topics["/tf"][1]
    assert frames == rec.topics["/scene"][1] > 10
    plan = PlanDocument.model_validate(json.loads(plan_path.read_text()))
    for m in plan.start["modules"]:
        planned = rec.angles[m["id"]]["planned"]
        assert planned.t_s.size == frames and planned.t_s[0] == 0.0
        np.testing.assert_allclose(planned.deg[0], m["slg_deg"], atol=ANGLE_DEG)
    last = plan.steps[-1].waypoints[-1]
    for mid, angles in last.slg_deg.items():
        series = rec.angles[mid]["planned"]
        assert series.t_s[-1] >= last.t_s
        np.testing.assert_allclose(series.deg[-1], angles, atol=ANGLE_DEG)
    assert "/modules/M_C/measured" not in rec.topics
    bad = main(["preview", str(plan_path), "-o", str(tmp_path / "q.html"), "--mcap", "x.txt"])
    assert bad == 2 and "--mcap" in capsys.readouterr().err


def test_execute_records_on_the_command_line(tmp_path: Path, capsys: Any) -> None:
    plan_path = tmp_path / "plan.json"
    doc = rotation_plan(("m1",), n=3)
    doc["steps"] = doc["steps"][:1]
    plan_path.write_text(json.dumps(doc))
    out = tmp_path / "run.mcap"
    code = main(["execute", str(plan_path), "--record", str(out), "--json"])
    assert code == 0, capsys.readouterr()
    rec = read_recording(out)
    events = [e["event"] for e in rec.journal]
    assert events[0] == "started" and events[-1] == "finished"
    assert rec.topics["/modules/m1/measured"][1] > 3
    assert not (tmp_path / "run.mcap.part").exists()
    bad = main(["execute", str(plan_path), "--record", str(tmp_path / "run.json")])
    assert bad == 2 and "--record" in capsys.readouterr().err
