"""Figures and tables of an identification: measured signals against the simulation with the arm file's and the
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


def _fmt(value, digits=4) -> str:
    return "—" if value is None or (isinstance(value, float) and not math.isfinite(value)) else f"{value:.{digits}g}"


def parameter_table(report: dict) -> str:
    """Markdown: arm file's value, identified value ± standard error, per fitted parameter."""
    lines = ["| parameter | arm file | start | identified | std. error | at bound |", "|---|---|---|---|---|---|"]
    for p in report["parameters"]:
        doc = 1.0 if p["kind"] == "scale" else p["documented"]
        lines.append(f"| `{p['name']}` ({p['description']}) | {_fmt(doc)} | {_fmt(p['initial'])} | "
                     f"{_fmt(p['estimate'])} | {_fmt(p['std_error'], 2)} | {'yes' if p['at_bound'] else ''} |")
    return "\n".join(lines)


def fit_summary(report: dict) -> str:
    """Markdown: the fit's cost, budget and status, and its errors on the fitted run, start → identified."""
    t_end = report.get("t_end")
    span = "the whole run" if t_end is None else f"the first {t_end:g} s"
    lines = [f"Fitted on {span} of `{report['feedback']}`: cost {report['cost_before']:.4g} → "
             f"{report['cost_after']:.4g} in {report['function_evaluations']} evaluations and "
             f"{report['jacobian_evaluations']} Jacobians ({report['wall_s']:.0f} s wall, one simulation "
             f"{report['one_simulation_s']:.1f} s median); status {report['status']}: {report['message']}", ""]
    before, after = report["rms_error_before"], report["rms_error_after"]
    errors = ", ".join(f"{k} {_fmt(before[k])} → {_fmt(after[k])}" for k in before)
    lines.append(f"Errors on the fitted run, start → identified (rad, A, Hz; ring-down features as "
                 f"|simulated − measured|): {errors}")
    features = report.get("features") or {}
    if features:
        lines += ["", "Ring-down features in the residual (measured, scale): " +
                  ", ".join(f"{k} {_fmt(v[0])} ({_fmt(v[1], 2)})" for k, v in features.items())]
    return "\n".join(lines)


def validation_table(report: dict) -> str:
    """Markdown: the validation metrics on the other run, arm file against identified, with targets."""
    val = report["validation"]
    doc, ide = val["validation_documented"], val["validation_identified"]
    lines = [f"Validation on `{val['feedback']}` (identified on `{report['feedback']}`):", "",
             "| metric | target | arm file | identified |", "|---|---|---|---|"]
    for sd, si in zip(doc["stages"], ide["stages"]):
        s = sd["stage"]
        lines.append(f"| stage {s} RMS hub-angle error (deg) | ≤ 0.5 | {sd['hub_rms_error_deg']:.3f} | "
                     f"{si['hub_rms_error_deg']:.3f} |")
        lines.append(f"| stage {s} RMS deflection-signal error (% of its RMS) | ≤ 30 | "
                     f"{sd['deflection_rms_error_percent']:.1f} | {si['deflection_rms_error_percent']:.1f} |")
        lines.append(f"| stage {s} RMS current error (A) | ≤ 0.05 | {sd['current_rms_error_a']:.4f} | "
                     f"{si['current_rms_error_a']:.4f} |")
    from .validate import TARGETS, target_modes
    targeted = {(link, mode): f"{100 * TARGETS[key]:.0f} %" for link, mode, key in target_modes(len(doc["stages"]))}
    for md, mi in zip(doc["ringdown"], ide["ringdown"]):
        meas = md["measured"].get("frequency_hz")
        lines.append(f"| link {md['link']} mode {md['mode']} ring-down frequency (Hz), measured {_fmt(meas)} | "
                     f"{targeted.get((md['link'], md['mode']), '—')} | {_fmt(md['simulated'].get('frequency_hz'))} "
                     f"({_pct(md['frequency_rel_error'])}) | {_fmt(mi['simulated'].get('frequency_hz'))} "
                     f"({_pct(mi['frequency_rel_error'])}) |")
        lines.append(f"| link {md['link']} mode {md['mode']} ring-down damping ratio, measured "
                     f"{_fmt(md['measured'].get('damping'), 3)} | — | {_fmt(md['simulated'].get('damping'), 3)} | "
                     f"{_fmt(mi['simulated'].get('damping'), 3)} |")
    lines.append(f"| locked-joint frequencies (Hz) | — | "
                 f"{', '.join(f'{f:.2f}' for f in doc['locked_joint_frequencies_hz'])} | "
                 f"{', '.join(f'{f:.2f}' for f in ide['locked_joint_frequencies_hz'])} |")
    met = [sum(t["pass"] for t in v["targets"]) for v in (doc, ide)]
    lines.append(f"| targets met | {len(doc['targets'])} | {met[0]} | {met[1]} |")
    return "\n".join(lines)


def validation_cost(validation: dict) -> float:
    """½ Σ (metric / target)² over a validation's targets (the residual's scales): a fit's cost on
    the run it was not fitted to. ``validation``: one of ``validation_documented`` /
    ``validation_identified``."""
    from .validate import TARGETS
    cost = 0.0
    for stage in validation["stages"]:
        cost += (stage["hub_rms_error_deg"] / TARGETS["hub_rms_deg"]) ** 2
        cost += (stage["deflection_rms_error_percent"] / TARGETS["deflection_rms_percent"]) ** 2
        cost += (stage["current_rms_error_a"] / TARGETS["current_rms_a"]) ** 2
    for target in validation["targets"]:
        if "ring-down" in target["target"]:
            cost += (target["value"] / target["limit"]) ** 2
    return 0.5 * cost


def rounds_table(reports: dict) -> str:
    """Markdown: one row per fit (``reports``: fit name → its identify.json with a validation):
    parameters, start, budget, own-run cost, targets met and cost on the other run."""
    lines = ["| fit | parameters | start | evaluations / Jacobians | cost start → end (own run) | status | "
             "targets met on the other run (arm file / identified) | cost on the other run (arm file / identified) |",
             "|---|---|---|---|---|---|---|---|"]
    kinds = ("validation_documented", "validation_identified")
    for name, rep in reports.items():
        val = rep["validation"]
        met = [sum(t["pass"] for t in val[k]["targets"]) for k in kinds]
        cost = [validation_cost(val[k]) for k in kinds]
        start = ", ".join(f"{k} {v:g}" for k, v in rep["start"].items()) or "arm file"
        lines.append(f"| `{name}`: {rep['feedback']} → {val['feedback']} | "
                     f"{', '.join(p['name'] for p in rep['parameters'])} | {start} | "
                     f"{rep['function_evaluations']} / {rep['jacobian_evaluations']} | "
                     f"{rep['cost_before']:.4g} → {rep['cost_after']:.4g} | {rep['status']} | "
                     f"{met[0]} / {met[1]} | {cost[0]:.4g} / {cost[1]:.4g} |")
    return "\n".join(lines)


def _pct(rel) -> str:
    return "—" if rel is None or not math.isfinite(rel) else f"{100 * rel:.2f} %"   # 10.03 % is not 10 %
