"""results.json on disk: relative bag paths (a moved folder resumes), refused shapes, progress lines."""

import json
import re
import shutil

import pytest

from flexarm_payload.bag import BagWriter, is_finished
from flexarm_payload.results import ResultsStore
from flexarm_payload.search import SearchConfig, in_process_trial, run_search

#: a quick in-process search: 0.3 s trials, a coarse sweep of 3 over [0, 6] kg, 1 kg tolerance
CONFIG = dict(payload_max=6.0, coarse_points=3, tolerance=1.0, open_loop=False,
              controller={"run_duration": 0.3, "trajectory.type": "quintic", "trajectory.q0": [0.0, 0.0],
                          "trajectory.qf": [0.3, 0.2], "trajectory.duration": 0.2})


@pytest.fixture(scope="module")
def config():
    return SearchConfig.from_dict(CONFIG)


def _bagging_trial(config, out, calls, stop_after=None):
    """A trial function that writes a (tiny) finished bag per trial in ``out``/trials, as the
    search node does; KeyboardInterrupt after ``stop_after`` trials."""
    def trial(m, index):
        if stop_after is not None and len(calls) == stop_after:
            raise KeyboardInterrupt
        calls.append(m)
        path = out / "trials" / f"trial_{index:03d}_{m:.4f}kg"
        with BagWriter(path, overwrite=True) as writer:
            writer.add_topic("/marker", "std_msgs/msg/String")
        return in_process_trial(config, m)[0], str(path)
    return trial


def test_a_moved_output_folder_resumes_with_bag_paths_relative_to_it(config, tmp_path):
    """Defect 8: resume after moving the output folder reran every trial and mixed old and new
    bag paths in results.json."""
    first, calls = tmp_path / "first", []
    with pytest.raises(KeyboardInterrupt):
        run_search(config, first, closed_loop_trial=_bagging_trial(config, first, calls, stop_after=2),
                   bag_ok=is_finished, log=lambda _: None)
    moved = tmp_path / "moved"
    shutil.move(first, moved)
    again = []
    run_search(config, moved, closed_loop_trial=_bagging_trial(config, moved, again), bag_ok=is_finished,
               log=lambda _: None)
    doc = json.loads((moved / "results.json").read_text())
    assert not set(again) & set(calls)  # the two finished trials were reused, not rerun
    bags = [t["bag"] for t in doc["trials"]]
    assert len(bags) == len(calls) + len(again)
    assert all(b.startswith("trials/") and is_finished(moved / b) for b in bags), bags


@pytest.mark.parametrize("content, reason", [
    ("[]", "a JSON list, not an object"),
    ('{"trials": 5}', "'trials' is int, not a list"),
    ('{"trials": [1, 2]}', "trial 0 is not a trial row"),
    ('{"trials": [{"payload_kg": "heavy"}]}', "trial 0 is not a trial row"),
    ("{not json", "unreadable"),
])
def test_a_results_file_of_the_wrong_shape_is_refused_with_a_reason(config, tmp_path, content, reason):
    """Defect 8: a results.json of the wrong shape crashed the search (AttributeError, TypeError)."""
    (tmp_path / "results.json").write_text(content)
    with pytest.raises(ValueError, match=re.escape(reason)):
        ResultsStore(tmp_path, config)
    assert (tmp_path / "results.json").read_text() == content  # left as it was


def test_progress_lines_give_elapsed_time_and_eta(config, tmp_path):
    lines = []
    run_search(config, tmp_path, log=lines.append)
    progress = [line for line in lines if "closed loop: trial" in line]
    assert progress and all(re.search(r"trial \d+ of ~\d+, elapsed \d+:\d\d:\d\d, ETA (\d+:\d\d:\d\d|unknown), "
                                      r"payload", line) for line in progress), progress
    assert "ETA unknown" in progress[0] and "ETA unknown" not in progress[1]
