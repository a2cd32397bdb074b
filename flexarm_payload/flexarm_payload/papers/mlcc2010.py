"""MLCC paper (open- and closed-loop maximum load-carrying capacity), reproduced.

Sections 2-4 of ``docs/reproduction.md``: Tables 1 and 2 (open- and closed-loop MLCC on a
documented trajectory and R_p, their ratio, a sensitivity grid over R_p × motion time), the
observer and the unmodelled modes (Figs. 6-7), and the same search through the ROS graph
(plant, controller and search processes) compared trial by trial with the in-process search.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import time
from pathlib import Path

import numpy as np
import yaml

from flexarm_control.defaults import (DEFAULT_K, DEFAULT_LAMBDA, DEFAULT_LAMBDA_P, DEFAULT_OBSERVER_GAINS,
                                      DEFAULT_PHI, PAPER_OBSERVER_GAINS)
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.params import resolve_arm_file

from flexarm_payload.cli import config_from_sections, load_params_file
from flexarm_payload.demo import graph_env, run_graph_search
from flexarm_payload.openloop import open_loop_trial
from flexarm_payload.report import write_report
from flexarm_payload.search import SearchConfig, in_process_trial, run_search
from flexarm_payload.study import run_study, study_from_configs

from .common import (Budget, closed_text, closed_trial_at, kg, log, mm, pct, rel_diff, rel_path, search,
                     summarise, table)

#: the published MLCCs (kg)
MLCC_PAPER = {"mlcc_table1": dict(table="Table 1", open=3.63, closed=4.51),
              "mlcc_table2": dict(table="Table 2", open=2.74, closed=3.87)}
#: the reference motion chosen for the MLCC paper's arms (see the document for the reasons)
MLCC_Q0, MLCC_QF, MLCC_T, MLCC_HOLD, MLCC_RP = [0.0, 0.0], [1.0, 0.5], 2.0, 1.0, 0.01
#: upper end of the closed-loop search on the sensitivity grid (slower motions carry more)
GRID_PAYLOAD_MAX = 40.0
BIND = {"actuator": "act", "accuracy": "acc", None: "?"}
#: the controllers of the grid (``controller.control_mode``): the paper's SMC and issue 12's tip tracking
CONTROLLERS = ("smc", "tip_tracking")
ROS_DOMAIN_ID = "57"


def _sci(x: float) -> str:
    """1000.0 → '1e3' (gains in the text)."""
    mantissa, exponent = f"{x:.0e}".split("e")
    return f"{mantissa}e{int(exponent)}"


#: observer gain sets of section 3: (label, controller settings)
OBSERVER_GAINS = ((f"default (k12 = {_sci(DEFAULT_OBSERVER_GAINS['k12'])})", {}),
                  (f"paper (k12 = {_sci(PAPER_OBSERVER_GAINS['k12'])})",
                   {f"observer.{k}": v for k, v in PAPER_OBSERVER_GAINS.items()}))
#: plants of section 3's unmodelled-mode comparison (the arm files have 2 modes/link)
PLANT_MODE_LABELS = ("2 modes/link (paper)", "1 mode/link")


def arm_variant_file(name: str, folder: Path, n_modes: int) -> Path:
    """A copy of a built-in arm file with ``n_modes`` per link (for a 1-mode plant)."""
    data = yaml.safe_load(resolve_arm_file(name).read_text())
    for link in data["links"]:
        link["n_modes"] = {"value": int(n_modes), "unit": "1",
                           "source": f"flexarm_payload.papers: {name} with {n_modes} mode(s) per link"}
    data["name"] = f"{data.get('name', name)}_{n_modes}mode"
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{name}_{n_modes}mode.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    ArmParams.from_yaml(path)
    return path


def mlcc_config(arm, budget: Budget, *, r_p=MLCC_RP, T=MLCC_T, hold=MLCC_HOLD, controller_arm=None,
                trajectory=None, payload_max=10.0, open_loop=True, **controller) -> SearchConfig:
    """The search of the MLCC paper's arms: plant ``arm``, nominal model ``controller_arm``
    (default: the same arm) with one mode per link, SMC with the documented defaults."""
    traj = trajectory or {"trajectory.type": "quintic", "trajectory.q0": list(MLCC_Q0),
                          "trajectory.qf": list(MLCC_QF), "trajectory.duration": float(T)}
    settings = {"arm": str(controller_arm or arm), "modes_per_link": 1, "control_mode": "smc",
                "run_duration": float(traj["trajectory.duration"]) + float(hold), **traj, **controller}
    return SearchConfig(arm=str(arm), accuracy_bound=float(r_p), payload_min=0.0,
                        payload_max=float(payload_max), coarse_points=budget.coarse_points,
                        tolerance=budget.tolerance, open_loop=open_loop, controller=settings)


def run_tables(budget: Budget, scratch: Path, plots: Path) -> dict:
    """MLCC Tables 1-2: the main case (with the report plots copied into ``plots``), Yao's eq. 28
    as the alternative motion, λ' > 0, and the R_p × T sensitivity grid."""
    out: dict = {"main": {}, "alt": {}, "grid": {}, "lambda_p": {}, "grid_by_controller": {}}
    for arm in MLCC_PAPER:
        log(f"MLCC paper, {arm}: main case")
        cfg = mlcc_config(arm, budget)
        folder = scratch / f"{arm}_main"
        doc = search(cfg, folder)
        s = summarise(doc)
        s["no_load_closed"] = closed_trial_at(doc, 0.0)
        # no-load deviations, open vs closed loop (does the controller improve the accuracy?)
        ol0 = open_loop_trial(cfg.plant_params(), cfg.trajectory(), cfg.accuracy_bound, 0.0)
        cl0 = in_process_trial(cfg, 0.0)[0]
        s.update(no_load_open_dev=ol0.max_deviation, no_load_closed_dev=cl0.max_deviation)
        files = write_report(folder, cfg, doc)
        copied = {}
        for f in files:
            f = Path(f)
            if f.suffix == ".png":
                dst = plots / f"{arm}_{f.name}"
                shutil.copyfile(f, dst)
                copied[f.stem] = str(dst)
        s["plots"] = copied
        s["config"] = cfg
        out["main"][arm] = s
        # the alternative trajectory: Yao eq. 28 with L = 1 m (3 s, ends moving: no hold)
        log(f"MLCC paper, {arm}: Yao eq. 28 trajectory (alternative)")
        alt = mlcc_config(arm, budget, hold=0.0, payload_max=100.0,
                          trajectory={"trajectory.type": "yao1993", "trajectory.a": 0.1,
                                      "trajectory.b": 0.01, "trajectory.duration": 3.0})
        out["alt"][arm] = summarise(search(alt, scratch / f"{arm}_yao28"))
        # the paper's λ' > 0 (eq. 8), a small positive value
        log(f"MLCC paper, {arm}: closed loop with lambda' = +0.05")
        lp = mlcc_config(arm, budget, open_loop=False, lambda_prime=0.05)
        out["lambda_p"][arm] = summarise(search(lp, scratch / f"{arm}_lambda_p"))
        out["grid"][arm, MLCC_RP, MLCC_T] = s                 # the main case
    grid = run_grid(budget, scratch / "grid")
    for mode in CONTROLLERS:
        out["grid_by_controller"][mode] = {key[:3]: g for key, g in grid.items() if key[3] == mode}
    out["grid"].update(out["grid_by_controller"]["smc"])
    out["grid_by_controller"]["smc"] = out["grid"]         # with the SMC's main cases
    return out


