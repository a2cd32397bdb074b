"""Robotica 2009 (Korayem, Nikoobin, Azimirad): indirect optimal control and maximum payload, reproduced.

``docs/reproduction_robotica2009.md``: Table II (minimum effort-speed, 1 kg), Tables III/IV
(rigid maximum payload vs w2) with a direct-collocation reference, Table V (vs stiffness), every
elbow branch of the task, and Section 5.5's minimum vibration (Figs. 20-22). Sections 5/5b of
``docs/reproduction.md``: the planned maximum-payload trajectory tracked by the closed loop
(with and without its torques as feed-forward) against a quintic.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np

from flexarm_sim.model import FlexibleArm
from flexarm_sim.params import ArmParams

from flexarm_payload.planner.boundary import boundary_configs, link_lengths
from flexarm_payload.planner.max_payload import direct_max_payload, max_payload
from flexarm_payload.planner.problem import Weights
from flexarm_payload.planner.solve import solve_optimal, solve_settings
from flexarm_payload.planner.vibration import minimum_vibration, power_spectrum
from flexarm_payload.planner.waypoints import write_trajectory
from flexarm_payload.search import SearchConfig, in_process_trial

from .common import Budget, closed_text, closed_trial_at, kg, log, mm, search, summarise, table
from .plots import figure, save

#: the paper's figures: Table II weights, Table IV and Table V maximum payloads (kg)
PAPER = {
    "table2_w2": (0.0, 1.0, 10.0, 1400.0),
    "table2_speed": {0.0: "≈1.2", 1.0: "—", 10.0: "≤ 0.8", 1400.0: "≈0.6"},
    "table4": {0.0: 5.85, 200.0: 5.5, 700.0: 5.1, 1000.0: 4.6},
    "table5": {"robotica2009_rigid": 5.85, "robotica2009_ei50": 5.8, "robotica2009_ei5": 5.75},
}
#: Robotica 2009's motion (Section 5): p0 = (0.5, 0) → pf = (0.5, 0.5), elbow up at both, t_f = 1 s;
#: planned on the rigid arm at its maximum payload, tracked on the flexible EI = 50 arm
OPT = dict(planner="robotica2009_rigid", plant="robotica2009_ei50", p0=(0.5, 0.0), pf=(0.5, 0.5),
           elbows=("up", "up"), tf=1.0, hold=0.5, r_p=0.01)
#: the three references of the comparison (labels of the document's table)
OPT_CASES = ("optimal + feed-forward", "optimal", "quintic")


def plan_max_payload(folder: Path, *, planner=OPT["planner"], tf=OPT["tf"], m_min=1.0, step=1.0,
                     e=0.05) -> dict:
    """The planner arm's maximum payload (Robotica 2009 Fig. 2 search, ``planner.max_payload`` from
    ``m_min`` by ``step`` to the accuracy ``e``) along OPT's motion, and its trajectory file
    (t, q1, q2, tau1, tau2: ``planner.waypoints.write_trajectory``)."""
    arm = FlexibleArm(ArmParams.from_yaml(planner))
    q0, qf = boundary_configs(OPT["p0"], OPT["pf"], *link_lengths(arm))[OPT["elbows"]]
    with np.errstate(divide="ignore", invalid="ignore"):   # the barrier's trial steps (as flexarm-plan)
        res = max_payload(arm, q0, qf, tf, m_min=m_min, step=step, e=e, settings=solve_settings(arm))
    if res.best is None:
        raise RuntimeError(f"no optimal trajectory for {planner} even at {m_min} kg")
    folder.mkdir(parents=True, exist_ok=True)
    path = write_trajectory(res.best, folder / f"{planner}_maxpayload.csv")
    return dict(file=str(path), planner=planner, m_plan=float(res.m_max), q0=[float(v) for v in q0],
                qf=[float(v) for v in qf], tf=float(tf), seconds=res.wall_time,
                saturation=res.best.saturation_fraction(), e=float(e))


def feedforward_configs(plan: dict, budget: Budget, *, plant=OPT["plant"], modes_per_link=1,
                        r_p=OPT["r_p"], hold=OPT["hold"], payload_max=None) -> dict:
    """One closed-loop search per reference (OPT_CASES): the planned waypoints file with and
    without its torques as feed-forward (``feedforward``), and a joint-space quintic with the
    same q0, qf and duration. Plant ``plant``; nominal model the same arm with
    ``modes_per_link``; the controller's payload follows the trial payload, the feed-forward
    torques are the planned ones (for ``plan['m_plan']`` on the planner arm)."""
    waypoints = {"trajectory.type": "waypoints", "trajectory.file": str(plan["file"])}
    quintic = {"trajectory.type": "quintic", "trajectory.q0": list(plan["q0"]),
               "trajectory.qf": list(plan["qf"]), "trajectory.duration": float(plan["tf"])}
    refs = {OPT_CASES[0]: {**waypoints, "feedforward": True}, OPT_CASES[1]: waypoints, OPT_CASES[2]: quintic}
    top = payload_max if payload_max is not None else 2.0 * max(plan["m_plan"], 1.0)
    return {label: SearchConfig(
        arm=str(plant), accuracy_bound=float(r_p), payload_min=0.0, payload_max=float(top),
        coarse_points=budget.coarse_points, tolerance=budget.tolerance, open_loop=False,
        controller={"arm": str(plant), "modes_per_link": int(modes_per_link), "control_mode": "smc",
                    "run_duration": float(plan["tf"]) + float(hold), **ref})
        for label, ref in refs.items()}


#: plants of the comparison: (arm, nominal-model modes per link); the rigid planner arm with
#: its exact model is the check that the planned trajectory carries its payload closed loop
OPT_PLANTS = ((OPT["plant"], 1), (OPT["planner"], 0))


def run_feedforward(budget: Budget, scratch: Path, plan: Optional[dict] = None, plants=OPT_PLANTS,
                    planner=OPT["planner"], plan_kw=None, **config_kw) -> dict:
    """Closed-loop MLCC along the planned trajectory (with / without feed-forward) vs the quintic,
    for each (plant arm, nominal modes per link) of ``plants``; the plan is ``planner``'s maximum-
    payload trajectory (:func:`plan_max_payload` with ``plan_kw``) unless ``plan`` is given."""
    if plan is None:
        log(f"planned trajectory: maximum payload of {planner} (planner.max_payload) ...")
        plan = plan_max_payload(scratch / "optimal", planner=planner, **(plan_kw or {}))
        log(f"planned trajectory: {plan['m_plan']:.4f} kg in {plan['seconds']:.0f} s")
    out = {"plan": plan, "rows": {}}
    for plant, modes in plants:
        for label, cfg in feedforward_configs(plan, budget, plant=plant, modes_per_link=modes,
                                              **config_kw).items():
            log(f"closed-loop MLCC on {plant} along the {label} reference")
            tag = label.replace(" + ", "_").replace(" ", "_")
            doc = search(cfg, scratch / f"ff_{Path(plan['planner']).stem}_{Path(plant).stem}_{tag}")
            s = summarise(doc)
            at = closed_trial_at(doc, s["closed"])
            planned = in_process_trial(cfg, plan["m_plan"])[0]
            cl = doc.get("closed_loop") or {}
            s.update(dev_at_mlcc=None if at is None else at["max_deviation_m"],
                     planned_passed=planned.passed, planned_dev=planned.max_deviation,
                     planned_saturation=planned.saturation_time, config=cfg,
                     sweep=list(zip(cl.get("sweep_payloads_kg", []), cl.get("pattern", []))))
            out["rows"][plant, label] = s
    return out


def feedforward_section(res: dict, number: str = "5") -> list:
    """Section ``number`` of the document (markdown lines)."""
    plan, rows = res["plan"], res["rows"]
    cfg = next(iter(rows.values()))["config"]
    q0, qf = np.degrees(plan["q0"]), np.degrees(plan["qf"])
    rigid_plan = FlexibleArm(ArmParams.from_yaml(plan["planner"])).n_modes == 0
    L = [f"## {number}. Closed-loop MLCC along the trajectory planned on `{plan['planner']}` vs a quintic", ""]
    L.append(f"Planner: `planner.max_payload` on `{plan['planner']}` (Robotica 2009 Fig. 2 search, w2 = 0, "
             f"e = {plan['e']:g} kg), q = ({q0[0]:.0f}°, {q0[1]:.0f}°) → ({qf[0]:.0f}°, {qf[1]:.0f}°) in "
             f"{plan['tf']:g} s: maximum payload **{plan['m_plan']:.3f} kg** "
             f"({plan['seconds']:.0f} s; the optimal torques sit on the motor envelope "
             f"{100 * plan['saturation']:.0f} % of the time), written with `planner.waypoints.write_trajectory` "
             "(t, q1, q2, tau1, tau2).")
    L.append("")
    L.append("Closed loop: SMC with default gains and observer, nominal model = the plant's arm at the "
             "modes per link given in the table (the flexible plant has 2); payload estimate = trial payload; "
             f"R_p = {1e3 * cfg.accuracy_bound:g} mm; trial {cfg.duration:g} s (motion {plan['tf']:g} s + hold); "
             f"sweep {cfg.payload_min:g}–{cfg.payload_max:g} kg in {cfg.coarse_points} points, bisection to "
             f"{cfg.tolerance:g} kg. References: the waypoints file with `feedforward: true` "
             "(u = τ_ff + M̂[−λė − K sat(s/Φ)] while the table lasts: the planned torques, for the planned "
             f"payload on `{plan['planner']}`, whatever the trial payload), the same file without feed-forward "
             "(eq. 27), "
             "and `trajectory.type: quintic` with the same q0, qf and duration.")
    L.append("")
    L.append("| plant (nominal modes/link) | reference | closed-loop MLCC [kg] | binding | max deviation at the MLCC "
             f"[mm] | at the planned {plan['m_plan']:.3f} kg: passes / max deviation [mm] / saturated [s] | "
             "sweep (✓ pass, ✗ fail) | trials |")
    L.append("|---|---|---|---|---|---|---|---|")
    for (plant, label), s in rows.items():
        sweep = " ".join(f"{m:.2f}{'✓' if ok else '✗'}" for m, ok in s["sweep"])
        L.append(f"| `{plant}` ({s['config'].controller['modes_per_link']}) | {label} | {closed_text(s)} | "
                 f"{s['closed_binding']} | {mm(s['dev_at_mlcc'])} | {'yes' if s['planned_passed'] else 'no'} / "
                 f"{mm(s['planned_dev'])} / {s['planned_saturation']:.3f} | {sweep} | {s['n_trials']} |")
    L.append("")
    for plant in dict.fromkeys(p for p, _ in rows):
        ff, opt, qu = (rows[plant, c] for c in OPT_CASES)
        txt = (f"* `{plant}`: along the optimal trajectory the closed loop (eq. 27) carries {closed_text(opt)} kg, "
               f"along the quintic {closed_text(qu)} kg; at the planned payload the optimal trajectory "
               f"{'passes' if opt['planned_passed'] else 'fails'} ({mm(opt['planned_dev'])} mm) with eq. 27 and "
               f"{'passes' if ff['planned_passed'] else 'fails'} ({mm(ff['planned_dev'])} mm) with feed-forward, "
               f"the quintic {'passes' if qu['planned_passed'] else 'fails'} ({mm(qu['planned_dev'])} mm).")
        if not all(ok for _, ok in ff["sweep"]) and any(ok for _, ok in ff["sweep"]):
            txt += (" With feed-forward, pass/fail is not monotonic in the payload: the planned torques belong to "
                    "the planned payload, so lighter payloads are over-driven (the sweep's first fail, not the "
                    "planned payload, sets the MLCC).")
        flexible = FlexibleArm(ArmParams.from_yaml(plant)).n_modes > 0
        if flexible and rigid_plan and (opt["closed"] or 0.0) < (qu["closed"] or 0.0):
            txt += (" **Most likely explanation**: the optimal torques are planned on the rigid model and sit on the "
                    "envelope most of the time; their switching excites the flexible modes (more deviation than the "
                    "quintic even at light payloads) and, on the envelope, the feedback has no torque left to "
                    "correct the difference between the rigid plan and the flexible arm.")
        L.append(txt)
    L.append("")
    return L


# ------------------------------------------------------------------ Tables II-V, branches, Section 5.5
def _task(arm) -> dict:
    """The Section 5 task's boundary configurations {(elbow0, elbowf): (q0, qf)} on ``arm``."""
    return boundary_configs(OPT["p0"], OPT["pf"], *link_lengths(arm))


