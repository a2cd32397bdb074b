"""``make demo``: the whole suite on the default arm (MLCC paper Table 1), as separate processes.

Starts the plant, the controller and the payload search as three ROS 2
processes talking over DDS on this machine, prints the search's progress,
then the open- and closed-loop MLCC with their binding constraints, and
writes bags, results and plots under ``out/demo`` (or ``FLEXARM_DEMO_OUT``).
It does so for each controller of :data:`CONTROLLERS`: the parameters file's own
(the sliding-mode controller, the MLCC paper's baseline) in ``out/demo``, then
``control_mode: tip_tracking`` in ``out/demo/tip_tracking``, and prints both side by side.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

#: the demo's parameters file, relative to the package's source folder or its installed share folder
PARAMS_FILE = Path("config") / "demo.yaml"
#: (control_mode, label, output subfolder): the parameters file's controller first, as it is
CONTROLLERS = (("smc", "sliding-mode control (MLCC paper)", ""),
               ("tip_tracking", "tip tracking (issue 12)", "tip_tracking"))


def params_file() -> Path:
    """The demo's parameters file: in the source tree (editable install), else in the package's
    share folder of the ament index (colcon install)."""
    source = Path(__file__).resolve().parent.parent / PARAMS_FILE
    if source.exists():
        return source
    from ament_index_python.packages import get_package_share_directory
    return Path(get_package_share_directory("flexarm_payload")) / PARAMS_FILE


def graph_env(domain_id: str) -> dict:
    """Environment for node processes: this machine only, the given DDS domain."""
    env = dict(os.environ, PYTHONUNBUFFERED="1", ROS_DOMAIN_ID=str(domain_id),
               ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    return env


def run_graph_search(params: Path, out: Path, logs: Path, env: dict, search_log=None,
                     timeout: float | None = None, controller_args=()) -> int:
    """Plant and controller processes, then the search process until it ends; its exit status.

    ``controller_args``: further ``--ros-args`` of the controller (e.g. ``-p control_mode:=...``). Node logs go to ``logs``; the search's output to ``search_log`` (a file object) or the
    terminal. The nodes are stopped with SIGTERM (then killed) whatever happens: graph.init makes
    it a clean shutdown, and unlike SIGINT it is not ignored by a process started in the background.
    """
    bin_dir = Path(sys.executable).parent
    logs.mkdir(parents=True, exist_ok=True)
    args = ["--ros-args", "--params-file", str(params)]
    nodes, handles = [], []
    try:
        for name in ("plant", "controller"):
            handles.append(open(logs / f"{name}.log", "w"))
            extra = list(controller_args) if name == "controller" else []
            nodes.append(subprocess.Popen([str(bin_dir / f"flexarm-{name}"), *args, *extra], env=env,
                                          stdout=handles[-1], stderr=subprocess.STDOUT))
        search = subprocess.run([str(bin_dir / "flexarm-search"), *args, "-p", f"output_dir:={out}"],
                                env=env, stdout=search_log, stderr=subprocess.STDOUT if search_log else None,
                                timeout=timeout)
        return search.returncode
    finally:
        for proc in nodes:
            proc.send_signal(signal.SIGTERM)
        for proc in nodes:
            try:
                proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait()
        for fh in handles:
            fh.close()


def _search_one(params: Path, out: Path, env: dict, control_mode: str):
    """One graph search with the given control mode and its report; (summary, plots) or None."""
    from .cli import config_from_sections, load_params_file
    from .report import write_report
    sections = load_params_file(params)
    args = () if sections.get("controller", {}).get("control_mode", "smc") == control_mode else \
        ("-p", f"control_mode:={control_mode}")
    sections.setdefault("controller", {})["control_mode"] = control_mode
    status = run_graph_search(params, out, out / "logs", env, controller_args=args)
    if status != 0:
        print(f"search failed (status {status}); node logs in {out / 'logs'}", file=sys.stderr)
        return None, status
    summary = json.loads((out / "results.json").read_text())
    return (summary, write_report(out, config_from_sections(sections), summary)), 0


def _kg(value) -> str:
    return "none" if value is None else f"{value:.3f} kg"


def main() -> int:
    env = graph_env(os.environ.get("ROS_DOMAIN_ID", "42"))
    root = Path(os.environ.get("FLEXARM_DEMO_OUT", "out/demo"))
    params = params_file()
    print(f"flexarm demo: plant + controller + search on ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} "
          f"(localhost only), parameters {params}, output {root}", flush=True)
    rows = []
    for mode, label, sub in CONTROLLERS:
        out = root / sub if sub else root
        print(f"\n--- {label}: control_mode {mode}, output {out}", flush=True)
        result, status = _search_one(params, out, env, mode)
        if result is None:
            return status
        summary, files = result
        rows.append((label, summary))
        print(f"trials: {len(summary['trials'])} bags in {out / 'trials'}; results {out / 'results.json'}, "
              f"{out / 'trials.csv'}; report {out / 'summary.md'}; {len(files)} plots in {out / 'plots'}")
    print("\n=== flexarm demo: MLCC paper Table 1 arm ===")
    summary = rows[0][1]
    print(f"open-loop MLCC:   {_kg(summary['mlcc_open_loop_kg'])} (binding: {summary['binding_constraint_open_loop']})")
    for label, summary in rows:
        closed, open_ = summary["mlcc_closed_loop_kg"], summary["mlcc_open_loop_kg"]
        ratio = f", closed/open {closed / open_:.2f}" if closed is not None and open_ else ""
        print(f"closed-loop MLCC: {_kg(closed)} (binding: {summary['binding_constraint_closed_loop']}{ratio}), {label}")
    print("paper, Table 1: 4.51 / 3.63 = 1.24")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
