"""Figure helpers of the paper studies (matplotlib's Agg canvas: no display needed)."""

from __future__ import annotations

from pathlib import Path

from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure


def figure(figsize=(8, 5), dpi=110) -> Figure:
    """A new figure with constrained layout on an Agg canvas."""
    fig = Figure(figsize=figsize, dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save(fig: Figure, path: Path) -> Path:
    """Write ``fig`` to ``path`` at the figure's own dpi; returns the path."""
    fig.savefig(path)
    return Path(path)