def _table2(rigid, out: Path, say) -> list:
    q0, qf = _task(rigid)[OPT["elbows"]]
    rows, loaded = [], rigid.with_payload(1.0)
    for w2 in PAPER["table2_w2"]:
        s = solve_optimal(loaded, q0, qf, OPT["tf"], Weights.robotica(rigid.n_dof, w2))
        say(f"Table II w2={w2}: converged={s.converged} max speed {s.max_speed:.3f}")
        if s.converged:
            write_trajectory(s, out / f"table2_w2_{w2:g}.csv")
        rows.append(dict(w2=w2, converged=s.converged, max_speed=s.max_speed, max_torque=float(np.max(np.abs(s.u))),
                         cost=s.cost, seconds=s.solve_time))
    return rows


def _search_row(result, say, label: str, path: Path, **row) -> dict:
    """Log a maximum-payload search, write its best trajectory to ``path``; its table row."""
    say(f"{label}: m_max={result.m_max}")
    best = result.best
    if best is not None:
        write_trajectory(best, path)
    return dict(row, m_max=None if best is None else result.m_max, seconds=result.wall_time,
                final_error=None if best is None else best.verification["final_pos_error"],
                saturation=None if best is None else best.saturation_fraction())


def _table4(rigid, out: Path, say) -> list:
    q0, qf = _task(rigid)[OPT["elbows"]]
    rows = []
    for w2 in PAPER["table4"]:
        r = max_payload(rigid, q0, qf, OPT["tf"], Weights.robotica(rigid.n_dof, w2), m_min=1.0, step=1.0, e=0.05)
        rows.append(_search_row(r, say, f"Table IV w2={w2}", out / f"table4_w2_{w2:g}_maxpayload.csv", w2=w2))
    return rows


