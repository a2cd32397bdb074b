"""``make demo``: the whole suite on the default arm (MLCC paper Table 1), as separate processes.

Starts the plant, the controller and the payload search as three ROS 2
processes talking over DDS on this machine, prints the search's progress,
then the open- and closed-loop MLCC with their binding constraints, and
writes bags, results and plots under ``out/demo`` (or ``FLEXARM_DEMO_OUT``).
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

CONFIG = Path(__file__).resolve().parent.parent / "config" / "demo.yaml"


def _params_file() -> Path:
    if CONFIG.exists():
        return CONFIG
    share = Path(sys.prefix) / "share" / "flexarm_payload" / "config" / "demo.yaml"
    return share


def main() -> int:
    os.environ.setdefault("ROS_DOMAIN_ID", "42")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never leave this machine
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
    out = Path(os.environ.get("FLEXARM_DEMO_OUT", "out/demo"))
    params = _params_file()
    bin_dir = Path(sys.executable).parent
    logs = out / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    print(f"flexarm demo: plant + controller + search on ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']} "
          f"(localhost only), parameters {params}, output {out}", flush=True)
    nodes = []
    try:
        for name in ("plant", "controller"):
            log = open(logs / f"{name}.log", "w")
            nodes.append(subprocess.Popen([str(bin_dir / f"flexarm-{name}"), "--ros-args", "--params-file",
                                           str(params)], env=env, stdout=log, stderr=subprocess.STDOUT))
        search = subprocess.run([str(bin_dir / "flexarm-search"), "--ros-args", "--params-file", str(params),
                                 "-p", f"output_dir:={out}"], env=env)
        if search.returncode != 0:
            print(f"search failed (status {search.returncode}); node logs in {logs}", file=sys.stderr)
            return search.returncode
    finally:
        for proc in nodes:
            proc.send_signal(signal.SIGINT)
        for proc in nodes:
            try:
                proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
    from .cli import config_from_sections, load_params_file
    from .report import write_report
    summary = json.loads((out / "results.json").read_text())
    files = write_report(out, config_from_sections(load_params_file(params)), summary)
    ratio = (summary["mlcc_closed_loop_kg"] / summary["mlcc_open_loop_kg"]
             if summary["mlcc_open_loop_kg"] and summary["mlcc_closed_loop_kg"] is not None else None)
    print("\n=== flexarm demo: MLCC paper Table 1 arm ===")
    for label, key in (("open-loop MLCC:  ", "open_loop"), ("closed-loop MLCC:", "closed_loop")):
        value = summary[f"mlcc_{key}_kg"]
        text = "none (fails at the smallest payload)" if value is None else f"{value:.3f} kg"
        print(f"{label} {text} (binding: {summary[f'binding_constraint_{key}']})")
    if ratio:
        print(f"closed/open:      {ratio:.2f}  (paper, Table 1: 4.51/3.63 = 1.24)")
    print(f"trials: {len(summary['trials'])} bags in {out / 'trials'}; results {out / 'results.json'}, "
          f"{out / 'trials.csv'}; report {out / 'summary.md'}; {len(files)} plots in {out / 'plots'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
