"""The search node stopped by a signal mid-trial, and its read-only output folder (issue 10,
defects 2 and 8), with real node processes."""

import json
import signal
import time

import pytest
import yaml
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters

from flexarm_payload.bag import is_finished
from rosgraph import NodeProcess, Probe, run_to_exit
from test_search import SHORT


@pytest.fixture
def params_file(tmp_path):
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump({node: {"ros__parameters": p} for node, p in SHORT.items()}))
    return path


@pytest.mark.ros
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_signal_mid_trial_exits_130_keeps_results_and_resumes(params_file, ros_env, tmp_path, signum):
    """Defect 2: the search on SIGINT/SIGTERM exited 2 after about 11 s with a misleading
    "trial N stalled" error and a thread traceback."""
    out = tmp_path / "graph"
    args = ["--ros-args", "--params-file", str(params_file)]
    with NodeProcess("flexarm-plant", *args, env=ros_env, log_dir=tmp_path), \
            NodeProcess("flexarm-controller", *args, env=ros_env, log_dir=tmp_path):
        search = NodeProcess("flexarm-search", *args, "-p", f"output_dir:={out}", env=ros_env,
                             log_dir=tmp_path, ready="trial 3 of")
        with search:
            deadline = time.monotonic() + 30
            while not list((out / "trials").glob("trial_002_*.partial")):  # into the trial: its bag is being recorded
                assert time.monotonic() < deadline, search.log()[-3000:]
                time.sleep(0.002)
            search.proc.send_signal(signum)
            status = search.proc.wait(timeout=30)
        log = search.log()
        assert status == 130, log[-3000:]
        assert "search interrupted: finished trials and results are kept" in log
        assert "Traceback" not in log and "stalled" not in log, log[-3000:]
        doc = json.loads((out / "results.json").read_text())
        assert doc["status"] == "running" and len(doc["trials"]) == 2
        assert all(is_finished(out / trial["bag"]) for trial in doc["trials"])
        assert list((out / "trials").glob("trial_002_*.partial"))  # the interrupted trial, clearly unfinished
        result = run_to_exit("flexarm-search", *args, "-p", f"output_dir:={out}", env=ros_env, timeout=600)
    assert result.returncode == 0, result.stderr
    assert "resuming: 2 finished" in result.stdout + result.stderr
    assert json.loads((out / "results.json").read_text())["status"] == "complete"


@pytest.mark.ros
def test_output_dir_of_a_running_search_cannot_be_changed(ros_env, tmp_path):
    """Defect 8: output_dir of a running search could be changed mid-search (later bags went
    elsewhere). Here the search waits for a plant that is not there."""
    with NodeProcess("flexarm-search", "--ros-args", "-p", f"output_dir:={tmp_path / 'out'}", env=ros_env,
                     log_dir=tmp_path, ready=None) as search:
        probe = Probe("output_dir_probe")
        try:
            value = ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=str(tmp_path / "elsewhere"))
            (result,) = probe.call(SetParameters, "/search/set_parameters", SetParameters.Request(
                parameters=[Parameter(name="output_dir", value=value)]), timeout=60).results
        finally:
            probe.close()
        assert search.alive(), search.log()
    assert not result.successful and "read-only" in result.reason, result.reason
