"""Report of an MLCC search: the MLCC paper's figures (Figs. 4–9) and a Markdown summary.

:func:`write_report` reads ``results.json`` of a finished search (or takes the
summary that :func:`flexarm_payload.search.run_search` returned), recomputes
in-process, deterministically, the signals it needs —

* the open-loop prescribed-motion response (:func:`flexarm_payload.openloop.
  open_loop_response`, the model the open-loop MLCC iteration uses) at the
  open-loop MLCC and at no load;
* the closed-loop trials (:func:`flexarm_payload.search.in_process_trial`, the
  same trial the search ran: plant with its modes per link, controller and
  observer with theirs) at the closed-loop MLCC and at no load —

and writes into ``out_dir``::

    plots/modes_open_vs_closed.png   Fig. 4/7  modal coordinates q_f, open vs closed loop
    plots/torques_envelope.png       Fig. 5/8  joint torques with the DC-motor envelope
    plots/observer_estimates.png     Fig. 6    observer estimate vs true modal rates
    plots/tip_path.png               Fig. 9    desired vs actual tip path, deviation vs R_p
    plots/mlcc_trials.png            the closed-loop search trials
    summary.md                       summary table, per-trial table, links to the plots

A missing MLCC (None) skips what needs it, with a note in ``summary.md``.
Matplotlib is used through its Agg canvas only (no pyplot, no GUI).

Command line: ``python -m flexarm_payload.report OUT_DIR`` (the configuration
is read back from ``OUT_DIR/results.json``).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from flexarm_control.settings import trajectory_spec
from flexarm_sim import FlexibleArm, torque_envelope

from .openloop import open_loop_response
from .results import RESULTS_FILE
from .search import SearchConfig, in_process_trial

__all__ = ["write_report", "compare_closed_loops", "PLOT_FILES", "SUMMARY_FILE"]

PLOTS_DIR, SUMMARY_FILE = "plots", "summary.md"
PLOT_FILES = {
    "modes": "modes_open_vs_closed.png",
    "torques": "torques_envelope.png",
    "observer": "observer_estimates.png",
    "tip": "tip_path.png",
    "trials": "mlcc_trials.png",
}
PLOT_TITLES = {
    "modes": "Modal coordinates q_f, open vs closed loop (Figs. 4, 7)",
    "torques": "Joint torques and DC-motor envelope (Figs. 5, 8)",
    "observer": "Observer estimates vs true modal rates (Fig. 6)",
    "tip": "End-effector path and deviation (Fig. 9)",
    "trials": "Closed-loop search trials",
}
DPI = 120
C_OPEN, C_CLOSED, C_REF, C_BOUND = "tab:blue", "tab:orange", "black", "tab:red"


# ------------------------------------------------------------------ signals
@dataclass
class _Run:
    """One recomputed run on its own time grid (rows k, t_k)."""

    kind: str                    # "open" | "closed"
    payload: float
    t: np.ndarray
    q: np.ndarray                # (k, n_dof) plant coordinates
    qd: np.ndarray
    tau: np.ndarray              # (k, nj) applied torque
    tip: np.ndarray
    tip_ref: np.ndarray
    env_lo: np.ndarray           # (k, nj) τ_L at the joint rates of this run
    env_hi: np.ndarray           # (k, nj) τ_U
    tau_raw: Optional[np.ndarray] = None      # closed loop: commanded before the clamp
    qd_f_hat: Optional[np.ndarray] = None     # closed loop: observer estimate (controller modes)
    verdict: object = None
    name: Optional[str] = None                # label instead of "open/closed loop" (controller comparisons)
    color: Optional[str] = None

    @property
    def deviation(self) -> np.ndarray:
        return np.linalg.norm(self.tip - self.tip_ref, axis=1)

    @property
    def label(self) -> str:
        if self.name:
            return f"{self.name}, {self.payload:.3f} kg"
        return f"{'open' if self.kind == 'open' else 'closed'} loop, {self.payload:.3f} kg"


@dataclass
class _Context:
    config: SearchConfig
    doc: dict
    nj: int
    plant_modes: tuple
    ctrl_modes: int
    traj_duration: float
    runs: dict = field(default_factory=dict)      # (kind, payload) -> _Run
    notes: list = field(default_factory=list)

    def run(self, kind: str, payload) -> Optional[_Run]:
        return None if payload is None else self.runs.get((kind, _key(payload)))


def _key(m: float) -> float:
    return round(float(m), 12)


def _open_run(arm0: FlexibleArm, config: SearchConfig, payload: float) -> _Run:
    """Prescribed-motion response exactly as the open-loop MLCC computes it."""
    arm = arm0.with_payload(float(payload), 0.0)
    resp = open_loop_response(arm, config.trajectory(), config.control_period)
    nj = arm.n_joints
    params = config.plant_params(payload)
    lo, hi = torque_envelope(resp.qd[:, :nj], params.motor_limits())
    return _Run("open", float(payload), resp.t, resp.q, resp.qd, resp.tau, resp.tip, resp.tip_ref,
                lo, hi)


def _closed_run(config: SearchConfig, payload: float, nj: int) -> _Run:
    """The search's in-process closed-loop trial (same verdict as the trial row)."""
    verdict, rec = in_process_trial(config, float(payload))
    params = config.plant_params(payload)
    lo, hi = torque_envelope(rec["qd"][:, :nj], params.motor_limits())
    return _Run("closed", float(payload), np.asarray(rec["t"]), np.asarray(rec["q"]),
                np.asarray(rec["qd"]), np.asarray(rec["tau"]), np.asarray(rec["tip"]),
                np.asarray(rec["tip_ref"]), lo, hi, tau_raw=np.asarray(rec["tau_raw"]),
                qd_f_hat=np.asarray(rec["qd_f_hat"]), verdict=verdict)


