"""The study's results table: one row per cell, as Parquet and CSV (rewritten atomically)."""

from __future__ import annotations

import csv
import io
import os
import tempfile
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from ..results import atomic_write

__all__ = ["RESULT_COLUMNS", "read_table", "write_table"]

#: the columns after the axes, in order
RESULT_COLUMNS = ("mlcc_open_loop_kg", "mlcc_closed_loop_kg", "closed_over_open",
                  "binding_constraint_open_loop", "binding_constraint_closed_loop",
                  "closed_loop_status", "n_trials", "wall_s", "worker", "status", "error", "cell")


def _columns(study) -> list:
    return [a.name for a in study.axes] + list(RESULT_COLUMNS)


def write_table(out_dir, study, rows) -> None:
    """``results.parquet`` and ``results.csv`` in ``out_dir`` from the finished cells' rows."""
    out = Path(out_dir)
    columns = _columns(study)
    records = [{c: row.get(c) for c in columns} for row in rows]
    schema = _schema(study, records)
    for rec in records:  # an axis of lists or mappings (e.g. joint angles) is shown as text
        for f in schema:
            if f.type == pa.string() and rec[f.name] is not None:
                rec[f.name] = str(rec[f.name])
    table = pa.Table.from_pylist(records, schema=schema)
    fd, tmp = tempfile.mkstemp(dir=out, prefix=".results.parquet.")
    os.close(fd)
    pq.write_table(table, tmp)
    os.replace(tmp, out / "results.parquet")
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=columns)
    writer.writeheader()
    for rec in records:
        writer.writerow({k: ("" if v is None else v) for k, v in rec.items()})
    atomic_write(out / "results.csv", buf.getvalue())


def _schema(study, records) -> pa.Schema:
    fields = []
    for name in _columns(study):
        values = [r[name] for r in records if r[name] is not None]
        if name in RESULT_COLUMNS:
            kind = {"n_trials": pa.int64()}.get(name, pa.float64() if name in (
                "mlcc_open_loop_kg", "mlcc_closed_loop_kg", "closed_over_open", "wall_s") else pa.string())
        elif values and all(isinstance(v, bool) for v in values):
            kind = pa.bool_()
        elif values and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in values):
            kind = pa.float64()
        else:
            kind = pa.string()
        fields.append(pa.field(name, kind))
    return pa.schema(fields)


def read_table(out_dir) -> list:
    """The rows of ``results.parquet`` as dicts."""
    return pq.read_table(Path(out_dir) / "results.parquet").to_pylist()