def run_grid(budget: Budget, folder: Path, controllers=CONTROLLERS) -> dict:
    """The R_p × T sensitivity grid of both arms (less the main cases) for each controller
    (``controller.control_mode`` as an axis) as one parameter study on Dask
    (:mod:`flexarm_payload.study`, a LocalCluster of one worker per core).
    Returns {(arm, R_p, T, control_mode): summary}."""
    configs = {(arm, r_p, T, mode): mlcc_config(arm, budget, r_p=r_p, T=T, payload_max=GRID_PAYLOAD_MAX,
                                                 control_mode=mode, open_loop=(mode == "smc"))
               for arm in MLCC_PAPER for r_p in budget.rp_grid for T in budget.t_grid for mode in controllers
               if not (r_p == MLCC_RP and T == MLCC_T)}
    log(f"MLCC paper: sensitivity grid, {len(configs)} searches on {os.cpu_count()} Dask workers")
    if folder.exists():
        shutil.rmtree(folder)
    study = study_from_configs("mlcc_rp_T_grid", ("arm", "accuracy_bound", "motion_time", "control_mode"),
                               configs)
    rows = run_study(study, folder, workers=os.cpu_count() or 1, log=lambda _msg: None)
    grid = {}
    for key, cell, row in zip(configs, study.cells, rows):
        if row["status"] != "complete":
            raise RuntimeError(f"grid cell {key} failed: {row['error']}")
        doc = json.loads((folder / "cells" / cell.digest / "results.json").read_text())
        grid[key] = summarise(dict(doc, _seconds=row["wall_s"], _diverged=[]))
    return grid


# ============================================================== 3. observer and unmodelled modes
def _rate_errors(config: SearchConfig, payload: float) -> dict:
    """RMS error of the observer's modal-rate estimate over one closed-loop trial."""
    verdict, rec = in_process_trial(config, payload)
    if rec is None:
        raise FloatingPointError(verdict.extra["diverged"])
    plant = FlexibleArm(config.plant_params(payload))
    ctrl_modes = int(config.controller["modes_per_link"])
    cols = []
    for off, m in zip(plant.mode_offsets(), plant.modes_per_link):
        cols += [off + j for j in range(min(m, ctrl_modes))]
    true = np.asarray(rec["qd"])[:, cols]
    est = np.asarray(rec["qd_f_hat"])
    n = min(true.shape[0], est.shape[0])
    err = est[:n] - true[:n]
    rms = np.sqrt(np.mean(err ** 2, axis=0))
    ref = np.sqrt(np.mean(true[:n] ** 2, axis=0))
    # the unmodelled (plant-only) modes: their largest amplitude
    extra = [off + j for off, m in zip(plant.mode_offsets(), plant.modes_per_link)
             for j in range(ctrl_modes, m)]
    q = np.asarray(rec["q"])
    return dict(payload=payload, rms=tuple(float(x) for x in rms), rms_true=tuple(float(x) for x in ref),
                max_unmodelled=(float(np.max(np.abs(q[:, extra]))) if extra else 0.0),
                max_modelled=float(np.max(np.abs(q[:, cols]))), max_dev=verdict.max_deviation,
                passed=verdict.passed)