def _compute_runs(ctx: _Context, mlcc_ol, mlcc_cl) -> None:
    config = ctx.config
    arm0 = FlexibleArm(config.plant_params(0.0))
    todo = []
    if config.open_loop:
        todo += [("open", m) for m in (mlcc_ol, 0.0) if m is not None]
    todo += [("closed", m) for m in (mlcc_cl, 0.0) if m is not None]
    for kind, m in todo:
        if (kind, _key(m)) in ctx.runs:
            continue
        try:
            run = _open_run(arm0, config, m) if kind == "open" else _closed_run(config, m, ctx.nj)
        except Exception as exc:  # a failed recomputation skips its plots, noted in summary.md
            ctx.notes.append(f"The {kind}-loop run at {m:.4f} kg could not be recomputed "
                             f"({type(exc).__name__}: {exc}); plots needing it are incomplete.")
            continue
        ctx.runs[(kind, _key(m))] = run


# -------------------------------------------------------------------- plots
def _figure(figsize=(8, 5)) -> Figure:
    fig = Figure(figsize=figsize, dpi=DPI, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Figure, path: Path) -> Path:
    fig.savefig(path, dpi=DPI)
    return path


def _figure_legend(fig: Figure, axes) -> None:
    """One legend for the whole figure (entries of ``axes``, deduplicated), below the panels."""
    entries = {}
    for ax in np.atleast_1d(axes):
        for h, lab in zip(*ax.get_legend_handles_labels()):
            entries.setdefault(lab, h)
    handles, labels = list(entries.values()), list(entries)
    fig.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 5),
               fontsize=8.5, frameon=False)


def _end_of_motion(ax, ctx: _Context) -> None:
    ax.axvline(ctx.traj_duration, color="0.6", lw=0.8, ls=":", zorder=0)