def _table5(names, out: Path, say) -> list:
    rows = []
    for name in names:
        arm = FlexibleArm(ArmParams.from_yaml(name))
        q0, qf = _task(arm)[OPT["elbows"]]
        r = max_payload(arm, q0, qf, OPT["tf"], m_min=5.0 if arm.n_modes else 1.0,
                        step=0.5 if arm.n_modes else 1.0, e=0.05, settings=solve_settings(arm))
        rows.append(_search_row(r, say, f"Table V {name}", out / f"table5_{name}_maxpayload.csv", arm=name))
    return rows


def _branches(rigid, out: Path, say) -> list:
    """The rigid maximum payload on every elbow branch of the task (``flexarm-plan --max-payload``)."""
    rows = []
    for elbows, (q0, qf) in _task(rigid).items():
        r = max_payload(rigid, q0, qf, OPT["tf"], m_min=1.0, step=1.0, e=0.05, settings=solve_settings(rigid),
                        elbows=elbows)
        path = out / f"branch_{elbows[0]}_{elbows[1]}_maxpayload.csv"
        rows.append(_search_row(r, say, f"elbow branch {elbows}", path, elbows=elbows, q0=np.degrees(q0),
                                qf=np.degrees(qf)))
    return rows


def _minimum_vibration(out: Path, say) -> dict:
    arm = FlexibleArm(ArmParams.from_yaml("robotica2009_ei50").with_modes(1)).with_payload(1.0)
    q0, qf = _task(arm)[OPT["elbows"]]
    sols = minimum_vibration(arm, q0, qf, OPT["tf"])
    plot = plot_power_spectra(sols, out / "fig22_mode_power_spectra.png")
    n, nj = arm.n_dof, arm.n_joints
    rows, base = [], None
    for w, s in sols.items():
        _, power = power_spectrum(s)
        rate_power = sum(float(np.sum(p)) for name, p in power.items() if name.startswith("dq"))
        base = base or rate_power
        amp, rate = np.abs(s.x[nj:n]).max(1), np.abs(s.x[n + nj:2 * n]).max(1)
        say(f"minimum vibration w={w:g}: converged={s.converged}, max modal rate {1e3 * rate.max():.1f} mm/s")
        rows.append(dict(w=w, converged=s.converged, amplitude=amp, rate=rate, power=rate_power / base,
                         max_torque=float(np.abs(s.u).max()), seconds=s.solve_time))
    return dict(rows=rows, plot=plot)


