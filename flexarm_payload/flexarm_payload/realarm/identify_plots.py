"""Figures of an identification: measured signals against the simulation with the arm file's and the
identified parameters (matplotlib's Agg canvas: no display needed)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

#: (signal prefix, axis label, factor from SI to the plotted unit)
_ROWS = (("hub", "hub angle (deg)", 180.0 / math.pi), ("deflection", "deflection signal (deg)", 180.0 / math.pi),
         ("current", "current (A)", 1.0))


def comparison_figure(t, measured: dict, simulated: dict, title: str, path) -> Path:
    """One column per stage, rows hub angle / deflection signal / current: the measured signal and
    each simulation of ``simulated`` (label -> signals of the same names)."""
    stages = sorted({int(name[-1]) for name in measured})
    fig = Figure(figsize=(5.5 * len(stages), 7.5), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(_ROWS), len(stages), sharex=True, squeeze=False)
    styles = ("-", "--", ":")
    for col, stage in enumerate(stages):
        for row, (prefix, label, factor) in enumerate(_ROWS):
            ax = axes[row][col]
            name = f"{prefix}{stage}"
            if name not in measured:
                ax.set_visible(False)
                continue
            ax.plot(t, np.asarray(measured[name]) * factor, color="0.2", lw=1.0, label="measured")
            for k, (sim_label, signals) in enumerate(simulated.items()):
                ax.plot(t, np.asarray(signals[name]) * factor, ls=styles[k % len(styles)], lw=1.0, label=sim_label)
            ax.set_ylabel(label)
            ax.grid(True, lw=0.3)
            if row == 0:
                ax.set_title(f"stage {stage}")
        axes[-1][col].set_xlabel("time (s)")
    axes[0][0].legend(loc="best", fontsize=8)
    fig.suptitle(title)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    return path
