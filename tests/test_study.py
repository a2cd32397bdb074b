"""Parameter studies on Dask distributed: same results as the serial loop, resume, failures,
bad study files refused before any task runs."""
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from flexarm_payload.search import SearchConfig
from flexarm_payload.study import load_study, run_cell, run_study, study_from_dict, write_study_report
from flexarm_payload.study.table import read_table

pytestmark = pytest.mark.slow

BASE = {
    "plant": {"arm": "mlcc_table1"},
    "controller": {"run_duration": 1.2,
                   "trajectory": {"type": "quintic", "q0": [0.0, 0.0], "qf": [0.3, 0.2], "duration": 1.0}},
    "search": {"payload_max": 8.0, "coarse_points": 3, "tolerance": 0.5},
}
AXES = [{"parameter": "search.accuracy_bound", "values": [0.005, 0.02]},
        {"name": "motion_time", "parameters": {"controller.trajectory.duration": [1.0, 1.5],
                                               "controller.run_duration": [1.2, 1.7]}}]


def small_study(**changes):
    return dict({"name": "small", "base": BASE, "axes": AXES}, **changes)


def test_two_workers_give_the_serial_loops_results(tmp_path):
    study = study_from_dict(small_study())
    assert len(study.cells) == 4
    rows = run_study(study, tmp_path, workers=2, log=lambda _m: None)
    serial = [run_cell(c.config.to_dict(), c.coordinates) for c in study.cells]
    assert [r["status"] for r in rows] == ["complete"] * 4
    assert len({r["worker"] for r in rows}) == 2                    # both workers took cells
    for row, ref, cell in zip(rows, serial, study.cells):
        assert row["cell"] == cell.digest
        for key in ("mlcc_open_loop_kg", "mlcc_closed_loop_kg", "binding_constraint_closed_loop", "n_trials"):
            assert row[key] == ref[key], key
        doc = json.loads((tmp_path / "cells" / cell.digest / "results.json").read_text())
        assert doc["trials"] == ref["results"]["trials"]             # every trial, bit for bit
    # a slower motion carries at least as much
    by = {(r["search.accuracy_bound"], r["motion_time"]): r["mlcc_closed_loop_kg"] for r in rows}
    assert by[0.02, 1.5] >= by[0.02, 1.0] > 0
    table = read_table(tmp_path)
    assert [t["cell"] for t in table] == [c.digest for c in study.cells]
    assert (tmp_path / "results.csv").read_text().count("\n") == 5
    report = write_study_report(tmp_path).read_text()
    assert "closed-loop MLCC" in report and len(list((tmp_path / "plots").glob("*.png"))) == 3


def test_a_failing_cell_is_recorded_and_the_study_goes_on(tmp_path):
    axes = [{"parameter": "controller.observer.k22", "values": [1e5, 1e12]}]   # 1e12: NaN torques
    study = study_from_dict(small_study(axes=axes))
    rows = run_study(study, tmp_path, workers=1, log=lambda _m: None)
    assert [r["status"] for r in rows] == ["complete", "failed"]
    assert "NaN" in rows[1]["error"] and rows[0]["mlcc_closed_loop_kg"] > 0
    assert [t["status"] for t in read_table(tmp_path)] == ["complete", "failed"]


def test_resume_after_the_study_process_is_killed(tmp_path):
    spec = tmp_path / "study.yaml"
    axes = [{"parameter": "search.accuracy_bound", "values": [0.004, 0.008, 0.012, 0.016, 0.02, 0.024]}]
    spec.write_text(yaml.safe_dump(small_study(axes=axes)))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "flexarm_payload.study.cli", str(spec), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            start_new_session=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and len(list(out.glob("cells/*/cell.json"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)                              # the client and its workers
    proc.communicate()
    finished = len(list(out.glob("cells/*/cell.json")))
    assert 2 <= finished < 6, finished
    # the table is readable; it is rewritten just after each cell.json, so the kill may land between
    assert finished - 1 <= len(read_table(out)) <= finished
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert again.returncode == 0, again.stdout + again.stderr
    assert f"{finished} finished, {6 - finished} to run" in again.stdout
    rows = read_table(out)
    assert [r["status"] for r in rows] == ["complete"] * 6
    assert [r["search.accuracy_bound"] for r in rows] == [0.004, 0.008, 0.012, 0.016, 0.02, 0.024]


@pytest.mark.parametrize("change, reason", [
    ({"axes": [{"parameter": "search.no_such_setting", "values": [1]}]}, "unknown search settings"),
    ({"axes": [{"parameter": "controller.no_such", "values": [1]}]}, "unknown controller settings"),
    ({"axes": [{"parameter": "plant.mode", "values": ["realtime"]}]}, "not used by an in-process search"),
    ({"axes": [{"parameter": "search.accuracy_bound", "values": []}]}, "no values"),
    ({"axes": []}, "at least one axis"),
    ({"axes": [{"parameter": "search.accuracy_bound", "values": ["ten mm"]}]}, "accuracy_bound"),
    ({"axes": [{"parameter": "controller.K", "values": [-1.0]}]}, "K must be within"),
    ({"axes": [{"name": "m", "parameters": {"controller.K": [1, 2], "controller.lam": [1]}}]}, "one length"),
    ({"axes": [{"parameter": "search.accuracy_bound", "range": {"start": 0.01, "stop": 0.02}}]}, "range"),
    ({"exclude": [{"controller.K": 1}]}, "which no axis varies"),
    ({"colour": "red"}, "unknown study keys"),
])
def test_a_bad_study_file_is_refused_before_any_task(tmp_path, change, reason):
    spec = tmp_path / "bad.yaml"
    spec.write_text(yaml.safe_dump(small_study(**change)))
    with pytest.raises(ValueError, match=reason):
        load_study(spec)
    out = subprocess.run([sys.executable, "-m", "flexarm_payload.study.cli", str(spec), "--out",
                          str(tmp_path / "out")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and reason.split()[0] in out.stderr
    assert not (tmp_path / "out").exists()


def test_axes_ranges_and_exclusions_make_the_cells():
    study = study_from_dict(small_study(
        axes=[{"parameter": "controller.K", "range": {"start": 10.0, "stop": 40.0, "num": 4}},
              {"parameter": "search.accuracy_bound", "range": {"start": 0.01, "stop": 0.03, "step": 0.01}}],
        exclude=[{"controller.K": 40.0, "search.accuracy_bound": 0.03}]))
    coords = [tuple(c.coordinates.values()) for c in study.cells]
    assert len(coords) == 4 * 3 - 1 and (40.0, 0.03) not in coords and (10.0, 0.01) in coords
    assert len({c.digest for c in study.cells}) == len(coords)
    # a task ships the configuration as a dict: the worker's rebuilt search is the same search
    assert all(SearchConfig.from_dict(c.config.to_dict()).digest() == c.digest for c in study.cells)