def feasible_case(mlcc: dict, arm: str):
    """(R_p, summary): the main case if it has a closed-loop MLCC, else the smallest grid R_p
    at the main motion time that has one (the observer error does not depend on R_p)."""
    s = mlcc["main"][arm]
    if s["closed"]:
        return MLCC_RP, s
    for (a, r_p, T), g in sorted(mlcc["grid"].items(), key=lambda kv: kv[0][1]):
        if a == arm and T == MLCC_T and g["closed"]:
            return r_p, g
    return MLCC_RP, s


def run_observer(budget: Budget, mlcc: dict, scratch: Path) -> dict:
    """MLCC Figs. 6-7: observer errors (default and paper gains) and the unmodelled second mode."""
    out: dict = {"rates": [], "plant_modes": {}, "case": {}}
    for arm in MLCC_PAPER:
        r_p, s = feasible_case(mlcc, arm)
        out["case"][arm] = r_p
        cfg = mlcc_config(arm, budget, r_p=r_p, payload_max=10.0 if r_p == MLCC_RP else GRID_PAYLOAD_MAX)
        loads = [0.0, float(s["closed"])] if s["closed"] else [0.0]
        for gains_name, extra in OBSERVER_GAINS:
            c = (SearchConfig.from_dict({**cfg.to_dict(), "controller": {**cfg.controller, **extra}})
                 if extra else cfg)
            for m in loads:
                log(f"observer: {arm}, {gains_name}, {m:.3f} kg")
                try:
                    r = _rate_errors(c, m)
                    r.update(arm=arm, gains=gains_name)
                except (ValueError, FloatingPointError) as exc:
                    r = dict(arm=arm, gains=gains_name, payload=m, error=str(exc))
                out["rates"].append(r)
    # 1-mode vs 2-mode plant (controller/observer: 1 mode/link, unchanged)
    arms_dir = scratch / "arms"
    for arm in MLCC_PAPER:
        one = arm_variant_file(arm, arms_dir, 1)
        r_p = out["case"][arm]
        for label, plant in zip(PLANT_MODE_LABELS, (arm, str(one))):
            log(f"unmodelled mode: {arm}, plant {label}")
            cfg = mlcc_config(plant, budget, controller_arm=arm, r_p=r_p,
                              payload_max=10.0 if r_p == MLCC_RP else GRID_PAYLOAD_MAX)
            tag = "2mode" if plant == arm else "1mode"
            out["plant_modes"][arm, label] = summarise(search(cfg, scratch / f"{arm}_plant_{tag}"))
    return out