def _plot_modes(ctx: _Context, ol: Optional[_Run], cl: Optional[_Run], path: Path,
                what: str = "open vs closed loop") -> Path:
    ncol = max(ctx.plant_modes)
    fig = _figure((max(8.0, 4.6 * ncol), 2.6 * ctx.nj + 0.6))
    axes = np.atleast_2d(fig.subplots(ctx.nj, ncol, sharex=True, squeeze=False))
    offsets = ctx.nj + np.concatenate([[0], np.cumsum(ctx.plant_modes)[:-1]]).astype(int)
    for i in range(ctx.nj):
        for j in range(ncol):
            ax = axes[i, j]
            if j >= ctx.plant_modes[i]:
                ax.set_axis_off()
                continue
            col = offsets[i] + j
            for run, color in ((ol, C_OPEN), (cl, C_CLOSED)):
                if run is not None:
                    ax.plot(run.t, 1e3 * run.q[:, col], color=run.color or color, lw=1.2, label=run.label)
            _end_of_motion(ax, ctx)
            modelled = j < ctx.ctrl_modes
            ax.set_title(f"link {i + 1}, mode {j + 1}"
                         + (" (controller model)" if modelled else " (plant only, unmodelled)"),
                         fontsize=10, color="black" if modelled else "tab:purple")
            ax.set_ylabel(f"$q_{{{i + 1}{j + 1}}}$ [mm]")
            ax.grid(alpha=0.3)
            if i == ctx.nj - 1:
                ax.set_xlabel("time [s]")
    axes[0, 0].legend(fontsize=8, loc="best")
    fig.suptitle(f"Flexible modes at the MLCC payloads: {what} (dotted: end of motion)", fontsize=11)
    return _save(fig, path)


def _plot_torques(ctx: _Context, ol: Optional[_Run], cl: Optional[_Run], path: Path) -> Path:
    runs = [r for r in (ol, cl) if r is not None]
    fig = _figure((max(8.0, 4.6 * len(runs) + 0.4), 2.6 * ctx.nj + 0.6))
    axes = fig.subplots(ctx.nj, len(runs), sharex=True, squeeze=False)
    for c, run in enumerate(runs):
        color = run.color or (C_OPEN if run.kind == "open" else C_CLOSED)
        for i in range(ctx.nj):
            ax = axes[i, c]
            if run.tau_raw is not None:
                ax.plot(run.t, run.tau_raw[:, i], color="0.55", lw=0.8,
                        label="commanded (before clamp)")
            ax.plot(run.t, run.tau[:, i], color=color, lw=1.3,
                    label="applied τ" if run.kind == "closed" else "required τ (eq. 2-I)")
            ax.plot(run.t, run.env_hi[:, i], color=C_BOUND, ls="--", lw=1.0, label="$τ_U$")
            ax.plot(run.t, run.env_lo[:, i], color="tab:green", ls="--", lw=1.0, label="$τ_L$")
            _end_of_motion(ax, ctx)
            ax.set_title(f"{run.label}: joint {i + 1}", fontsize=10)
            ax.set_ylabel(f"$τ_{i + 1}$ [N·m]")
            ax.grid(alpha=0.3)
            if i == ctx.nj - 1:
                ax.set_xlabel("time [s]")
    _figure_legend(fig, axes[0, :])
    fig.suptitle("Joint torques with the speed-dependent DC-motor envelope "
                 "$τ_{U,L} = ±K_1 − K_2\\,\\dot q$ (dashed)", fontsize=11)
    return _save(fig, path)


def _plot_observer(ctx: _Context, runs: list, path: Path) -> Path:
    sel = _controller_mode_index(ctx)
    nrow = len(sel)
    fig = _figure((max(8.0, 4.6 * len(runs) + 0.4), 2.4 * nrow + 0.6))
    axes = fig.subplots(nrow, len(runs), sharex=True, squeeze=False)
    for c, run in enumerate(runs):
        for r, (link, mode, col) in enumerate(sel):
            ax = axes[r, c]
            true = run.qd[:, col]
            est = run.qd_f_hat[:, r]
            n = min(true.size, est.size)
            rms = float(np.sqrt(np.mean((est[:n] - true[:n]) ** 2)))
            ax.plot(run.t[:n], 1e3 * true[:n], color="black", lw=1.3, label="true (plant)")
            ax.plot(run.t[:n], 1e3 * est[:n], color="tab:red", lw=1.0, ls="--",
                    label="observer estimate")
            _end_of_motion(ax, ctx)
            load = "no load" if run.payload == 0 else f"load {run.payload:.3f} kg"
            ax.set_title(f"{load}: link {link + 1}, mode {mode + 1} "
                         f"(RMS error {1e3 * rms:.3g} mm/s)", fontsize=10)
            ax.set_ylabel(f"$\\dot q_{{{link + 1}{mode + 1}}}$ [mm/s]")
            ax.grid(alpha=0.3)
            if r == nrow - 1:
                ax.set_xlabel("time [s]")
    _figure_legend(fig, axes[0, :])
    fig.suptitle("Sliding-mode observer: estimated vs actual elastic rates, closed loop "
                 "with and without load", fontsize=11)
    return _save(fig, path)


