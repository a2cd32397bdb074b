"""Parameter-study benchmark: the 24-cell MLCC sensitivity grid on Dask distributed.

    .venv/bin/python -m bench.bench_study

``flexarm_payload/config/studies/mlcc_rp_T_grid.yaml`` (2 arms x 4 R_p x 3 motion times)
run three ways in the same process: the serial loop over ``run_cell`` (the baseline, kernels
warm), then on a 1-worker and a 2-worker ``LocalCluster``. Each cluster is started and its
workers warmed up first (timed apart: ``study_cluster_startup_s``), then the study runs on
it through its scheduler address (the code path of ``--scheduler``), in a fresh folder.

* study_speedup_2_workers: wall(1 worker) / wall(2 workers); target >= 1.8 on 2 cores.
* study_task_overhead_pct: (wall(1 worker) - wall(serial)) / wall(serial) in %, i.e. the
  per-task overhead relative to a cell's time; target < 5 %.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

from distributed import Client

from flexarm_payload.study import load_study, run_cell, run_study
from flexarm_payload.study.run import WarmUp, local_cluster, warm_up

STUDY = Path(__file__).resolve().parents[1] / "flexarm_payload/config/studies/mlcc_rp_T_grid.yaml"


def result(name, value, unit, baseline=None, baseline_name="", higher_is_better=True, **extra):
    return dict(name=name, value=value, unit=unit, baseline=baseline, baseline_name=baseline_name,
                higher_is_better=higher_is_better, **extra)


def _timed_on_cluster(study, workers) -> tuple:
    """(start-up and warm-up time, study time) on a fresh LocalCluster of ``workers``."""
    t0 = time.perf_counter()
    with local_cluster(workers) as cluster, Client(cluster) as client:
        client.register_plugin(WarmUp())
        startup = time.perf_counter() - t0
        with tempfile.TemporaryDirectory() as out:
            t1 = time.perf_counter()
            rows = run_study(study, out, scheduler=cluster.scheduler_address, log=lambda _m: None)
            wall = time.perf_counter() - t1
    assert all(r["status"] == "complete" for r in rows)
    return startup, wall


def run() -> list:
    study = load_study(STUDY)
    n = len(study.cells)
    warm_up()
    t0 = time.perf_counter()
    for cell in study.cells:
        run_cell(cell.config.to_dict(), cell.coordinates)
    serial = time.perf_counter() - t0
    startup_1, one = _timed_on_cluster(study, 1)
    startup_2, two = _timed_on_cluster(study, 2)
    return [
        result("study_speedup_2_workers", one / two, "x (1 worker / 2 workers)", 1.0,
               "1 worker (same run)", True, cells=n, wall_1_worker_s=one, wall_2_workers_s=two,
               wall_serial_s=serial),
        result("study_task_overhead_pct", 100.0 * (one - serial) / serial, "% of a cell's time", None,
               "", False, cells=n, per_task_overhead_s=(one - serial) / n, mean_cell_s=serial / n),
        result("study_2_workers_wall_s", two, "s", serial, "serial loop over run_cell", False, cells=n),
        result("study_cluster_startup_s", startup_2, "s", None, "", False, workers=2,
               startup_1_worker_s=startup_1),
    ]


if __name__ == "__main__":
    for r in run():
        print(r)