# ============================================================== 4. the ROS graph
def ros_params_file(path: Path, budget: Budget, out_dir: Path) -> Path:
    """One parameters file for the three nodes (the Table 1 main case)."""
    traj = {"type": "quintic", "q0": list(MLCC_Q0), "qf": list(MLCC_QF), "duration": MLCC_T}
    doc = {
        "plant": {"ros__parameters": {"arm": "mlcc_table1", "mode": "lockstep", "control_period": 0.001,
                                      "substeps": 8}},
        "controller": {"ros__parameters": {"arm": "mlcc_table1", "modes_per_link": 1, "control_mode": "smc",
                                           "run_duration": MLCC_T + MLCC_HOLD, "trajectory": traj}},
        "search": {"ros__parameters": {"output_dir": str(out_dir), "accuracy_bound": MLCC_RP,
                                       "payload_min": 0.0, "payload_max": 10.0,
                                       "coarse_points": budget.coarse_points,
                                       "tolerance": budget.ros_tolerance,
                                       "controller_follows_payload": True, "open_loop": True,
                                       "record_bags": False}},
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text("# written by flexarm_payload.papers.mlcc2010 (section 4: the ROS graph)\n"
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


def run_ros(budget: Budget, scratch: Path, timeout: float = 900.0) -> dict:
    """The Table 1 main case through the ROS graph (three processes) and in process, trial by trial."""
    folder = scratch / "ros_graph"
    if folder.exists():
        shutil.rmtree(folder)
    graph_out = folder / "graph"
    params = ros_params_file(folder / "params.yaml", budget, graph_out)
    env = graph_env(ROS_DOMAIN_ID)
    logs = folder / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    log(f"ROS graph: plant + controller + search on ROS_DOMAIN_ID={ROS_DOMAIN_ID} (localhost)")
    t0 = time.perf_counter()
    try:
        with open(logs / "search.log", "w") as search_log:
            status = run_graph_search(params, graph_out, logs, env, search_log, timeout)
    except subprocess.TimeoutExpired:
        status = "timeout"
    graph_seconds = time.perf_counter() - t0
    res = {"status": status, "graph_seconds": graph_seconds, "params": str(params)}
    if status != 0 or not (graph_out / "results.json").exists():
        res["error"] = f"graph search ended with status {status}; logs in {logs}"
        return res
    graph = json.loads((graph_out / "results.json").read_text())
    log("ROS graph: the same search in-process")
    config = config_from_sections(load_params_file(params))
    t1 = time.perf_counter()
    local = run_search(config, folder / "in_process", log=lambda _m: None)
    res["in_process_seconds"] = time.perf_counter() - t1
    gt = {round(r["payload_kg"], 12): r for r in graph["trials"]}
    lt = {round(r["payload_kg"], 12): r for r in local["trials"]}
    common = sorted(set(gt) & set(lt))
    res.update(
        graph=summarise(graph), local=summarise(local),
        same_digest=graph.get("config_digest") == local.get("config_digest"),
        same_payloads=set(gt) == set(lt), n_trials=(len(gt), len(lt)),
        max_dev_diff=max((abs(gt[m]["max_deviation_m"] - lt[m]["max_deviation_m"]) for m in common), default=None),
        differing=[(m, gt[m]["index"], gt[m]["max_deviation_m"], lt[m]["max_deviation_m"],
                    gt[m]["max_torque_ratio"], lt[m]["max_torque_ratio"]) for m in common
                   if gt[m]["max_deviation_m"] != lt[m]["max_deviation_m"]
                   or gt[m]["max_torque_ratio"] != lt[m]["max_torque_ratio"]],
        same_verdicts=all(gt[m]["passed"] == lt[m]["passed"] for m in common))
    return res


# ------------------------------------------------------------------ the document
def _ratios(mlcc: dict, arm=None, binding=None) -> list:
    """(closed/open, arm, R_p, T) of the grid cells where both MLCCs were found."""
    return [(g["closed"] / g["open"], a, r_p, T) for (a, r_p, T), g in mlcc["grid"].items()
            if g["open"] and g["closed"] and g["status"] == "found" and (arm is None or a == arm)
            and (binding is None or g["open_binding"] == binding)]


def _tables_intro(mlcc: dict, budget: Budget) -> list:
    cfg = next(iter(mlcc["main"].values()))["config"]
    g = DEFAULT_OBSERVER_GAINS
    return ["## 2. MLCC paper — Tables 1 and 2", "",
            "**Trajectory and R_p (the paper publishes neither).** Chosen: a joint-space rest-to-rest quintic "
            f"q = ({MLCC_Q0[0]:g}, {MLCC_Q0[1]:g}) → ({MLCC_QF[0]:g}, {MLCC_QF[1]:g}) rad in {MLCC_T:g} s, then "
            f"{MLCC_HOLD:g} s of hold ({MLCC_T + MLCC_HOLD:g} s trial), R_p = {1e3 * MLCC_RP:g} mm. Reasons: "
            "step 1 asks for \"the actuator path within which the arms are in fully extended configurations\" — the "
            f"motion starts with the arm fully extended (q2 = {MLCC_Q0[1]:g}); the introduction frames the task as a "
            "\"point-to-point task\"; Fig. 4's caption (open loop: the elastic variables \"do not converge to zero\") "
            "and Fig. 6's (closed loop: \"convergence of flexible link vibrations\") need a rest-to-rest motion with "
            "a hold; R_p = 10 mm is the bound of Yao 1993, on which the paper builds. Yao's eq. 28 with L = 1 m "
            "(starts at q2 = 90°, not extended, ends moving) is reported as the alternative. Controller: the "
            f"project's SMC with its defaults (λ = {DEFAULT_LAMBDA:g}, K = {DEFAULT_K:g} as in the paper's Table 1; "
            f"Φ = {DEFAULT_PHI:g}, λ' = {DEFAULT_LAMBDA_P:g}, observer k12 = {_sci(g['k12'])}), nominal model = the "
            f"same arm with {cfg.controller['modes_per_link']} mode/link, plant 2 modes/link, the controller's payload "
            f"estimate following the trial payload; no gravity; closed-loop search {cfg.payload_min:g}–"
            f"{cfg.payload_max:g} kg, {budget.coarse_points} coarse points, tolerance {budget.tolerance} kg.", ""]


def _tables_main(mlcc: dict, doc_path: Path) -> list:
    rows = []
    motion = f"quintic {MLCC_T:g} s + {MLCC_HOLD:g} s hold, R_p = {1e3 * MLCC_RP:g} mm"
    for arm, s in mlcc["main"].items():
        p = MLCC_PAPER[arm]
        ratio = (s["closed"] / s["open"]) if s["closed"] and s["open"] else None
        pr = p["closed"] / p["open"]
        closed_val = s["closed"] if s["closed"] is not None else (0.0 if s["status"] == "below_range" else None)
        rows += [(p["table"], "open-loop MLCC", f"{p['open']} kg", f"{kg(s['open'])} kg",
                  pct(rel_diff(s['open'], p['open'])), s["open_binding"], motion),
                 (p["table"], "closed-loop MLCC", f"{p['closed']} kg", f"{closed_text(s)} kg",
                  pct(rel_diff(closed_val, p['closed'])),
                  s["closed_binding"] or ("accuracy (no-load trial fails)" if s["status"] == "below_range" else "—"),
                  "SMC defaults, 1-mode nominal model"),
                 (p["table"], "closed / open", f"{pr:.2f}", "—" if ratio is None else f"{ratio:.2f}",
                  pct(rel_diff(ratio, pr)), "", "")]
    L = table(("arm", "quantity", "paper", "ours", "rel.", "binding (ours)", "assumptions"), rows)
    plot_links = []
    for arm, s in mlcc["main"].items():
        links = ", ".join(f"[{k.replace('_', ' ')}]({rel_path(v, doc_path)})" for k, v in sorted(s["plots"].items()))
        plot_links.append(f"{MLCC_PAPER[arm]['table']}: {links}")
    L += ["", "Plots (in the style of the paper's Figs. 4–9, from `report.write_report`): " + "; ".join(plot_links)
          + ".", "", "Alternative trajectory and the paper's λ' > 0:", ""]
    rows = []
    for arm in MLCC_PAPER:
        a, lp = mlcc["alt"][arm], mlcc["lambda_p"][arm]
        rows += [(MLCC_PAPER[arm]["table"], "Yao eq. 28, L = 1 m, 3 s, R_p = 10 mm (search 0–100 kg)",
                  f"{kg(a['open'])} ({a['open_binding']})", f"{closed_text(a)} ({a['closed_binding']})"),
                 (MLCC_PAPER[arm]["table"], "main case, λ' = +0.05", "—",
                  f"{closed_text(lp)} ({lp['closed_binding']})")]
    return L + table(("arm", "case", "open loop [kg] (binding)", "closed loop [kg] (binding)"), rows) + [""]


def _tables_claims(mlcc: dict, budget: Budget) -> list:
    L = ["### Checks of the paper's qualitative claims", ""]
    for arm, s in mlcc["main"].items():
        cl = s["closed"] if s["closed"] is not None else 0.0
        op = s["open"] or 0.0
        tol = budget.tolerance
        verdict = ("yes" if cl > op + tol else "no" if cl < op - tol
                   else f"equal within the search tolerance ({tol:g} kg)")
        L.append(f"* {MLCC_PAPER[arm]['table']}: closed loop beats open loop? **{verdict}** ({kg(cl)} vs {kg(op)} kg). "
                 f"No-load deviation open / closed loop: {mm(s['no_load_open_dev'])} / {mm(s['no_load_closed_dev'])} "
                 f"mm. Open loop limited by **{s['open_binding']}** (paper: accuracy), closed loop by "
                 f"**{s['closed_binding'] or 'accuracy at no load'}** (paper: actuator).")
    s1, s2 = mlcc["main"]["mlcc_table1"], mlcc["main"]["mlcc_table2"]
    g1 = (s1["closed"] or 0.0) / s1["open"] if s1["open"] else None
    g2 = (s2["closed"] or 0.0) / s2["open"] if s2["open"] else None
    med = {arm: (float(np.median([r[0] for r in _ratios(mlcc, arm)])) if _ratios(mlcc, arm) else None)
           for arm in MLCC_PAPER}
    m1, m2 = med["mlcc_table1"], med["mlcc_table2"]
    more = ("—" if m1 is None or m2 is None else "yes" if m2 > m1 + 0.02 else "no" if m2 < m1 - 0.02
            else "no clear difference")
    p1, p2 = (MLCC_PAPER[a]["closed"] / MLCC_PAPER[a]["open"] for a in ("mlcc_table1", "mlcc_table2"))
    L += [f"* Does the softer Table 2 arm gain more from closed loop (paper: {p2:.2f} vs {p1:.2f})? **{more}**: main "
          f"case {'—' if g1 is None else f'{g1:.2f}'} (Table 1) vs {'— (open-loop MLCC 0)' if not g2 else f'{g2:.2f}'} "
          f"(Table 2); median closed/open over the grid cells where both are found: "
          f"{'—' if m1 is None else f'{m1:.2f}'} (Table 1) vs {'—' if m2 is None else f'{m2:.2f}'} (Table 2).", ""]
    return L


def closed_cell(s: dict, open_kg) -> str:
    """A grid cell's closed-loop MLCC with its binding and the ratio to ``open_kg`` (when both > 0)."""
    if s["closed"] is None:
        c = "0*" if s["status"] == "below_range" else "none"
    elif s["status"] == "above_range":
        c = f"≥ {kg(s['closed'], 2)}"
    else:
        c = f"{kg(s['closed'], 2)} {BIND[s['closed_binding']]}"
    return c + (f" ({s['closed'] / open_kg:.2f})" if s["closed"] and open_kg else "")


def _grid_cell(s: dict) -> str:
    return f"{kg(s['open'], 2)} {BIND[s['open_binding']]} / {closed_cell(s, s['open'])}"


def _tables_grid(mlcc: dict, budget: Budget) -> list:
    L = [f"### Sensitivity: MLCC over R_p × motion time T (quintic, T s + {MLCC_HOLD:g} s hold)", "",
         "Cells: open loop / closed loop [kg] with the binding constraint (act = actuator, acc = accuracy) and "
         "closed/open in parentheses; '0*' = the no-load closed-loop trial already fails R_p; closed-loop search "
         f"0–{GRID_PAYLOAD_MAX:g} kg (the {1e3 * MLCC_RP:g} mm / {MLCC_T:g} s cell is the main case, searched "
         f"0–{mlcc['main']['mlcc_table1']['config'].payload_max:g} kg).", ""]
    for arm in MLCC_PAPER:
        L += [f"**{MLCC_PAPER[arm]['table']}** (paper: {MLCC_PAPER[arm]['open']} / {MLCC_PAPER[arm]['closed']} kg, "
              "trajectory and R_p unpublished)", ""]
        L += table(["R_p \\ T"] + [f"{T:g} s" for T in budget.t_grid],
                   [[f"{r_p * 1e3:g} mm"] + [_grid_cell(mlcc["grid"][arm, r_p, T]) for T in budget.t_grid]
                    for r_p in budget.rp_grid])
        L.append("")
    for arm in MLCC_PAPER:
        rs = [r[0] for r in _ratios(mlcc, arm)]
        L.append(f"* {MLCC_PAPER[arm]['table']}: closed/open over the cells where both are > 0: {min(rs):.2f} – "
                 f"{max(rs):.2f} (median {float(np.median(rs)):.2f}, {len(rs)} cells)." if rs else
                 f"* {MLCC_PAPER[arm]['table']}: no cell with both MLCCs > 0.")
    n_div = sum(s["diverged"] for s in mlcc["grid"].values())
    if n_div:
        L.append(f"* {n_div} closed-loop trial(s) of the grid diverged (NaN torque) and were counted as accuracy "
                 "failures.")
    return L + [""]


def _range_text(cells: list) -> str:
    return "—" if not cells else f"{min(x[0] for x in cells):.2f}–{max(x[0] for x in cells):.2f} ({len(cells)} cells)"


def _tables_explanation(mlcc: dict) -> list:
    s1, s2 = mlcc["main"]["mlcc_table1"], mlcc["main"]["mlcc_table2"]
    actuator = _ratios(mlcc, binding="actuator")
    best = max(actuator, default=None)
    txt = ("*Where ours differs from the paper by more than 10 %.* The closed loop tracks the joint (chord) angles; "
           "with pinned–pinned modes the tip deviation is the slope coupling L2·α1, which the joint-angle sliding "
           f"surface (λ' = {DEFAULT_LAMBDA_P:g}) does not act on — so the closed loop hardly changes the tip deviation "
           f"(no-load: {mm(s1['no_load_open_dev'])} mm open vs {mm(s1['no_load_closed_dev'])} mm closed on Table 1, "
           f"{mm(s2['no_load_open_dev'])} vs {mm(s2['no_load_closed_dev'])} mm on Table 2). It therefore cannot "
           "raise an accuracy-limited MLCC: over the grid cells where the open loop is accuracy-limited, closed/open "
           f"= {_range_text(_ratios(mlcc, binding='accuracy'))}. Its gain comes from the actuator side: the open-loop "
           "inverse dynamics must stay inside the envelope at every point, whereas a clamped, saturating closed loop "
           "passes as long as the tip stays within R_p; where the open loop is actuator-limited, closed/open = "
           f"{_range_text(actuator)}"
           + ("." if best is None else
              f" (largest on {MLCC_PAPER[best[1]]['table']} at R_p = {1e3 * best[2]:g} mm, T = {best[3]:g} s)."))
    e1 = s1.get("edge")
    if e1:
        same = {g["closed"] for (a, r_p, T), g in mlcc["grid"].items()
                if a == "mlcc_table1" and T == MLCC_T and r_p >= MLCC_RP}
        rps = sorted(r_p for (a, r_p, T) in mlcc["grid"] if a == "mlcc_table1" and T == MLCC_T and r_p >= MLCC_RP)
        txt += (f" On the main Table 1 case ({MLCC_T:g} s) the loop falls off a cliff once it saturates: "
                f"{kg(e1['m_pass'])} kg passes with {1e3 * e1['dev_pass']:.2f} mm ({e1['sat_pass']:.3f} s saturated), "
                f"{kg(e1['m_fail'])} kg fails with {1e3 * e1['dev_fail']:.1f} mm ({e1['sat_fail']:.3f} s saturated)"
                + (f" — hence the same closed-loop MLCC for every R_p from {1e3 * rps[0]:g} to {1e3 * rps[-1]:g} mm."
                   if len(same) == 1 and len(rps) > 1 else "."))
    p1, p2 = (MLCC_PAPER[a]["closed"] / MLCC_PAPER[a]["open"] - 1.0 for a in ("mlcc_table1", "mlcc_table2"))
    lam = "; ".join(f"{MLCC_PAPER[a]['table']}: {closed_text(mlcc['lambda_p'][a])} kg with λ' = +0.05 vs "
                    f"{closed_text(mlcc['main'][a])} kg" for a in MLCC_PAPER)
    t2 = [g["closed"] or 0.0 for (a, _r, _t), g in mlcc["grid"].items() if a == "mlcc_table2"]
    alt1 = mlcc["alt"]["mlcc_table1"]["open"]
    similar = [r for r in _ratios(mlcc) if r[0] >= 1.0 + min(p1, p2)]
    n_act = sum(1 for r in similar if mlcc["grid"][r[1:]]["open_binding"] == "actuator")
    similar_text = (f"Ratios like the paper's (≥ {1.0 + min(p1, p2):.2f}) occur in {len(similar)} grid cell(s), "
                    f"{n_act} of them with an actuator-limited open loop." if similar else
                    f"No grid cell reaches the paper's ratios (≥ {1.0 + min(p1, p2):.2f}).")
    return ["### Explanation", "", txt, "",
            f"The paper's pattern — open loop accuracy-limited, closed loop actuator-limited and "
            f"{100 * min(p1, p2):.0f}–{100 * max(p1, p2):.0f} % higher — needs a closed loop that *reduces* the "
            f"elastic tip error (its λ' > 0 couples q_f into the surface); in our model: {lam}, and larger tip couplings are "
            f"unstable (non-minimum-phase tip output). {similar_text} The absolute values depend strongly on the "
            f"unpublished motion and R_p: the Table 2 arm's closed-loop MLCC ranges over {kg(min(t2), 2)}–"
            f"{kg(max(t2), 2)} kg on the grid; "
            f"Yao's eq. 28 on these arms gives {kg(alt1, 1)} kg open loop on Table 1, "
            f"{alt1 / MLCC_PAPER['mlcc_table1']['open']:.0f}× the paper's, so the paper's motion was far more "
            "demanding than eq. 28. **Most likely explanation:** the paper's trajectory and R_p, and a controller that "
            "damps the elastic tip motion, none of which is published; we do not tune either toward the paper's "
            "figures.", ""]


def tables_section(mlcc: dict, budget: Budget, doc_path: Path) -> list:
    """Section 2 of ``docs/reproduction.md`` (markdown lines) from :func:`run_tables`."""
    return (_tables_intro(mlcc, budget) + _tables_main(mlcc, doc_path) + _tables_claims(mlcc, budget)
            + _tables_grid(mlcc, budget) + _tables_explanation(mlcc))


def _rel_range(obs: dict, gains: str):
    vals = [e / t for r in obs["rates"] if r.get("gains") == gains and "rms" in r
            for e, t in zip(r["rms"], r["rms_true"]) if t > 0]
    return (min(vals), max(vals)) if vals else None


def observer_section(obs: dict) -> list:
    """Section 3 of ``docs/reproduction.md`` (markdown lines) from :func:`run_observer`."""
    cases = "; ".join(f"{MLCC_PAPER[a]['table']}: R_p = {1e3 * r:g} mm" for a, r in obs["case"].items())
    L = ["## 3. Observer and unmodelled modes (MLCC Figs. 6–7)", "",
         f"RMS over the whole closed-loop trial (quintic {MLCC_T:g} s + {MLCC_HOLD:g} s hold) of q̇_f − estimate for "
         "the modes the observer models (first mode of each link; the plant has two), at no load and at the "
         "closed-loop MLCC. Relative = RMS error / RMS of the true rate. Case (the main case, or where it has no "
         f"closed-loop MLCC the smallest grid R_p that has one): {cases}.", ""]
    rows = []
    for r in obs["rates"]:
        tab = MLCC_PAPER[r["arm"]]["table"]
        if "error" in r:
            rows.append((tab, r["gains"], f"{r['payload']:.3f}", f"diverged: {r['error'][:60]}", "", "", ""))
            continue
        cells = [f"{1e3 * e:.2f} ({e / t:.2f})" if t > 0 else f"{1e3 * e:.2f}" for e, t in zip(r["rms"], r["rms_true"])]
        rows.append((tab, r["gains"], f"{r['payload']:.3f}", cells[0], cells[1] if len(cells) > 1 else "—",
                     f"{1e3 * r['max_modelled']:.2f} / {1e3 * r['max_unmodelled']:.3f}", mm(r["max_dev"])))
    L += table(("arm", "observer gains", "payload [kg]", "RMS error link 1 [mm/s] (rel.)", "link 2 [mm/s] (rel.)",
                "max abs q_f, modelled / unmodelled mode [mm]", "max tip deviation [mm]"), rows)
    L += ["", "MLCC with the unmodelled second mode in the plant or not (same cases; controller and observer: "
          "1 mode/link in both; the 1-mode plant is a copy of the arm file with `n_modes: 1`, written to "
          "`out/reproduce/arms/` and passed to `SearchConfig` by path):", ""]
    L += table(("arm", "plant", "open loop [kg] (binding)", "closed loop [kg] (binding)"),
               [(MLCC_PAPER[arm]["table"], label, f"{kg(s['open'])} ({s['open_binding']})",
                 f"{closed_text(s)} ({s['closed_binding']})") for (arm, label), s in obs["plant_modes"].items()])
    L.append("")
    d_rng, p_rng = _rel_range(obs, OBSERVER_GAINS[0][0]), _rel_range(obs, OBSERVER_GAINS[1][0])
    if d_rng and p_rng:
        k = PAPER_OBSERVER_GAINS
        worst = max((e / t, r["arm"]) for r in obs["rates"] if "rms" in r for e, t in zip(r["rms"], r["rms_true"])
                    if t > 0)
        L += [f"The paper (Fig. 6) shows a good estimate of the modal rates with and without load. Ours: with the "
              f"default gains the RMS error is {d_rng[0]:.2f}–{d_rng[1]:.2f} of the RMS rate; with the paper's gains "
              f"(k12 = {_sci(k['k12'])}: equivalent-injection rate k22/k12 = {k['k22'] / k['k12']:g} s⁻¹) "
              f"{p_rng[0]:.2f}–{p_rng[1]:.2f}; the largest relative error ({worst[0]:.2f}) is on "
              f"{MLCC_PAPER[worst[1]]['table']}. The loop stays stable because the SMC's λ' = {DEFAULT_LAMBDA_P:g} "
              "surface uses the estimate only through the model terms N̂(q̇_f).", ""]
    for arm in MLCC_PAPER:
        two, one = (obs["plant_modes"][arm, label] for label in PLANT_MODE_LABELS)
        if two["closed"] is not None and one["closed"] is not None and one["open"]:
            L.append(f"* {MLCC_PAPER[arm]['table']}: the unmodelled second mode changes the closed-loop MLCC from "
                     f"{kg(one['closed'])} (1-mode plant) to {kg(two['closed'])} kg "
                     f"({pct(rel_diff(two['closed'], one['closed']))}), the open-loop one from {kg(one['open'])} to "
                     f"{kg(two['open'])} kg."
                     + (f" With the 1-mode plant the closed loop is *below* the open loop ({kg(one['closed'])} < "
                        f"{kg(one['open'])} kg): closed ≥ open is not a law of this model." if
                        one["closed"] < one["open"] - 1e-9 else ""))
    return L + [""]


def ros_section(ros, budget: Budget) -> list:
    """Section 4 of ``docs/reproduction.md`` (markdown lines) from :func:`run_ros` (None: skipped)."""
    L = ["## 4. The same search through the ROS graph", ""]
    if ros is None:
        return L + ["Skipped (`--no-ros`).", ""]
    if "error" in ros:
        return L + [f"**Failed**: {ros['error']}.", ""]
    g, lo = ros["graph"], ros["local"]
    L += [f"Plant, controller and search as three processes (`flexarm-plant`, `flexarm-controller`, "
          f"`flexarm-search`, lockstep over DDS, ROS_DOMAIN_ID {ROS_DOMAIN_ID}, localhost only) with one "
          f"parameters file (`out/reproduce/ros_graph/params.yaml`: Table 1, main case, tolerance "
          f"{budget.ros_tolerance} kg, no bags), then the in-process search (`flexarm-mlcc` path: "
          "`cli.config_from_sections` of the same file → `run_search`).", ""]
    L += table(("", "open-loop MLCC [kg]", "closed-loop MLCC [kg]", "binding (closed)", "trials", "wall time"), [
        ("ROS graph", kg(g["open"], 4), closed_text(g), g["closed_binding"], g["n_trials"],
         f"{ros['graph_seconds']:.0f} s"),
        ("in-process", kg(lo["open"], 4), closed_text(lo), lo["closed_binding"], lo["n_trials"],
         f"{ros['in_process_seconds']:.0f} s")])
    same = (g["closed"] == lo["closed"] and ros["same_payloads"] and ros["same_verdicts"])
    n_same = ros["n_trials"][0] - len(ros["differing"])
    L += ["", f"Same configuration digest: {ros['same_digest']}; same trial payloads: {ros['same_payloads']}; same "
          f"verdicts: {ros['same_verdicts']}; largest difference of a trial's max deviation: "
          f"{ros['max_dev_diff']:.1e} m. **{'Same MLCC, same trials' if same else 'DIFFERENT results'}.**", "",
          f"{n_same} of {ros['n_trials'][0]} trials have bit-identical max deviation and torque ratio in both paths."]
    for m_, idx, gd, ld, gr, lr in ros["differing"]:
        L.append(f"* Trial {idx + 1} of the graph search ({m_:.4f} kg) differs: max deviation {1e3 * gd:.3f} mm "
                 f"(graph) vs {1e3 * ld:.3f} mm (in-process), max torque ratio {gr:.4f} vs {lr:.4f}"
                 + (" — the first trial after the nodes start: a start-up effect of the graph (the nodes have "
                    "already run one default trial before the search's first reset), not of the search; "
                    "reported to the owners of the nodes." if idx == 0 else "."))
    return L + [""]
