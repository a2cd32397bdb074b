"""Study report: heatmaps of the MLCC and of closed/open over two axes, and a Markdown table."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .table import RESULT_COLUMNS, read_table

__all__ = ["heatmap", "write_study_report"]

QUANTITIES = {"mlcc_closed_loop_kg": "closed-loop MLCC (kg)",
              "mlcc_open_loop_kg": "open-loop MLCC (kg)",
              "closed_over_open": "closed / open"}


def _fmt(v, digits=3) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "—"
    return f"{v:.{digits}g}" if isinstance(v, float) else str(v)


def _levels(rows, axis):
    seen = []
    for r in rows:
        if r[axis] not in seen:
            seen.append(r[axis])
    return seen


def heatmap(rows, x_axis: str, y_axis: str, quantity: str, path, title: str = "") -> Path:
    """One heatmap of ``quantity`` over two axes (mean over the cells that share a pixel)."""
    xs, ys = _levels(rows, x_axis), _levels(rows, y_axis)
    grid = np.full((len(ys), len(xs)), np.nan)
    for (j, y), (i, x) in itertools.product(enumerate(ys), enumerate(xs)):
        vals = [r[quantity] for r in rows if r[x_axis] == x and r[y_axis] == y
                and r[quantity] is not None]
        if vals:
            grid[j, i] = float(np.mean(vals))
    fig = Figure(figsize=(1.6 + 1.1 * len(xs), 1.4 + 0.6 * len(ys)))
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    im = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
    ax.set_xticks(range(len(xs)), [_fmt(x) for x in xs])
    ax.set_yticks(range(len(ys)), [_fmt(y) for y in ys])
    ax.set_xlabel(x_axis)
    ax.set_ylabel(y_axis)
    for (j, i), v in np.ndenumerate(grid):
        ax.text(i, j, _fmt(float(v)), ha="center", va="center", color="w", fontsize=8)
    fig.colorbar(im, ax=ax, label=QUANTITIES.get(quantity, quantity))
    ax.set_title(title or QUANTITIES.get(quantity, quantity), fontsize=10)
    fig.tight_layout()
    path = Path(path)
    fig.savefig(path, dpi=110)
    return path


def write_study_report(out_dir, x_axis: str = None, y_axis: str = None) -> Path:
    """``report.md`` and ``plots/*.png`` of a study folder (default axes: the first two)."""
    out = Path(out_dir)
    rows = read_table(out)
    axes = [c for c in rows[0] if c not in RESULT_COLUMNS] if rows else []
    lines = [f"# Study `{out.name}`", "", f"{len(rows)} cells; "
             f"{sum(r['status'] != 'complete' for r in rows)} failed.", ""]
    if len(axes) >= 2 or (x_axis and y_axis):
        x_axis, y_axis = x_axis or axes[0], y_axis or axes[1]
        (out / "plots").mkdir(exist_ok=True)
        for q in QUANTITIES:
            png = heatmap(rows, x_axis, y_axis, q, out / "plots" / f"{q}_{x_axis}_{y_axis}.png")
            lines += [f"![{QUANTITIES[q]}](plots/{png.name})", ""]
    head = axes + ["open-loop MLCC (kg)", "closed-loop MLCC (kg)", "closed/open", "binding (open / closed)",
                   "trials", "wall (s)", "status"]
    lines += ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        lines.append("| " + " | ".join(
            [_fmt(r[a]) for a in axes]
            + [_fmt(r["mlcc_open_loop_kg"], 4), _fmt(r["mlcc_closed_loop_kg"], 4),
               _fmt(r["closed_over_open"]),
               f"{r['binding_constraint_open_loop'] or '—'} / {r['binding_constraint_closed_loop'] or '—'}",
               _fmt(r["n_trials"]), _fmt(r["wall_s"], 2),
               r["status"] if r["status"] == "complete" else f"failed: {r['error']}"]) + " |")
    path = out / "report.md"
    path.write_text("\n".join(lines) + "\n")
    return path