def plot_power_spectra(solutions: dict, path, f_max: float = 30.0) -> Path:
    """Fig. 22 analogue: one panel per modal amplitude / rate, one line per modal-rate weight."""
    spectra = {w: power_spectrum(s) for w, s in solutions.items()}
    names = list(next(iter(spectra.values()))[1])
    fig = figure((9, 6), dpi=120)
    axes = fig.subplots(2, (len(names) + 1) // 2, squeeze=False).T.ravel()
    for ax, name in zip(axes, names):
        for w, (freq, power) in spectra.items():
            keep = freq <= f_max
            ax.semilogy(freq[keep], power[name][keep] + 1e-30, label=f"W2 modes = {w:g}")
        ax.set_title(name)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("power")
    axes[0].legend()
    return save(fig, path)


def run(out_dir, *, flexible=False, table4=True, progress=None) -> dict:
    """Every figure of the Robotica 2009 study; trajectories (CSV waypoint files) and the Fig. 22
    plot into ``out_dir``. ``flexible``: also the flexible Table V searches (minutes each);
    ``table4``: Tables III/IV and the direct-collocation reference."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    rigid = FlexibleArm(ArmParams.from_yaml(OPT["planner"]))
    res = dict(flexible=flexible, table2=_table2(rigid, out, say), table4=None, direct=None)
    if table4:
        res["table4"] = _table4(rigid, out, say)
        q0, qf = _task(rigid)[OPT["elbows"]]
        res["direct"] = direct_max_payload(rigid, q0, qf, OPT["tf"], N=30, m_guess=5.0)
    names = ["robotica2009_rigid"] + (["robotica2009_ei50", "robotica2009_ei5"] if flexible else [])
    res["table5"] = _table5(names, out, say)
    res["branches"] = _branches(rigid, out, say)
    res["vibration"] = _minimum_vibration(out, say)
    return res


def _branch_section(res: dict) -> list:
    rows = res["branches"]
    found = [r for r in rows if r["m_max"] is not None]
    L = ["## Elbow branches of the task — maximum payload (rigid, w2 = 0)", "",
         "The start and goal each have two inverse-kinematics solutions (elbow up: q2 ≤ 0, down: q2 ≥ 0); "
         "`flexarm-plan --max-payload` searches all four combinations (from 1 kg in steps of 1 kg to e = 0.05 kg). "
         "The paper's tables use elbow up at both; 'none': no converged, verified solution even at 1 kg.", ""]
    L += table(("elbows (start → goal)", "q0 (deg)", "qf (deg)", "m_max (kg)", "final err (rad)",
                "saturated fraction", "search (s)"),
               [(f"{r['elbows'][0]} → {r['elbows'][1]}" + (" (paper)" if r["elbows"] == OPT["elbows"] else ""),
                 f"({r['q0'][0]:.1f}, {r['q0'][1]:.1f})", f"({r['qf'][0]:.1f}, {r['qf'][1]:.1f})", kg(r["m_max"]),
                 "—" if r["final_error"] is None else f"{r['final_error']:.1e}",
                 "—" if r["saturation"] is None else f"{r['saturation']:.2f}", f"{r['seconds']:.0f}") for r in rows])
    L.append("")
    if found:
        best = max(found, key=lambda r: r["m_max"])
        paper = next(r for r in rows if r["elbows"] == OPT["elbows"])
        L += [f"Largest payload: {kg(best['m_max'])} kg on {best['elbows'][0]} → {best['elbows'][1]}; the paper's "
              f"branch carries {kg(paper['m_max'])} kg.", ""]
    return L


def _table5_text(res: dict) -> str:
    rows = {r["arm"]: r["m_max"] for r in res["table5"]}
    txt = ("A payload counts when its TPBVP converges and the plant reaches the goal under the clipped optimal "
           "torques; the search stops where the solve fails (a singular collocation Jacobian or the mesh limit at "
           "the next step), so m_max is the largest payload the indirect method solved, a lower bound of the arm's "
           "true limit" + (f" (rigid: {res['direct'][0]:.3f} kg by direct collocation)." if res["direct"] else "."))
    flex = [rows.get(n) for n in ("robotica2009_rigid", "robotica2009_ei50", "robotica2009_ei5")]
    if res["flexible"] and all(v is not None for v in flex):
        trend = all(a >= b for a, b in zip(flex, flex[1:]))
        txt += (f" The trend {'matches' if trend else 'does not match'} the paper (a softer arm carries less)")
        lower = [n for n in ("robotica2009_ei50", "robotica2009_ei5") if rows[n] < PAPER["table5"][n]]
        if lower:
            txt += (f"; the flexible figures of {', '.join(f'`{n}`' for n in lower)} are lower than the paper's, most "
                    "likely because our link 2 is rotated by link 1's tip slope, which couples the modes into the "
                    "joint motion more strongly at EI = 5, and because the paper's solver tolerances and mesh are not "
                    "given.")
        else:
            txt += "."
    return txt


def _vibration_section(vib: dict, link_prefix: str) -> list:
    rows = vib["rows"]
    L = ["## Section 5.5 — minimum vibration (Figs. 20–22)", "",
         "Arm `robotica2009_ei50` with one mode per link (the paper's W2 = diag(0, 0, w, w) has one per link), "
         "payload 1 kg (the section does not state its arm data or payload: assumed), same motion, t_f = 1 s, "
         "R = diag(1), W1 = 0, no torque bounds (as in the paper); w = 0 is the minimum-effort path, the paper's "
         "case is w = 500. Power: |DFT|² of a 500-point FFT over the motion (paper Fig. 22).", ""]
    L += table(("w", "converged", "max abs(q11), abs(q21) (mm)", "max abs(q̇11), abs(q̇21) (mm/s)",
                "modal-rate power vs w = 0", "max abs(τ) (N·m)", "solve (s)"),
               [(f"{r['w']:g}", r["converged"], f"{1e3 * r['amplitude'][0]:.2f}, {1e3 * r['amplitude'][1]:.3f}",
                 f"{1e3 * r['rate'][0]:.1f}, {1e3 * r['rate'][1]:.2f}", f"{r['power']:.2f}", f"{r['max_torque']:.3f}",
                 f"{r['seconds']:.1f}") for r in rows])
    first, last = rows[0], rows[-1]
    lowers = bool(np.all(last["amplitude"] < first["amplitude"]) and np.all(last["rate"] < first["rate"]))
    raises = last["max_torque"] > first["max_torque"]
    verdict = ("As in the paper, weighting" if lowers and raises else "Unlike the paper's, here weighting")
    name = vib["plot"].name
    L += ["", f"Power spectra of the modal amplitudes and rates: [{name}]({link_prefix}/{name}). "
          f"{verdict} the modal rates {'lowers' if lowers else 'does not lower'} the modal amplitudes and rates "
          f"and {'raises' if raises else 'does not raise'} the torque (max abs(τ) {first['max_torque']:.3f} → "
          f"{last['max_torque']:.3f} N·m).", ""]
    return L


def document(res: dict, link_prefix: str) -> str:
    """``docs/reproduction_robotica2009.md`` (markdown) from :func:`run`; the plot linked as
    ``link_prefix/<file>``."""
    L = ["# Robotica 2009 (Korayem, Nikoobin, Azimirad) — indirect optimal control, reproduced", "",
         "Start/goal q = (60°, −120°) → (90°, −90°) (p0 = (0.5, 0) → pf = (0.5, 0.5), elbow up), "
         "t_f = 1 s, R = diag(1/8), W1 = 0, ε = 1e-3 (eq. 17), payload step accuracy e = 0.05 kg.",
         "Accepted = TPBVP converged, eq. 17 ≤ ε, and open-loop plant simulation (torque clipped to "
         "the envelope) ends within 2e-3 rad / 2e-2 rad/s of the goal.", "",
         "## Table II — minimum effort-speed, m_p = 1 kg (rigid)", ""]
    L += table(("w2", "converged", "max abs(q̇) (rad/s)", "paper", "max abs(τ) (N·m)", "cost", "solve (s)"),
               [(f"{r['w2']:g}", r["converged"], f"{r['max_speed']:.3f}", PAPER["table2_speed"][r["w2"]],
                 f"{r['max_torque']:.3f}", f"{r['cost']:.4g}", f"{r['seconds']:.1f}") for r in res["table2"]])
    L.append("")
    if res["table4"] is not None:
        L += ["## Tables III/IV — maximum payload (rigid) vs w2", ""]
        L += table(("w2", "m_max (kg)", "paper (kg)", "final err (rad)", "saturated fraction", "search (s)"),
                   [(f"{r['w2']:g}", kg(r["m_max"]) if r["m_max"] is not None else "—", PAPER["table4"][r["w2"]],
                     "—" if r["final_error"] is None else f"{r['final_error']:.1e}",
                     "—" if r["saturation"] is None else f"{r['saturation']:.2f}", f"{r['seconds']:.0f}")
                    for r in res["table4"]])
        m_ref, ok = res["direct"]
        m_found = {r["m_max"] for r in res["table4"] if r["m_max"] is not None}
        L += ["", f"Independent direct collocation (trapezoid, N = 30, SLSQP) maximum payload: {m_ref:.3f} kg "
              f"(success {ok}). The true feasibility limit does not depend on the cost weights"
              + ("; the w2-dependence of m_max above is a property of the TPBVP's convergence." if len(m_found) > 1
                 else "."), ""]
    L += ["## Table V — maximum payload vs stiffness (w2 = 0)", ""]
    rows = [(r["arm"], kg(r["m_max"]), PAPER["table5"][r["arm"]], f"{r['seconds']:.0f}") for r in res["table5"]]
    if not res["flexible"]:
        rows.append(("robotica2009_ei50 / ei5", "not run (flexible=False)", "5.8 / 5.75", ""))
    L += table(("arm", "m_max (kg)", "paper (kg)", "search (s)"), rows)
    L += ["", _table5_text(res), ""] + _branch_section(res) + _vibration_section(res["vibration"], link_prefix)
    L += ["", "Model differences: the project's kinematics rotate link 2 by link 1's tip slope "
          "(Book 1984 / Yao 1993), which the paper's eq. 18 omits (flexible cases only). EI is taken "
          "from Table V (Table I's E is garbled in the source). Costates include the mixed-constraint "
          "multiplier term σ·K2 of the speed-dependent torque bounds, which the paper's eq. 12 omits."]
    return "\n".join(L) + "\n"
