"""Soak: N lockstep trials through ``flexarm-plant`` + ``flexarm-controller``, their memory sampled.

    .venv/bin/python bench/soak.py [--trials N] [--warmup W]        (make soak)

Each trial is started as the search starts one (controller reset, then plant reset) on the
default arm, 3 s at 1 kHz, and ends when the controller's diagnostics answer the last sample.
After every trial the resident set size of both processes is read (psutil when installed,
else ``VmRSS`` in ``/proc/<pid>/status``). Prints the RSS after the warm-up trials and at the
end and the growth per trial after the warm-up (least-squares slope), and writes them to
``bench-results.json`` under ``"soak"`` (the file's other keys are kept). Not part of the tests.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[1]
if str(REPO_ROOT) not in sys.path:
    sys.path.insert(0, str(REPO_ROOT))
# the ROS environment of the benchmarks, before rclpy is imported (see bench/run.py)
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ["ROS_DOMAIN_ID"] = os.environ.get("FLEXARM_BENCH_DOMAIN_ID", "201")
os.environ.pop("_ROS_WHEELS_BOOTSTRAP_COMPLETE", None)
os.environ["PYTHONUNBUFFERED"] = "1"

import numpy as np  # noqa: E402

from bench.bench_plant import BIN, DURATION, PERIOD_NS, Deadline, Proc, RosClient  # noqa: E402
from bench.run import RESULTS, machine_info  # noqa: E402

#: trials of the default soak (about 5 min here) and the warm-up trials left out of the growth
TRIALS, WARMUP = 120, 10
#: wall-clock limit of one trial (s)
TRIAL_TIMEOUT = 60.0


def rss_kb(pid: int) -> int:
    """Resident set size of process ``pid`` in kB."""
    try:
        import psutil
        return psutil.Process(pid).memory_info().rss // 1024
    except ImportError:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for process {pid}")


def growth_per_trial(samples: list[int]) -> float:
    """Least-squares slope (kB per trial) of the RSS samples."""
    if len(samples) < 2:
        return float("nan")
    return float(np.polyfit(np.arange(len(samples)), np.asarray(samples, dtype=float), 1)[0])


def soak(trials: int, warmup: int) -> dict:
    from std_msgs.msg import Float64MultiArray
    from flexarm_sim.graph import CONTROLLER_DIAGNOSTICS, CONTROLLER_RESET, PLANT_RESET, STREAM

    end_ns = int(DURATION * 1e9) - PERIOD_NS  # the last sample the controller answers
    state = {"t_ns": None}

    def setup(node):
        state["sub"] = node.create_subscription(
            Float64MultiArray, CONTROLLER_DIAGNOSTICS.name,
            lambda msg: state.update(t_ns=int(round(msg.data[0] * 1e9))), STREAM)

    rss = {"plant": [], "controller": []}
    started = time.monotonic()
    with tempfile.TemporaryDirectory(prefix="flexarm-soak-") as logs, \
            Proc([str(BIN / "flexarm-plant"), "--ros-args", "-p", "arm:=mlcc_table1"], logs, "plant ready",
                 Deadline(60)) as plant, \
            Proc([str(BIN / "flexarm-controller"), "--ros-args", "-p", f"run_duration:={DURATION}"], logs,
                 "controller ready", Deadline(60)) as controller:
        ros = RosClient("soak", (CONTROLLER_RESET, PLANT_RESET), setup)
        try:
            plant.wait_ready()
            controller.wait_ready()
            for k in range(trials):
                deadline = Deadline(TRIAL_TIMEOUT)
                ros.trigger(CONTROLLER_RESET, deadline)
                state["t_ns"] = None
                ros.trigger(PLANT_RESET, deadline)
                ros.spin_until(lambda: state["t_ns"] is not None and state["t_ns"] < end_ns, deadline,
                               f"trial {k}'s first answers")
                ros.spin_until(lambda: state["t_ns"] >= end_ns, deadline, f"the end of trial {k}")
                for name, proc in (("plant", plant), ("controller", controller)):
                    rss[name].append(rss_kb(proc.proc.pid))
                if (k + 1) % 10 == 0:
                    print(f"trial {k + 1}/{trials}: RSS plant {rss['plant'][-1]} kB, "
                          f"controller {rss['controller'][-1]} kB", flush=True)
        finally:
            ros.close()
    figures = {"trials": trials, "warmup_trials": warmup, "trial_sim_s": DURATION,
               "wall_s": round(time.monotonic() - started, 1)}
    for name, samples in rss.items():
        after = samples[warmup:] if len(samples) > warmup else samples
        figures[f"{name}_rss_after_warmup_kb"] = after[0]
        figures[f"{name}_rss_end_kb"] = samples[-1]
        figures[f"{name}_growth_kb_per_trial"] = round(growth_per_trial(after), 2)
    figures["rss_samples_kb"] = rss
    return figures


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=TRIALS, help=f"lockstep trials (default {TRIALS})")
    parser.add_argument("--warmup", type=int, default=WARMUP,
                        help=f"first trials left out of the growth (default {WARMUP})")
    args = parser.parse_args(argv)
    if args.trials < 2 or not 0 <= args.warmup < args.trials - 1:
        parser.error("need --trials >= 2 and 0 <= --warmup < trials - 1")
    figures = soak(args.trials, args.warmup)
    for name in ("plant", "controller"):
        print(f"{name}: RSS {figures[f'{name}_rss_after_warmup_kb']} kB after {args.warmup} warm-up trials, "
              f"{figures[f'{name}_rss_end_kb']} kB after {args.trials}; "
              f"growth {figures[f'{name}_growth_kb_per_trial']} kB per trial", flush=True)
    doc = json.loads(RESULTS.read_text()) if RESULTS.exists() else {}
    doc["soak"] = dict(machine=machine_info(), **figures)
    RESULTS.write_text(json.dumps(doc, indent=2, default=str) + "\n")
    print(f"wrote {RESULTS.relative_to(REPO_ROOT)} (soak)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