def _controller_mode_index(ctx: _Context) -> list:
    """(link, mode, column in q) of the plant coordinates the controller's modes stand for."""
    out, off = [], ctx.nj
    for i, m in enumerate(ctx.plant_modes):
        out += [(i, j, off + j) for j in range(min(m, ctx.ctrl_modes))]
        off += m
    return out


def _normals(path: np.ndarray) -> np.ndarray:
    d = np.gradient(path, axis=0)
    # where the path is at rest (start/end), borrow the nearest moving direction
    speed = np.linalg.norm(d, axis=1)
    moving = speed > 1e-9 * max(float(speed.max()), 1e-300)
    if moving.any():
        idx = np.flatnonzero(moving)
        nearest = idx[np.clip(np.searchsorted(idx, np.arange(len(d))), 0, idx.size - 1)]
        d = d[nearest]
    else:
        d = np.tile([1.0, 0.0], (len(d), 1))
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    return np.stack([-d[:, 1], d[:, 0]], axis=1)


def _nice_gain(x: float) -> float:
    if not math.isfinite(x) or x <= 1:
        return 1.0
    e = 10 ** math.floor(math.log10(x))
    return float(max(v * e for v in (1, 2, 5) if v * e <= x))


def _plot_tip(ctx: _Context, runs: dict, path: Path, what: str = "open vs closed loop") -> Path:
    r_p = ctx.config.accuracy_bound
    fig = _figure((11, 5))
    ax_p, ax_d = fig.subplots(1, 2, width_ratios=[1, 1.25])
    ref_run = next(iter(runs.values()))
    ref = ref_run.tip_ref
    extent = float(np.ptp(ref, axis=0).max()) or 1.0
    at_mlcc = [r for k, r in runs.items() if k.endswith("mlcc")]
    peak = max([float(np.max(r.deviation)) for r in at_mlcc] + [r_p])
    gain = _nice_gain(0.06 * extent / peak) if math.isfinite(peak) and peak > 0 else 1.0
    nrm = _normals(ref)
    ax_p.plot(ref[:, 0], ref[:, 1], color=C_REF, lw=1.6, label="desired path")
    for sign in (1, -1):
        band = ref + sign * gain * r_p * nrm
        ax_p.plot(band[:, 0], band[:, 1], color=C_BOUND, lw=0.8, ls=":",
                  label="$R_p$ band" if sign == 1 else None)
    for key, color in (("open_mlcc", C_OPEN), ("closed_mlcc", C_CLOSED)):
        run = runs.get(key)
        if run is None:
            continue
        shown = run.tip_ref + gain * (run.tip - run.tip_ref)
        ax_p.plot(shown[:, 0], shown[:, 1], color=run.color or color, lw=1.2, label=f"actual, {run.label}")
    ax_p.plot(*ref[0], "o", color=C_REF, ms=5)
    ax_p.plot(*ref[-1], "s", color=C_REF, ms=5)
    ax_p.set_aspect("equal", adjustable="datalim")
    ax_p.set_xlabel("x [m]")
    ax_p.set_ylabel("y [m]")
    ax_p.set_title("End-effector path (o start, ■ goal)" +
                   (f"\ndeviations and $R_p$ band magnified ×{gain:g}" if gain > 1 else ""),
                   fontsize=10)
    ax_p.grid(alpha=0.3)
    ax_p.legend(fontsize=7.5, loc="best")

    styles = {"open_mlcc": (C_OPEN, "-", 1.4), "open_none": (C_OPEN, "--", 0.9),
              "closed_mlcc": (C_CLOSED, "-", 1.4), "closed_none": (C_CLOSED, "--", 0.9)}
    for key, run in runs.items():
        color, ls, lw = styles[key]
        color = run.color or color
        label = run.label if run.payload or run.name else f"{run.kind} loop, no load"
        ax_d.plot(run.t, 1e3 * run.deviation, color=color, ls=ls, lw=lw,
                  label=f"{label} (max {1e3 * float(np.max(run.deviation)):.2f} mm)")
    ax_d.axhline(1e3 * r_p, color=C_BOUND, ls="--", lw=1.2, label=f"$R_p$ = {1e3 * r_p:g} mm")
    _end_of_motion(ax_d, ctx)
    ax_d.set_ylim(bottom=0)
    ax_d.set_xlabel("time [s]")
    ax_d.set_ylabel("|tip − tip_ref| [mm]")
    ax_d.set_title("Tip deviation vs accuracy bound (dotted: end of motion)", fontsize=10)
    ax_d.grid(alpha=0.3)
    ax_d.legend(fontsize=7.5, loc="best")
    fig.suptitle(f"Desired vs actual end-effector path, {what}", fontsize=11)
    return _save(fig, path)


