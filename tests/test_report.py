"""flexarm_payload.report: plots and summary.md of an in-process MLCC search."""

import json
import shutil

import pytest

from flexarm_payload.report import PLOT_FILES, PLOTS_DIR, SUMMARY_FILE, write_report
from flexarm_payload.results import RESULTS_FILE
from flexarm_payload.search import SearchConfig, run_search

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def small_config():
    return SearchConfig(payload_max=6.0, coarse_points=3, tolerance=0.5,
                        controller={"run_duration": 2.0})  # trajectory: default 2 s move


@pytest.fixture(scope="module")
def search_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("search")
    run_search(small_config(), out, log=lambda _msg: None)
    return out


def check_png(path):
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE, f"{path.name} is not a PNG"
    assert len(data) > 10_000, f"{path.name} is suspiciously small ({len(data)} bytes)"


def test_report_from_results_json(search_dir):
    config = small_config()
    written = write_report(search_dir, config)
    plots = search_dir / PLOTS_DIR
    for name in PLOT_FILES.values():
        assert plots / name in written
        check_png(plots / name)
    md_path = search_dir / SUMMARY_FILE
    assert md_path in written
    md = md_path.read_text()
    results = json.loads((search_dir / RESULTS_FILE).read_text())
    ol, cl = results["mlcc_open_loop_kg"], results["mlcc_closed_loop_kg"]
    assert ol is not None and cl is not None
    assert f"| open-loop MLCC | {ol:.4f} kg |" in md
    assert f"| closed-loop MLCC | {cl:.4f} kg |" in md
    assert f"| closed / open MLCC ratio | {cl / ol:.3f} |" in md
    assert f"| number of closed-loop trials | {len(results['trials'])} |" in md
    for row in results["trials"]:
        assert f"| {row['index']} | {row['payload_kg']:.4f} | " in md
    for name in PLOT_FILES.values():
        assert f"({PLOTS_DIR}/{name})" in md
    # the recomputed closed-loop runs reproduce the search's trials
    assert "DIFFERS" not in md
    assert md.count("matches") >= 1


def test_report_from_summary_dict(search_dir, tmp_path):
    config = small_config()
    shutil.copy(search_dir / RESULTS_FILE, tmp_path / RESULTS_FILE)
    summary = run_search(config, tmp_path, log=lambda _msg: None)   # resumed: no new trials
    written = write_report(tmp_path, config, summary)
    assert len([p for p in written if p.suffix == ".png"]) == len(PLOT_FILES)
    md = (tmp_path / SUMMARY_FILE).read_text()
    assert f"{summary['mlcc_closed_loop_kg']:.4f} kg" in md


def test_missing_closed_loop_mlcc_skips_plots(search_dir, tmp_path):
    config = small_config()
    results = json.loads((search_dir / RESULTS_FILE).read_text())
    results["mlcc_closed_loop_kg"] = None
    results["binding_constraint_closed_loop"] = None
    (tmp_path / RESULTS_FILE).write_text(json.dumps(results))
    written = write_report(tmp_path, config)
    names = {p.name for p in written}
    assert PLOT_FILES["observer"] not in names            # needs the closed-loop MLCC run
    assert PLOT_FILES["trials"] in names
    assert PLOT_FILES["modes"] in names                   # open loop alone still plotted
    for p in written:
        if p.suffix == ".png":
            check_png(p)
    md = (tmp_path / SUMMARY_FILE).read_text()
    assert "| closed-loop MLCC | — |" in md
    assert "No closed-loop MLCC" in md
    assert f"{PLOT_FILES['observer']} skipped" in md
