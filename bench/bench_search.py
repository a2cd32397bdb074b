"""Wall time of the closed-loop MLCC search on the default arm (demo parameters).

* ``search_in_process_s``: ``run_search`` with the compiled closed loop
  (flexarm_control.closed_loop); baseline: the same search with the plain
  Python closed loop ``tests/stepwise_loop.simulate_closed_loop`` per trial.
* ``search_graph_s``: the graph search (plant, controller, search processes,
  every trial recorded to a bag), the best of GRAPH_REPEATS searches (``repeats``: all of them);
  baseline: the in-process search above.
* ``search_graph_vs_round_trip_s``: the same graph search time; baseline: the DDS round-trip
  limit of its trials, trials × 3001 lockstep round trips timed in the same run against the null
  plant (``bench/null_plant.py`` and an echo controller, ``plant_lockstep_rtf_dds``'s baseline).
* ``search_graph_vs_message_floor_s``: the same graph search time; baseline: the floor of its
  message pattern, the same trials × 3001 round trips of ``bench/null_graph.py`` (every topic
  the plant and controller publish per sample, the search's recorder taking them all; no
  computation), the best of GRAPH_REPEATS.

The graph figures also give ``cpu_s``: the CPU seconds (user + system) that the plant, the
controller and the search process each spent during the search.
"""

import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from bench.bench_plant import BENCH_DIR, Deadline, Proc, echo_rtf, result, ros_env
from bench.null_graph import message_floor
from flexarm_control.settings import build_controller
from tests.stepwise_loop import simulate_closed_loop
from flexarm_payload.cli import config_from_sections, load_params_file
from flexarm_payload.search import in_process_trial, run_search, trial_verdict
from flexarm_sim import FlexibleArm

PARAMS = Path(__file__).resolve().parents[1] / "flexarm_payload" / "config" / "demo.yaml"
#: graph searches (and null-graph floors) per run, the best kept: this VM's speed changes within minutes
GRAPH_REPEATS = 2
BIN = Path(sys.executable).parent


def _config():
    sections = load_params_file(PARAMS)
    sections["search"]["open_loop"] = False  # the closed-loop search only
    return config_from_sections(sections)


def _plain_trial(config):
    def trial(m, _index):
        plant = FlexibleArm(config.plant_params(m))
        controller = build_controller(config.controller_settings(m), plant.modes_per_link)
        rec = simulate_closed_loop(plant, controller, config.duration, config.control_period, config.substeps)
        n, nj = int(round(config.duration / config.control_period)), plant.n_joints
        q_ref = controller.trajectory.sample(rec["t"][:n])[0]
        return trial_verdict(config, m, rec["t"][:n], rec["tip"][:n], q_ref, rec["tau"][:n],
                             rec["qd"][:n, :nj]), None
    return trial


def _timed_search(config, **kwargs):
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        doc = run_search(config, out, log=lambda _: None, **kwargs)
        return time.perf_counter() - start, doc


def _cpu_s(pid: int) -> float:
    """CPU seconds (user + system) of the running process ``pid`` so far."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run() -> list[dict]:
    config = _config()
    in_process_trial(config, 0.0)  # compile before timing
    fast, doc = min((_timed_search(config) for _ in range(2)), key=lambda r: r[0])
    plain, plain_doc = _timed_search(config, closed_loop_trial=_plain_trial(config))
    assert plain_doc["mlcc_closed_loop_kg"] == doc["mlcc_closed_loop_kg"]
    trials = len(doc["trials"])
    out = [result("search_in_process_s", fast, "s", plain, "plain Python closed loop", higher_is_better=False,
                  trials=trials, mlcc_kg=doc["mlcc_closed_loop_kg"])]
    with tempfile.TemporaryDirectory() as logs:
        deadline = Deadline(600)
        args = ["--ros-args", "--params-file", str(PARAMS)]
        with Proc([str(BIN / "flexarm-plant"), *args], logs, "plant ready", deadline) as plant, \
                Proc([str(BIN / "flexarm-controller"), *args], logs, "controller ready", deadline) as ctrl:
            plant.wait_ready()
            ctrl.wait_ready()
            runs = [_graph_search(plant, ctrl, args, Path(logs) / f"out{i}", deadline) for i in range(GRAPH_REPEATS)]
    graph, graph_doc, cpu = min(runs, key=lambda r: r[0])
    extra = dict(trials=len(graph_doc["trials"]), mlcc_kg=graph_doc["mlcc_closed_loop_kg"],
                 same_mlcc=graph_doc["mlcc_closed_loop_kg"] == doc["mlcc_closed_loop_kg"], cpu_s=cpu,
                 repeats=[round(r[0], 2) for r in runs])
    out.append(result("search_graph_s", graph, "s", fast, "in-process search", higher_is_better=False, **extra))
    steps = int(round(config.duration / config.control_period)) + 1
    for name, baseline, baseline_name in (
            ("search_graph_vs_round_trip_s", lambda: _round_trip_limit(extra["trials"], config.duration),
             "DDS round-trip limit (null plant, same trials)"),
            ("search_graph_vs_message_floor_s",
             lambda: min(message_floor(extra["trials"], steps) for _ in range(GRAPH_REPEATS)),
             "message-pattern floor (null graph, same trials)")):
        try:  # a failed baseline leaves its row without a ratio, not the module without its rows
            out.append(result(name, graph, "s", baseline(), baseline_name, higher_is_better=False, **extra))
        except Exception as exc:  # noqa: BLE001
            out.append(result(name, graph, "s", None, baseline_name, higher_is_better=False, error=repr(exc), **extra))
    return out



def _graph_search(plant, ctrl, args, out: Path, deadline) -> tuple:
    """One closed-loop search through the running plant and controller: (wall s, its results
    document, CPU s of plant, controller and search during it)."""
    cpu = [_cpu_s(plant.proc.pid), _cpu_s(ctrl.proc.pid), _children_cpu_s()]
    start = time.perf_counter()
    search = subprocess.run([str(BIN / "flexarm-search"), *args, "-p", f"output_dir:={out}", "-p", "open_loop:=false"],
                            env=ros_env(), timeout=deadline.left(), capture_output=True, text=True)
    wall = time.perf_counter() - start
    used = [_cpu_s(plant.proc.pid), _cpu_s(ctrl.proc.pid), _children_cpu_s()]
    if search.returncode != 0:
        raise RuntimeError(f"graph search failed ({search.returncode}): {search.stderr[-2000:]}")
    return (wall, json.loads((out / "results.json").read_text()),
            dict(zip(("plant", "controller", "search"), (round(b - a, 2) for a, b in zip(cpu, used)))))


def _round_trip_limit(trials: int, duration: float) -> float:
    """Wall s of ``trials`` lockstep trials of ``duration`` simulated s of bare DDS round trips
    (the null plant answered by an echo controller, at its best real-time factor)."""
    from flexarm_sim.graph import RESET, service_name
    rtf, _ = echo_rtf([sys.executable, str(BENCH_DIR / "null_plant.py")], service_name("null_plant", RESET),
                      "null plant ready")
    return trials * duration / rtf