def _plot_trials(ctx: _Context, trials: list, mlcc_ol, mlcc_cl, path: Path) -> Path:
    r_p = ctx.config.accuracy_bound
    fig = _figure((8, 5))
    ax = fig.subplots()
    pts = [(float(r["payload_kg"]), _num(r.get("max_deviation_m")), bool(r["passed"]),
            int(r.get("index", i)), (_num(r.get("saturation_time_s")) or 0) > 0)
           for i, r in enumerate(trials)]
    finite = [p for p in pts if p[1] is not None and math.isfinite(p[1]) and p[1] > 0]
    devs = [p[1] for p in finite] + [r_p]
    log = max(devs) / min(devs) > 30
    for passed, marker, color, label in ((True, "o", "tab:green", "pass"),
                                         (False, "X", "tab:red", "fail")):
        sel = [p for p in finite if p[2] == passed]
        if sel:
            ax.scatter([p[0] for p in sel], [1e3 * p[1] for p in sel], marker=marker, s=55,
                       color=color, edgecolor="black", linewidth=0.6, zorder=3, label=label)
    sat = [p for p in finite if p[4]]
    if sat:
        ax.scatter([p[0] for p in sat], [1e3 * p[1] for p in sat], marker="o", s=150,
                   facecolor="none", edgecolor="0.3", linewidth=0.9, zorder=2,
                   label="torque saturated")
    for m, d, _, idx, _ in finite:
        ax.annotate(str(idx), (m, 1e3 * d), textcoords="offset points", xytext=(5, 5),
                    fontsize=7, color="0.3")
    ax.axhline(1e3 * r_p, color=C_BOUND, ls="--", lw=1.2, label=f"$R_p$ = {1e3 * r_p:g} mm")
    if mlcc_cl is not None:
        ax.axvline(mlcc_cl, color=C_CLOSED, lw=1.6,
                   label=f"closed-loop MLCC = {mlcc_cl:.4f} kg")
    if mlcc_ol is not None:
        ax.axvline(mlcc_ol, color=C_OPEN, lw=1.2, ls="-.",
                   label=f"open-loop MLCC = {mlcc_ol:.4f} kg")
    if log:
        ax.set_yscale("log")
    ax.set_xlabel("payload [kg]")
    ax.set_ylabel("max tip deviation [mm]" + (" (log)" if log else ""))
    ax.set_title(f"Closed-loop MLCC search: {len(trials)} trials "
                 "(numbers: trial order)", fontsize=11)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


# ------------------------------------------------------------------ summary
def _num(v) -> Optional[float]:
    if v is None or isinstance(v, bool):
        return None
    try:
        return float(v)
    except (TypeError, ValueError):
        return None


def _fmt(v, fmt="{:.4f}", none="—") -> str:
    x = _num(v)
    return none if x is None else fmt.format(x)


