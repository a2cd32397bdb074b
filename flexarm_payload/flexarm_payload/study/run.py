"""Running a study: every cell is one in-process MLCC search, a task on Dask distributed.

The client ships each cell's search configuration (``SearchConfig.to_dict()``: settings,
not arrays) to a worker, which rebuilds the :class:`~flexarm_payload.search.SearchConfig`, runs
:func:`~flexarm_payload.search.run_search` into a scratch folder and returns the search's
``results.json`` document and the cell's row. The client writes them under the study folder,
so workers need no shared file system. A ``LocalCluster`` on this machine is the default;
with a scheduler address the same code runs on any Dask cluster (``distributed.Client``).

Layout of the study folder::

    study.json                  the study (name, axes, cell digests)
    cells/<digest>/results.json one search, as flexarm-mlcc writes it
    cells/<digest>/cell.json    the cell's row (also for a failed cell: its error)
    results.parquet, results.csv one row per finished cell (rewritten after every cell)

A cell whose ``cell.json`` says ``complete`` is not run again: an interrupted study resumes.
"""

from __future__ import annotations

import json
import os
import socket
import tempfile
import time
import traceback
from pathlib import Path
from typing import Callable, Optional

import dask
from distributed import Client, LocalCluster, WorkerPlugin, as_completed

from ..results import atomic_write
from ..search import SearchConfig, run_search
from .spec import Cell, Study
from .table import write_table

__all__ = ["WORKER_CONFIG", "WarmUp", "local_cluster", "run_cell", "run_study", "warm_up"]

CELL_FILE = "cell.json"
STUDY_FILE = "study.json"


def warm_up() -> None:
    """Compile (or load from numba's cache) the trial kernels: one short closed-loop trial."""
    from ..search import in_process_trial
    in_process_trial(SearchConfig(controller={"run_duration": 0.01}), 0.0)


class WarmUp(WorkerPlugin):
    """Warms up every worker when it joins, so no cell pays the compilation."""

    name = "flexarm-warm-up"

    def setup(self, worker):
        warm_up()


#: Dask settings for workers that run long CPU-bound cells: the sampling profiler and the
#: fast event-loop ticks and monitors take the GIL from the cell every few milliseconds
WORKER_CONFIG = {"distributed.worker.profile.enabled": False,
                 "distributed.admin.tick.interval": "1s",
                 "distributed.admin.system-monitor.interval": "2s",
                 "distributed.worker.memory.monitor-interval": "1s"}


def local_cluster(workers: int) -> LocalCluster:
    """The default cluster: ``workers`` single-threaded worker processes on 127.0.0.1,
    configured with :data:`WORKER_CONFIG`."""
    with dask.config.set(WORKER_CONFIG):
        return LocalCluster(n_workers=int(workers), threads_per_worker=1, processes=True,
                            host="127.0.0.1", dashboard_address=None)


def run_cell(config_values: dict, coordinates: dict) -> dict:
    """One cell (the Dask task): its row, with the search's results document under ``results``.

    Never raises: a failing search is a row with ``status: failed`` and the error.
    """
    t0 = time.perf_counter()
    row = dict(coordinates)
    row.update(worker=f"{socket.gethostname()}:{os.getpid()}")
    try:
        config = SearchConfig.from_dict(config_values)
        with tempfile.TemporaryDirectory(prefix="flexarm-cell-") as scratch:
            doc = run_search(config, scratch, log=lambda _msg: None)
        row.update(_summary_of(doc), status="complete", error=None)
        row["results"] = doc
    except Exception as exc:  # noqa: BLE001 - a failing cell is recorded, the study goes on
        row.update(status="failed", error=f"{type(exc).__name__}: {exc}",
                   traceback=traceback.format_exc(limit=8), results=None)
    row["wall_s"] = time.perf_counter() - t0
    return row


