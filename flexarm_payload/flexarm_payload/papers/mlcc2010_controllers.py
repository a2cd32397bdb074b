"""MLCC paper arms with both controllers: the paper's SMC and issue 12's tip tracking.

Section 2b of ``docs/reproduction.md``: closed/open of both controllers on the Table 1 and
Table 2 arms, main case and R_p × T grid (the grid is one study with ``controller.control_mode``
as an axis, run by :func:`.mlcc2010.run_grid`); tip tracking's robustness rows (plant with 3
modes per link; payload-estimate error rows through :func:`estimate_error_rows`); the no-load
stability check (motion + 8 s hold); and the plots of :mod:`flexarm_payload.report` (MLCC
Figs. 7-9 style: modes, torques vs the envelope, tip path and error) for tip tracking and for
both controllers at the same payload.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from flexarm_payload.report import compare_closed_loops, write_report
from flexarm_payload.search import SearchConfig, in_process_trial

from .common import Budget, closed_text, kg, log, mm, rel_path, search, summarise, table
from .mlcc2010 import (BIND, CONTROLLERS, MLCC_HOLD, MLCC_PAPER, MLCC_RP, MLCC_T, arm_variant_file,
                       closed_cell, mlcc_config)

TT = "tip_tracking"
LABELS = {"smc": "SMC", TT: "tip tracking"}
#: hold after the motion in the no-load stability check (s); the residual is taken over the last second
NO_LOAD_HOLD = 8.0
#: modes per link of the robustness plant (the arm files have 2; the controllers model 1)
ROBUST_MODES = 3

#: Payload-estimate error rows (issue 12 item 4): (label, search-setting overrides, controller-setting
#: overrides) per case, applied to the tip-tracking main case: the controller's payload estimate is
#: ``payload_estimate_scale`` × the trial payload, with and without the payload identifier.
ESTIMATE_CASES: tuple = tuple(
    (f"estimate ×{scale:g}, identification {'on' if ident else 'off'}", {"payload_estimate_scale": scale},
     {"identification.enabled": ident})
    for ident in (True, False) for scale in (0.5, 1.5))


def _copy_report_plots(files, plots: Path, prefix: str) -> dict:
    copied = {}
    for f in map(Path, files):
        if f.suffix == ".png":
            dst = plots / f"{prefix}_{f.name}"
            shutil.copyfile(f, dst)
            copied[f.stem] = str(dst)
    return copied


def _main_case(arm: str, budget: Budget, scratch: Path, plots: Path) -> dict:
    """The main case of ``arm`` with tip tracking (open loop too, for the report's plots)."""
    log(f"MLCC paper, {arm}: main case, tip tracking")
    cfg = mlcc_config(arm, budget, control_mode=TT)
    folder = scratch / f"{arm}_tip_tracking"
    doc = search(cfg, folder)
    s = summarise(doc)
    s["config"] = cfg
    s["plots"] = _copy_report_plots(write_report(folder, cfg, doc), plots, f"{arm}_tip_tracking")
    return s


def estimate_error_rows(budget: Budget, scratch: Path, cases=ESTIMATE_CASES) -> list:
    """Tip tracking's main case on each arm with each case's setting overrides:
    [(arm, label, summary)] (empty when ``cases`` is, see :data:`ESTIMATE_CASES`)."""
    rows = []
    for arm in MLCC_PAPER:
        base = mlcc_config(arm, budget, control_mode=TT, open_loop=False).to_dict()
        for i, (label, search_over, controller_over) in enumerate(cases):
            cfg = SearchConfig.from_dict({**base, **search_over,
                                          "controller": {**base["controller"], **controller_over}})
            log(f"robustness: {arm}, tip tracking, {label}")
            rows.append((arm, label, summarise(search(cfg, scratch / f"{arm}_tt_estimate_{i}"))))
    return rows


def run_robust_plant(budget: Budget, scratch: Path) -> dict:
    """Both controllers (1 mode/link) on a plant with :data:`ROBUST_MODES` modes per link:
    {(arm, control_mode): summary}; the SMC search also gives that plant's open loop."""
    out = {}
    for arm in MLCC_PAPER:
        plant = str(arm_variant_file(arm, scratch / "arms", ROBUST_MODES))
        for mode in CONTROLLERS:
            log(f"robustness: {arm}, {LABELS[mode]}, plant {ROBUST_MODES} modes/link")
            cfg = mlcc_config(plant, budget, controller_arm=arm, control_mode=mode, open_loop=(mode == "smc"))
            out[arm, mode] = summarise(search(cfg, scratch / f"{arm}_plant{ROBUST_MODES}_{mode}"))
    return out


def no_load_hold(config: SearchConfig) -> dict:
    """One no-load closed-loop trial of ``config``: max tip error over the trial and over its last second."""
    verdict, rec = in_process_trial(config, 0.0)
    if rec is None:
        return dict(error=str(verdict.extra.get("diverged", "diverged")))
    t, err = np.asarray(rec["t"]), np.asarray(rec["tip_error"])
    keep = t <= config.duration + 1e-12
    t, err = t[keep], err[keep]
    return dict(max_err=float(np.max(err)), residual=float(np.max(err[t >= config.duration - 1.0])),
                passed=verdict.passed)


def run_no_load_hold(budget: Budget, scratch: Path) -> list:
    """The no-load stability check: motion (T = MLCC_T) + :data:`NO_LOAD_HOLD` s of hold, both
    controllers, plant with 2 (the arm file) and :data:`ROBUST_MODES` modes per link."""
    rows = []
    for arm in MLCC_PAPER:
        for n_modes, plant in ((2, arm), (ROBUST_MODES, str(arm_variant_file(arm, scratch / "arms", ROBUST_MODES)))):
            for mode in CONTROLLERS:
                log(f"no-load hold: {arm}, {LABELS[mode]}, plant {n_modes} modes/link")
                cfg = mlcc_config(plant, budget, controller_arm=arm, control_mode=mode, open_loop=False,
                                  hold=NO_LOAD_HOLD)
                rows.append(dict(arm=arm, n_modes=n_modes, mode=mode, **no_load_hold(cfg)))
    return rows


def run_comparison_plots(tables: dict, main_tt: dict, plots: Path) -> dict:
    """SMC vs tip tracking at the same payload (the SMC's and tip tracking's MLCC, when > 0):
    {(arm, which): {plot key: path} or error text}."""
    out = {}
    for arm in MLCC_PAPER:
        smc, tt = tables["main"][arm], main_tt[arm]
        for which, m in (("smc_mlcc", smc["closed"]), ("tt_mlcc", tt["closed"])):
            if not m:
                continue
            log(f"SMC vs tip tracking plots: {arm} at {m:.3f} kg")
            try:
                out[arm, which] = dict(payload=m, paths=compare_closed_loops(
                    {"SMC": smc["config"], "tip tracking": tt["config"]}, m, plots, f"{arm}_smc_vs_tt_{which}"))
            except Exception as exc:  # one failed plot must not lose the section
                out[arm, which] = dict(payload=m, error=f"{type(exc).__name__}: {exc}")
    return out


def run_controllers(budget: Budget, tables: dict, scratch: Path, plots: Path) -> dict:
    """Section 2b's runs; adds tip tracking's main cases to ``tables['grid_by_controller']``."""
    main = {arm: _main_case(arm, budget, scratch, plots) for arm in MLCC_PAPER}
    for arm, s in main.items():
        tables["grid_by_controller"][TT][arm, MLCC_RP, MLCC_T] = s
    return dict(main=main, robust=run_robust_plant(budget, scratch),
                estimate=estimate_error_rows(budget, scratch), hold=run_no_load_hold(budget, scratch),
                compare=run_comparison_plots(tables, main, plots))


# ------------------------------------------------------------------ the document
def _ratio(closed, open_):
    if closed and open_:
        return f"{closed / open_:.2f}"
    return "— (open loop 0 kg)" if closed and open_ is not None else "—"


def _closed(s: dict) -> str:
    return closed_text(s) + (f" ({s['closed_binding']})" if s["closed"] and s["closed_binding"] else "")


def _main_rows(tables: dict, res: dict) -> list:
    rows = []
    for arm in MLCC_PAPER:
        smc, tt = tables["main"][arm], res["main"][arm]
        rows.append((MLCC_PAPER[arm]["table"], f"{kg(smc['open'])} ({smc['open_binding']})",
                     _closed(smc), _ratio(smc["closed"], smc["open"]), _closed(tt), _ratio(tt["closed"], smc["open"])))
    return table(("arm", "open loop [kg]", "SMC [kg]", "SMC closed/open", "tip tracking [kg]",
                  "tip tracking closed/open"), rows)


def _grid_lines(tables: dict, budget: Budget) -> list:
    grid_s, grid_t = (tables["grid_by_controller"][m] for m in CONTROLLERS)
    L = ["Cells: open loop (binding) / SMC / tip tracking [kg], closed/open in parentheses (act = actuator, "
         "acc = accuracy, '0*' = the no-load trial already fails R_p); open loop from the SMC search of the cell.", ""]
    for arm in MLCC_PAPER:
        L += [f"**{MLCC_PAPER[arm]['table']}**", ""]
        rows = []
        for r_p in budget.rp_grid:
            cells = []
            for T in budget.t_grid:
                s, t = grid_s[arm, r_p, T], grid_t[arm, r_p, T]
                cells.append(f"{kg(s['open'], 2)} {BIND[s['open_binding']]} / {closed_cell(s, s['open'])} / "
                             f"{closed_cell(t, s['open'])}")
            rows.append([f"{1e3 * r_p:g} mm"] + cells)
        L += table(["R_p \\ T"] + [f"{T:g} s" for T in budget.t_grid], rows) + [""]
    for arm in MLCC_PAPER:
        for mode, grid in zip(CONTROLLERS, (grid_s, grid_t)):
            rs = [(g["closed"] or 0.0) / grid_s[k]["open"] for k, g in grid.items()
                  if k[0] == arm and grid_s[k]["open"]]
            acc = [k for k in grid if k[0] == arm and grid_s[k]["open_binding"] == "accuracy"]
            above = [k for k in acc if (grid[k]["closed"] or 0.0) > (grid_s[k]["open"] or 0.0)]
            L.append(f"* {MLCC_PAPER[arm]['table']}, {LABELS[mode]}: closed/open "
                     + (f"{min(rs):.2f}–{max(rs):.2f} (median {float(np.median(rs)):.2f}) over the {len(rs)} cells "
                        "with an open-loop MLCC > 0" if rs else "— (no cell with an open-loop MLCC > 0)")
                     + (f"; closed loop above open loop in {len(above)} of the {len(acc)} cells where the open "
                        "loop is accuracy-limited." if acc else "; no cell with an accuracy-limited open loop."))
    return L + [""]


def _robust_lines(tables: dict, res: dict) -> list:
    rows = []
    for arm in MLCC_PAPER:
        smc, tt = res["robust"][arm, "smc"], res["robust"][arm, TT]
        rows.append((MLCC_PAPER[arm]["table"], f"plant {ROBUST_MODES} modes/link (controllers 1)",
                     f"{kg(smc['open'])} ({smc['open_binding']})", _closed(smc),
                     _ratio(smc["closed"], smc["open"]), _closed(tt), _ratio(tt["closed"], smc["open"])))
        for a, label, s in res["estimate"]:
            if a == arm:
                o = tables["main"][arm]["open"]
                rows.append((MLCC_PAPER[arm]["table"], label, f"{kg(o)}", "—", "—",
                             _closed(s), _ratio(s["closed"], o)))
    L = ["### Robustness of tip tracking", "",
         f"Main case (R_p = {1e3 * MLCC_RP:g} mm, {MLCC_T:g} s + {MLCC_HOLD:g} s hold); closed/open against the "
         "open loop of the same plant.", ""]
    L += table(("arm", "case", "open loop [kg]", "SMC [kg]", "SMC closed/open", "tip tracking [kg]",
                "tip tracking closed/open"), rows)
    L += ["", "* **Payload estimate ×0.5 / ×1.5: not run.** The search on this commit sets the controller's "
          "payload estimate to the trial payload and has no setting for an estimate relative to it; the rows are "
          "added by listing cases in `mlcc2010_controllers.ESTIMATE_CASES` once the payload identifier "
          "(issue 12 item 2) brings one." if not res["estimate"] else "",
          "* **Sensor noise: not run.** The in-process trial runner has no sensor noise; the plant node's "
          "`position_noise_std` / `velocity_noise_std` / `strain_noise_std` act only through the ROS graph, whose "
          "search takes minutes per controller (section 4), too long for this document's budget.", ""]
    return L


def _hold_lines(res: dict) -> list:
    rows = []
    for r in res["hold"]:
        vals = ((f"diverged: {r['error'][:50]}", "—", "—") if "error" in r else
                (mm(r["max_err"]), f"{r['residual']:.1e}", "yes" if r["passed"] else "no"))
        rows.append((MLCC_PAPER[r["arm"]]["table"], r["n_modes"], LABELS[r["mode"]]) + vals)
    return ([f"### No-load stability: {MLCC_T:g} s motion + {NO_LOAD_HOLD:g} s hold", "",
             "Closed loop at no load; residual = largest tip error over the last second of the hold.", ""]
            + table(("arm", "plant modes/link", "controller", "max tip error [mm]", "residual, last second [m]",
                     f"within R_p = {1e3 * MLCC_RP:g} mm"), rows) + [""])


def _plot_lines(res: dict, doc_path: Path) -> list:
    L = ["### Plots (MLCC Figs. 7–9 style)", ""]
    for arm, s in res["main"].items():
        links = ", ".join(f"[{Path(p).stem.replace(f'{arm}_tip_tracking_', '')}]({rel_path(p, doc_path)})"
                          for p in s["plots"].values())
        L.append(f"* {MLCC_PAPER[arm]['table']}, tip tracking vs open loop at their MLCCs: {links}")
    for (arm, which), c in res["compare"].items():
        head = f"* {MLCC_PAPER[arm]['table']}, SMC vs tip tracking at {c['payload']:.3f} kg " \
               f"({'the SMC' if which == 'smc_mlcc' else 'tip tracking'}'s MLCC): "
        L.append(head + (f"failed ({c['error']})" if "error" in c else
                         ", ".join(f"[{k}]({rel_path(str(p), doc_path)})" for k, p in c["paths"].items())))
    return L + [""]


def controllers_section(tables: dict, res: dict, budget: Budget, doc_path: Path) -> list:
    """Section 2b of ``docs/reproduction.md`` (markdown lines) from :func:`run_controllers`."""
    L = ["## 2b. Both controllers: the SMC and tip tracking (issue 12)", "",
         "Same plant (2 modes/link), nominal model (1 mode/link), reference, verdict and envelope clamp; "
         "`controller.control_mode` = `smc` (section 2) or `tip_tracking` (slow quasi-static feed-forward, "
         "deflection-compensated joint reference, compliant collocated joint loop; default gains); the payload "
         "estimate follows the trial payload.", "", "### Main case", ""]
    L += _main_rows(tables, res) + ["", f"### R_p × T grid (quintic, T s + {MLCC_HOLD:g} s hold)", ""]
    return L + _grid_lines(tables, budget) + _robust_lines(tables, res) + _hold_lines(res) + _plot_lines(res, doc_path)