def _summary_md(ctx: _Context, mlcc_ol, mlcc_cl, trials: list, plots: dict, elapsed: float) -> str:
    doc, cfg = ctx.doc, ctx.config
    cl = doc.get("closed_loop") or {}
    ol = doc.get("open_loop") or {}
    spec = trajectory_spec(cfg.controller)
    traj = spec["type"] + ": " + ", ".join(f"{k}={v}" for k, v in spec.items() if k != "type")
    ratio = (f"{mlcc_cl / mlcc_ol:.3f}" if mlcc_ol and mlcc_cl is not None else "—")
    mono = cl.get("monotonic")
    rows = [
        ("arm", cfg.arm),
        ("plant modes per link", ", ".join(map(str, ctx.plant_modes))),
        ("controller / observer modes per link", f"{ctx.ctrl_modes} ({cfg.controller['control_mode']})"),
        ("trajectory", traj),
        ("trial duration", f"{cfg.duration:g} s (control period {cfg.control_period:g} s)"),
        ("accuracy bound R_p", f"{1e3 * cfg.accuracy_bound:g} mm"),
        ("open-loop MLCC", _fmt(mlcc_ol, "{:.4f} kg")),
        ("open-loop binding constraint", str(doc.get("binding_constraint_open_loop") or "—")),
        ("closed-loop MLCC", _fmt(mlcc_cl, "{:.4f} kg")),
        ("closed-loop binding constraint", str(doc.get("binding_constraint_closed_loop") or "—")),
        ("closed / open MLCC ratio", ratio),
        ("closed-loop search status", str(cl.get("status", "—"))),
        ("closed-loop bracket", " – ".join(_fmt(v, "{:.4f}") for v in cl.get("bracket_kg", []))
         + (" kg" if cl.get("bracket_kg") else "—")),
        ("number of closed-loop trials", str(cl.get("n_trials", len(trials)))),
        ("pass/fail monotonic in payload", "—" if mono is None else ("yes" if mono else "NO")),
    ]
    if ol:
        rows.insert(8, ("open-loop iteration", f"{len(ol.get('iterations', []))} iterations, "
                        f"{ol.get('stop_reason', '—')}, converged={ol.get('converged')}"))
    out = ["# MLCC search report", "",
           f"Search folder results: `{RESULTS_FILE}` (status: {doc.get('status', '—')}, "
           f"config digest `{doc.get('config_digest', '—')}`).", "",
           "| quantity | value |", "|---|---|"]
    out += [f"| {k} | {v} |" for k, v in rows]
    out += ["", "## Closed-loop trials", ""]
    if trials:
        out += ["| # | payload [kg] | pass | binding | max deviation [mm] | max torque ratio "
                "| saturation time [s] | first violation [s] |",
                "|---:|---:|:---:|---|---:|---:|---:|---:|"]
        for i, r in enumerate(sorted(trials, key=lambda r: r.get("index", 0))):
            out.append(
                f"| {r.get('index', i)} | {_fmt(r.get('payload_kg'))} | "
                f"{'pass' if r.get('passed') else 'FAIL'} | {r.get('binding_constraint') or '—'} | "
                f"{_fmt(_num(r.get('max_deviation_m')) and 1e3 * _num(r.get('max_deviation_m')), '{:.3f}')} | "
                f"{_fmt(r.get('max_torque_ratio'))} | {_fmt(r.get('saturation_time_s'), '{:.3f}')} | "
                f"{_fmt(r.get('first_violation_s'), '{:.3f}')} |")
    else:
        out.append("No closed-loop trials recorded.")
    out += ["", "## Recomputed signals", "",
            "The plots use signals recomputed in-process (deterministic): open-loop prescribed "
            "motion (`open_loop_response`) and closed-loop trials (`in_process_trial`).", ""]
    by_payload = {_key(r["payload_kg"]): r for r in trials if _num(r.get("payload_kg")) is not None}
    for (kind, m), run in sorted(ctx.runs.items()):
        line = (f"- {kind} loop at {m:.4f} kg: max deviation "
                f"{1e3 * float(np.max(run.deviation)):.3f} mm")
        row = by_payload.get(_key(m)) if kind == "closed" else None
        if row is not None and _num(row.get("max_deviation_m")) is not None:
            stored = float(row["max_deviation_m"])
            same = math.isclose(run.verdict.max_deviation, stored, rel_tol=1e-6, abs_tol=1e-9)
            line += (f" (trial {row.get('index')}: {1e3 * stored:.3f} mm, "
                     f"{'matches' if same else 'DIFFERS'})")
        out.append(line)
    out += ["", "## Plots", ""]
    for key, name in PLOT_FILES.items():
        if key in plots:
            out += [f"- [{PLOT_TITLES[key]}]({PLOTS_DIR}/{name})", "",
                    f"  ![{PLOT_TITLES[key]}]({PLOTS_DIR}/{name})", ""]
        else:
            out += [f"- {PLOT_TITLES[key]}: not produced (see notes)", ""]
    if ctx.notes:
        out += ["## Notes", ""] + [f"- {n}" for n in ctx.notes] + [""]
    out += [f"_Report generated in {elapsed:.1f} s._", ""]
    return "\n".join(out)