def _summary_of(doc: dict) -> dict:
    open_kg, closed_kg = doc.get("mlcc_open_loop_kg"), doc.get("mlcc_closed_loop_kg")
    closed = doc.get("closed_loop") or {}
    return {"mlcc_open_loop_kg": open_kg, "mlcc_closed_loop_kg": closed_kg,
            "closed_over_open": (closed_kg / open_kg if open_kg and closed_kg is not None else None),
            "binding_constraint_open_loop": doc.get("binding_constraint_open_loop"),
            "binding_constraint_closed_loop": doc.get("binding_constraint_closed_loop"),
            "closed_loop_status": closed.get("status"), "n_trials": closed.get("n_trials")}


def _finished_row(folder: Path, cell: Cell) -> Optional[dict]:
    try:
        row = json.loads((folder / CELL_FILE).read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return row if row.get("status") == "complete" and row.get("cell") == cell.digest else None


def _store(folder: Path, cell: Cell, row: dict) -> dict:
    folder.mkdir(parents=True, exist_ok=True)
    doc = row.pop("results", None)
    row["cell"] = cell.digest
    if doc is not None:
        atomic_write(folder / "results.json", json.dumps(doc, indent=2, default=str) + "\n")
    atomic_write(folder / CELL_FILE, json.dumps(row, indent=2, default=str) + "\n")
    return row


def run_study(study: Study, out_dir, *, scheduler: Optional[str] = None, workers: int = 2,
              log: Callable[[str], None] = print) -> list:
    """Run every unfinished cell of ``study``; returns the rows of all cells, in cell order.

    ``scheduler``: address of a running Dask scheduler (``tcp://host:8786``); None starts a
    ``LocalCluster`` of ``workers`` single-threaded worker processes on this machine.
    """
    out = Path(out_dir)
    (out / "cells").mkdir(parents=True, exist_ok=True)
    atomic_write(out / STUDY_FILE, json.dumps(
        {"name": study.name, "digest": study.digest,
         "axes": [{"name": a.name, "parameters": list(a.parameters),
                   "values": [list(v) for v in a.values]} for a in study.axes],
         "cells": [{"cell": c.digest, **c.coordinates} for c in study.cells]},
        indent=2, default=str) + "\n")
    rows = {c.digest: _finished_row(out / "cells" / c.digest, c) for c in study.cells}
    todo = [c for c in study.cells if rows[c.digest] is None]
    log(f"study {study.name}: {len(study.cells)} cells, {len(study.cells) - len(todo)} finished, "
        f"{len(todo)} to run")
    if todo:
        _run_on_dask(study, todo, out, rows, scheduler, workers, log)
    write_table(out, study, [rows[c.digest] for c in study.cells if rows[c.digest] is not None])
    return [rows[c.digest] for c in study.cells]


def _run_on_dask(study, todo, out, rows, scheduler, workers, log) -> None:
    cluster = local_cluster(workers) if scheduler is None else None
    try:
        with Client(scheduler or cluster) as client:
            client.register_plugin(WarmUp())
            futures = [client.submit(run_cell, cell.config.to_dict(), cell.coordinates, pure=False,
                                     key=f"cell-{cell.digest}") for cell in todo]
            by_key = {f.key: cell for f, cell in zip(futures, todo)}
            _collect(as_completed(futures), by_key, study, out, rows, len(todo), log)
    finally:
        if cluster is not None:
            cluster.close()


def _collect(futures, by_key, study, out, rows, total, log) -> None:
    t0, done, failed = time.perf_counter(), 0, 0
    for future in futures:
        cell = by_key[future.key]
        row = _store(out / "cells" / cell.digest, cell, future.result())
        rows[cell.digest] = row
        done += 1
        failed += row["status"] != "complete"
        elapsed = time.perf_counter() - t0
        eta = elapsed / done * (total - done)
        log(f"[{done}/{total}] {cell.coordinates}: {row['status']}"
            f"{'' if row['status'] == 'complete' else ' (' + row['error'] + ')'}; "
            f"elapsed {elapsed:.0f} s, ETA {eta:.0f} s, failures {failed}")
        write_table(out, study, [rows[c.digest] for c in study.cells if rows[c.digest] is not None])
