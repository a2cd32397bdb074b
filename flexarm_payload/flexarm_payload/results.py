"""Search results on disk: ``results.json`` (summary and every trial) and ``trials.csv``.

Both files are rewritten atomically after every trial, so an interrupted search leaves
them readable; a re-run with the same configuration digest in the same folder resumes.
A trial's ``bag`` is its path relative to the output folder (``trials/trial_000_0.0000kg``),
so a moved folder resumes too. A ``results.json`` that is not a search's results (not an
object, ``trials`` not a list of trial rows) is refused with the reason, like an unreadable
one: the search stops and the file is left as it is.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
import time
from pathlib import Path
from typing import Callable, Optional

import numpy as np

from .verdict import TrialVerdict

__all__ = ["RESULTS_FILE", "TRIALS_FILE", "TRIAL_COLUMNS", "ResultsStore", "atomic_write",
           "verdict_row"]

RESULTS_FILE, TRIALS_FILE = "results.json", "trials.csv"
TRIAL_COLUMNS = ("index", "payload_kg", "passed", "binding_constraint", "max_deviation_m",
                 "max_torque_ratio", "saturation_time_s", "first_violation_s", "bag")


def atomic_write(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` through a temporary file and a rename (never half written)."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    with os.fdopen(fd, "w") as fh:
        fh.write(text)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)


def verdict_row(index: int, verdict: TrialVerdict, bag: Optional[str]) -> dict:
    """One trial as a results row (a diverged trial's non-finite figures become None)."""
    finite = lambda v: v if v is None or math.isfinite(v) else None  # noqa: E731
    return {"index": index, "payload_kg": verdict.payload, "passed": verdict.passed,
            "binding_constraint": verdict.binding_constraint,
            "max_deviation_m": finite(verdict.max_deviation),
            "max_torque_ratio": finite(verdict.max_torque_ratio),
            "saturation_time_s": finite(verdict.saturation_time),
            "first_violation_s": verdict.first_violation_time, "bag": bag,
            "diverged": verdict.extra.get("diverged")}


class ResultsStore:
    """``results.json`` + ``trials.csv`` in an output folder, rewritten atomically.

    ``config``: the search configuration (anything with ``digest()``, ``to_dict()``, ``arm``,
    ``accuracy_bound`` and the ``controller`` settings dict, e.g. a
    :class:`~flexarm_payload.search.SearchConfig`). A folder holding a search with another
    configuration digest is refused.
    """

    def __init__(self, out_dir, config):
        self.dir = Path(out_dir)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.config = config
        self.rows: list[dict] = []
        self.summary: dict = {}
        existing = self.dir / RESULTS_FILE
        if existing.exists():
            try:
                old = json.loads(existing.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise ValueError(f"{existing} is unreadable ({exc}); move it away to start afresh") from None
            problem = _shape_problem(old)
            if problem:
                raise ValueError(f"{existing} is not a search's results ({problem}); "
                                 "move it away to start afresh")
            if old.get("config_digest") != config.digest():
                raise ValueError(f"{self.dir} holds a search with another configuration; "
                                 "choose another output folder or delete it")
            self.rows = list(old["trials"])
            self.summary = {k: v for k, v in old.items() if k not in ("trials",)}

    def finished(self, bag_ok: Callable[[str], bool] = lambda bag: True) -> dict:
        """payload → row of the trials already done (whose bag, if any, is complete);
        ``bag_ok`` gets the bag's path in the output folder."""
        return {row["payload_kg"]: row for row in self.rows
                if row["bag"] is None or bag_ok(str(self.dir / row["bag"]))}

    def add_trial(self, verdict: TrialVerdict, bag: Optional[str]) -> dict:
        """Add a finished trial; ``bag``: its bag's path (absolute, or relative to the
        working directory), stored relative to the output folder."""
        if bag is not None:
            bag = os.path.relpath(Path(bag).resolve(), self.dir.resolve())
        row = verdict_row(len(self.rows), verdict, bag)
        self.rows.append(row)
        self.write(status="running")
        return row

    def write(self, status: str, **summary) -> None:
        self.summary.update(summary)
        trajectory = {k.split(".", 1)[1]: v for k, v in self.config.controller.items()
                      if k.startswith("trajectory.")}
        doc = {"mlcc_open_loop_kg": None, "mlcc_closed_loop_kg": None,
               "binding_constraint_open_loop": None, "binding_constraint_closed_loop": None}
        doc.update(self.summary)
        doc.update({"status": status, "arm": self.config.arm, "trajectory": trajectory,
                    "accuracy_bound_m": self.config.accuracy_bound,
                    "config_digest": self.config.digest(), "config": self.config.to_dict(),
                    "updated": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "trials": self.rows})
        self.document = doc
        atomic_write(self.dir / RESULTS_FILE, json.dumps(doc, indent=2, default=_json_default) + "\n")
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=TRIAL_COLUMNS)
        writer.writeheader()
        for row in sorted(self.rows, key=lambda r: r["index"]):
            writer.writerow({k: ("" if row[k] is None else row[k]) for k in TRIAL_COLUMNS})
        atomic_write(self.dir / TRIALS_FILE, buf.getvalue())


def _shape_problem(doc) -> Optional[str]:
    """What makes ``doc`` (a parsed results.json) not a search's results; None if nothing."""
    if not isinstance(doc, dict):
        return f"a JSON {type(doc).__name__}, not an object"
    rows = doc.get("trials")
    if not isinstance(rows, list):
        return f"'trials' is {type(rows).__name__}, not a list"
    for i, row in enumerate(rows):
        if not (isinstance(row, dict) and isinstance(row.get("payload_kg"), (int, float))
                and isinstance(row.get("passed"), bool) and isinstance(row.get("bag", ""), (str, type(None)))
                and all(k in row for k in TRIAL_COLUMNS)):
            return f"trial {i} is not a trial row with {', '.join(TRIAL_COLUMNS)}"
    return None


def _json_default(value):
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        return value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return str(value)
    raise TypeError(f"not JSON serialisable: {value!r}")