# --------------------------------------------------------------------- main
def _load(out_dir: Path, summary: Optional[dict]) -> dict:
    path = out_dir / RESULTS_FILE
    doc = {}
    if path.exists():
        doc = json.loads(path.read_text())
    elif summary is None:
        raise FileNotFoundError(f"{path} not found (run the search first, or pass its summary)")
    if summary is not None:
        doc.update(summary)
    return doc


def compare_closed_loops(configs: dict, payload: float, out_dir, prefix: str) -> dict:
    """Two controllers' closed-loop trials at the same ``payload`` in the plots of
    :func:`write_report` (modes, torques vs the envelope, tip path and deviation).

    ``configs``: {label: SearchConfig}, two entries on the same plant and reference (first
    drawn in blue, second in orange). Writes ``out_dir/<prefix>_<plot file>``; returns
    {plot key: path}. A trial that diverges raises (the comparison needs both).
    """
    (name_a, cfg_a), (name_b, cfg_b) = configs.items()
    params = cfg_a.plant_params(0.0)
    ctx = _Context(config=cfg_a, doc={}, nj=params.n_joints,
                   plant_modes=tuple(link.n_modes for link in params.links),
                   ctrl_modes=int(cfg_a.controller["modes_per_link"]),
                   traj_duration=float(cfg_a.trajectory().duration))
    runs = []
    for name, cfg, color in ((name_a, cfg_a, C_OPEN), (name_b, cfg_b, C_CLOSED)):
        run = _closed_run(cfg, payload, ctx.nj)
        run.name, run.color = name, color
        runs.append(run)
    what = f"{name_a} vs {name_b} at {payload:.3f} kg"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {key: out_dir / f"{prefix}_{PLOT_FILES[key]}" for key in ("modes", "torques", "tip")}
    _plot_modes(ctx, runs[0], runs[1], paths["modes"], what=what)
    _plot_torques(ctx, runs[0], runs[1], paths["torques"])
    _plot_tip(ctx, {"open_mlcc": runs[0], "closed_mlcc": runs[1]}, paths["tip"], what=what)
    return paths


def write_report(out_dir, config: Optional[SearchConfig] = None,
                 summary: Optional[dict] = None) -> list:
    """Plots (``out_dir/plots/*.png``) and ``out_dir/summary.md`` of a search.

    ``summary``: the dict returned by :func:`~flexarm_payload.search.run_search`
    (its keys override those of ``results.json``; the trials come from
    ``results.json`` when the summary has none); None reads ``results.json``.
    ``config``: the search's configuration (None: rebuilt from ``results.json``).
    Returns the paths written: the PNGs, then ``summary.md``.
    """
    t0 = time.perf_counter()
    out_dir = Path(out_dir)
    doc = _load(out_dir, summary)
    if config is None:
        if "config" not in doc:
            raise ValueError("no config given and none stored in results.json")
        config = SearchConfig.from_dict(doc["config"])
    plots_dir = out_dir / PLOTS_DIR
    plots_dir.mkdir(parents=True, exist_ok=True)

    mlcc_ol, mlcc_cl = _num(doc.get("mlcc_open_loop_kg")), _num(doc.get("mlcc_closed_loop_kg"))
    trials = list(doc.get("trials") or [])
    params = config.plant_params(0.0)
    ctx = _Context(config=config, doc=doc, nj=params.n_joints,
                   plant_modes=tuple(link.n_modes for link in params.links),
                   ctrl_modes=int(config.controller["modes_per_link"]),
                   traj_duration=float(config.trajectory().duration))
    if doc.get("config_digest") not in (None, config.digest()):
        ctx.notes.append("results.json was written with another configuration (digest "
                         f"{doc.get('config_digest')} ≠ {config.digest()}); the recomputed "
                         "signals follow the configuration given to the report.")
    if mlcc_ol is None:
        ctx.notes.append("No open-loop MLCC" + ("" if config.open_loop else " (open loop disabled)")
                         + ": the open-loop curves are left out of the plots.")
    if mlcc_cl is None:
        ctx.notes.append("No closed-loop MLCC (status "
                         f"{(doc.get('closed_loop') or {}).get('status', 'unknown')}): the "
                         "closed-loop curves at the MLCC are left out of the plots.")
    _compute_runs(ctx, mlcc_ol, mlcc_cl)

    ol, cl = ctx.run("open", mlcc_ol), ctx.run("closed", mlcc_cl)
    written, plots = [], {}

    def emit(key, make):
        try:
            plots[key] = make(plots_dir / PLOT_FILES[key])
            written.append(plots[key])
        except Exception as exc:  # one bad plot must not lose the others
            ctx.notes.append(f"{PLOT_FILES[key]} failed: {type(exc).__name__}: {exc}")

    if ol is None and cl is None:
        ctx.notes.append(f"{PLOT_FILES['modes']} and {PLOT_FILES['torques']} skipped: "
                         "no run at an MLCC payload.")
    else:
        emit("modes", lambda p: _plot_modes(ctx, ol, cl, p))
        emit("torques", lambda p: _plot_torques(ctx, ol, cl, p))

    obs_runs = [r for r in (ctx.run("closed", 0.0), cl) if r is not None]
    obs_runs = list({id(r): r for r in obs_runs}.values())
    if cl is not None and cl.payload == 0.0:
        ctx.notes.append("The closed-loop MLCC is 0 kg: the observer plot has no loaded case.")
    if not (config.controller["control_mode"] == "smc" and config.controller["observer.enabled"]
            and ctx.ctrl_modes > 0):
        ctx.notes.append(f"{PLOT_FILES['observer']} skipped: the controller has no observer "
                         "(control_mode ≠ smc, observer disabled or no modes).")
    elif cl is None or not obs_runs:
        ctx.notes.append(f"{PLOT_FILES['observer']} skipped: needs the closed-loop MLCC run.")
    else:
        emit("observer", lambda p: _plot_observer(ctx, obs_runs, p))

    tip_runs = {k: r for k, r in (("open_mlcc", ol), ("open_none", ctx.run("open", 0.0)),
                                  ("closed_mlcc", cl), ("closed_none", ctx.run("closed", 0.0)))
                if r is not None}
    if ol is None and cl is None:
        ctx.notes.append(f"{PLOT_FILES['tip']} skipped: no run at an MLCC payload.")
    else:
        emit("tip", lambda p: _plot_tip(ctx, tip_runs, p))

    if trials:
        emit("trials", lambda p: _plot_trials(ctx, trials, mlcc_ol, mlcc_cl, p))
    else:
        ctx.notes.append(f"{PLOT_FILES['trials']} skipped: no closed-loop trials recorded.")

    md = out_dir / SUMMARY_FILE
    md.write_text(_summary_md(ctx, mlcc_ol, mlcc_cl, trials, plots, time.perf_counter() - t0))
    return written + [md]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Plots and summary.md of an MLCC search folder.")
    ap.add_argument("out_dir", help="search output folder (with results.json)")
    args = ap.parse_args(argv)
    for path in write_report(args.out_dir):
        print(path)
    return 0


if __name__ == "__main__":
    sys.exit(main())
