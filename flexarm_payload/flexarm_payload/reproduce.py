"""``make reproduce``: every published figure of the seed papers, recomputed, in ``docs/reproduction.md``.

``python -m flexarm_payload.reproduce [--quick] [--no-ros] [--out DIR]`` runs, through the public
entry points only (:func:`flexarm_payload.mlcc.open_loop_mlcc`, :func:`~flexarm_payload.mlcc.
open_loop_mlcc_bisection`, :func:`~flexarm_payload.mlcc.search_max_payload`,
:func:`flexarm_payload.search.run_search` / :func:`~flexarm_payload.search.in_process_trial`,
:func:`flexarm_payload.report.write_report`, the ``flexarm-plant`` / ``flexarm-controller`` /
``flexarm-search`` executables), the cases

1. **Yao 1993** (Appendix 2 arm, eq. 28 trajectory, R_p = 10 mm, m_e = 0.1 kg, 64 points): the
   DLCC under the actuator constraint alone and under both, by the load-coefficient iteration and
   by bisection; the evidence for the difference (no-load deviation, quasi-static deflection,
   slope coupling) and a sensitivity table over the suspected parameters.
2. **MLCC paper, Tables 1 and 2**: open- and closed-loop MLCC on a documented trajectory and
   R_p, their ratio, and a sensitivity table over R_p × motion time.
3. **Observer and unmodelled modes** (MLCC Figs. 6–7): RMS error of the modal-rate estimate with
   and without load, and the closed-loop MLCC with a 1-mode and a 2-mode plant.
4. **The ROS graph** (plant + controller + search processes, one parameters file,
   ROS_DOMAIN_ID 57, localhost only): the same search as case 2 (Table 1), compared trial by
   trial with the in-process search.
5. **The planned trajectory in the closed loop** (Robotica 2009 motion): the rigid arm's
   maximum-payload optimal trajectory (``optimal.max_payload``, written as a waypoints file
   with its torques) tracked by the SMC on the flexible EI = 50 arm and on the rigid arm, with
   and without the planned torques as feed-forward, vs a quintic of the same duration:
   closed-loop MLCC of each; 5b. the same on the EI = 50 arm with the trajectory planned on
   the EI = 50 model itself (not with ``--quick``).

and writes ``docs/reproduction.md`` plus plots under ``docs/reproduction/``. Scratch output
(search folders, parameter files, node logs) goes to ``out/reproduce/`` and is replaced on
every run. ``--quick`` is a coarse version (wider tolerances, a smaller grid, fewer variants)
for a smoke run; the committed document comes from the full run.

Choices made here (the papers leave them open) are stated next to each table of the document.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import json
import math
import os
import shutil
import subprocess
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Optional

import numpy as np
import yaml

from flexarm_control.defaults import PAPER_OBSERVER_GAINS
from flexarm_control.trajectories import Yao1993Trajectory, yao1993_trajectory
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.params import resolve_arm_file
from flexarm_sim.prescribed import prescribed_motion

from .mlcc import (TrialVerdict, evaluate_trial, open_loop_mlcc, open_loop_mlcc_bisection,
                   open_loop_response, search_max_payload)
from .search import SearchConfig, in_process_trial, run_search

REPO = Path(__file__).resolve().parents[2]
ROS_DOMAIN_ID = "57"

# ----------------------------------------------------------------- the papers' figures
YAO = dict(arm="yao1993", L=1.05, a=0.1, b=0.01, T=3.0, r_p=0.01, m_e=0.1, n_points=64,
           dlcc_actuator=0.5, dlcc_both=0.341)
MLCC_PAPER = {"mlcc_table1": dict(table="Table 1", open=3.63, closed=4.51),
              "mlcc_table2": dict(table="Table 2", open=2.74, closed=3.87)}
#: the reference motion chosen for the MLCC paper's arms (see the document for the reasons)
MLCC_Q0, MLCC_QF, MLCC_T, MLCC_HOLD, MLCC_RP = [0.0, 0.0], [1.0, 0.5], 2.0, 1.0, 0.01
#: upper end of the closed-loop search on the sensitivity grid (slower motions carry more)
GRID_PAYLOAD_MAX = 40.0
BIND = {"actuator": "act", "accuracy": "acc", None: "?"}


@dataclass(frozen=True)
class Budget:
    """How fine the run is (full: the committed document; quick: a smoke run)."""

    quick: bool
    tolerance: float          # closed-loop bisection tolerance (kg)
    coarse_points: int
    bisect_tol: float         # open-loop bisection tolerance (kg)
    rp_grid: tuple            # m
    t_grid: tuple             # s
    yao_variants: str         # "all" | "short"
    ros_tolerance: float

    @classmethod
    def make(cls, quick: bool) -> "Budget":
        if quick:
            return cls(True, 0.1, 4, 2e-3, (0.01, 0.04), (2.0, 3.0), "short", 0.25)
        return cls(False, 0.01, 6, 1e-4, (0.005, 0.01, 0.02, 0.04), (2.0, 3.0, 4.0), "all", 0.01)


def _log(msg: str) -> None:
    print(f"[reproduce {time.strftime('%H:%M:%S')}] {msg}", flush=True)


def rel_diff(ours, paper) -> Optional[float]:
    if ours is None or paper in (None, 0):
        return None
    return (float(ours) - float(paper)) / float(paper)


# ============================================================== 1. Yao 1993
class Yao1993SmoothStart(Yao1993Trajectory):
    """Yao eq. 28's path with the acceleration ramped in over ``t_r`` instead of stepping.

    Eq. 28 is ``p(t) = (L − a u, L + b u)`` with ``u = t²``: the motion starts from rest with
    the full acceleration ``ü = 2``. Here ``ü = 2 s(t/t_r)`` for t < t_r (s = the quintic
    smoothstep 10τ³ − 15τ⁴ + 6τ⁵) and 2 afterwards, so the path and the acceleration after
    t_r are eq. 28's, the motion lagging by about t_r/2: u = t² − t·t_r + (2/7)t_r² for t ≥ t_r.
    Only the abrupt start differs (a sensitivity case, not the published trajectory).
    """

    def __init__(self, L, t_r, a=0.1, b=0.01, duration=3.0, elbow="down", lengths=None):
        if not (math.isfinite(float(t_r)) and t_r > 0):
            raise ValueError(f"t_r must be > 0, got {t_r!r}")
        self.t_r = float(t_r)
        super().__init__(L, a=a, b=b, duration=duration, elbow=elbow, lengths=lengths)

    def _tip(self, t):
        t = np.asarray(t, dtype=float).reshape(-1)
        tr = self.t_r
        tau = np.clip(t / tr, 0.0, 1.0)
        s = tau ** 3 * (10.0 - 15.0 * tau + 6.0 * tau ** 2)
        s1 = 2.5 * tau ** 4 - 3.0 * tau ** 5 + tau ** 6              # ∫ s dτ
        s2 = 0.5 * tau ** 5 - 0.5 * tau ** 6 + tau ** 7 / 7.0        # ∫∫ s dτ²
        before = t < tr
        u2 = 2.0 * s
        u1 = np.where(before, 2.0 * tr * s1, 2.0 * t - tr)
        u0 = np.where(before, 2.0 * tr * tr * s2, t * t - t * tr + 2.0 * tr * tr / 7.0)
        p = np.stack([self.L - self.a * u0, self.L + self.b * u0], axis=-1)
        pd = np.stack([-self.a * u1, self.b * u1], axis=-1)
        pdd = np.stack([-self.a * u2, self.b * u2], axis=-1)
        return p, pd, pdd


def _links(params: ArmParams, **changes) -> ArmParams:
    return dataclasses.replace(params, links=tuple(dataclasses.replace(lk, **changes)
                                                   for lk in params.links))


def _joints(params: ArmParams, index: Optional[int] = None, **changes) -> ArmParams:
    js = list(params.joints)
    for i in range(len(js)):
        if index is None or i == index:
            js[i] = dataclasses.replace(js[i], **changes)
    return dataclasses.replace(params, joints=tuple(js))


def quasi_static_modes(arm: FlexibleArm, q_r, qd_r, qdd_r) -> np.ndarray:
    """q_f with q̇_f = q̈_f = 0 solving eq. 2-II, M_fr q̈_r + N_f(q, q̇) = 0 (Newton on K)."""
    nj, nf = arm.n_joints, arm.n_modes
    K = arm.stiffness_matrix()[nj:, nj:]
    q_f = np.zeros(nf)
    for _ in range(50):
        M, N = arm.mass_bias(np.r_[q_r, q_f], np.r_[qd_r, np.zeros(nf)])
        step = np.linalg.solve(K, M[nj:, :nj] @ qdd_r + N[nj:])
        q_f = q_f - step
        if np.max(np.abs(step)) < 1e-15:
            break
    return q_f


def quasi_static_deviation(arm: FlexibleArm, traj, t) -> np.ndarray:
    """|flexible tip − rigid tip| with the modes in quasi-static equilibrium along ``traj``."""
    q, qd, qdd = traj.sample(np.asarray(t, dtype=float))
    out = np.empty(len(t))
    for k in range(len(t)):
        q_f = quasi_static_modes(arm, q[k], qd[k], qdd[k])
        out[k] = np.linalg.norm(arm.tip_position(np.r_[q[k], q_f]) - arm.rigid_tip_position(q[k]))
    return out


def _point_rows(n_steps: int, n_points: int) -> np.ndarray:
    return np.unique(np.rint(np.linspace(0, n_steps, n_points)).astype(int))


def start_state_trial(params: ArmParams, traj, payload: float, r_p: float, constraints,
                      start: str = "rest", n_points: int = 64, dt: float = 1e-3) -> TrialVerdict:
    """Open-loop (prescribed-motion) trial with the modes starting at rest or quasi-static.

    ``start='rest'`` is :func:`~flexarm_payload.mlcc.open_loop_trial`'s case (cross-check);
    ``start='quasi_static'`` starts the modes in the equilibrium of eq. 2-II at t = 0 under the
    initial acceleration (q̇_f(0) = 0), i.e. as if the arm had been accelerating forever.
    """
    arm = FlexibleArm(params.with_payload(float(payload)))
    q0, qd0, qdd0 = (a[0] for a in traj.sample(np.array([0.0])))
    q_f0 = quasi_static_modes(arm, q0, qd0, qdd0) if start == "quasi_static" else None
    out = prescribed_motion(arm, traj, dt, q_f0=q_f0)
    rows = _point_rows(out["t"].size - 1, n_points)
    nj = arm.n_joints
    t = out["t"][rows]
    tip = np.array([arm.tip_position(q) for q in out["q"][rows]])
    tip_ref = traj.tip_path(t, [lk.length for lk in params.links])
    return evaluate_trial(t, tip, tip_ref, out["tau"][rows], out["qd"][rows, :nj],
                          params.stall_torques(), params.no_load_speeds(), r_p,
                          mode="open_loop", constraints=constraints, payload=float(payload))


def start_state_dlcc(params, traj, r_p, constraints, start, tol=1e-3, m_hi=3.0):
    """DLCC with :func:`start_state_trial` by sweep + bisection (search_max_payload)."""
    res = search_max_payload(lambda m: start_state_trial(params, traj, m, r_p, constraints, start),
                             0.0, m_hi, coarse_points=7, tol=tol)
    binding = None
    fails = sorted((m, v) for m, v in res.trials if not v.passed)
    if fails:
        binding = fails[0][1].binding_constraint
    return (res.mlcc_kg or 0.0), binding, res


def link_deflection_trial(params: ArmParams, traj, payload: float, r_p: float, n_points: int = 64,
                          dt: float = 1e-3, n_x: int = 21) -> TrialVerdict:
    """Open-loop trial judging the largest *link* deflection max_i,x |w_i(x)| against R_p instead of
    the end-effector shift (a reading of Yao's "Def" as the links' own deflection; sensitivity only).

    The verdict comes from :func:`evaluate_trial` with a synthetic tip displaced from the desired
    one by exactly that deflection, so actuator and accuracy are judged at the same points.
    """
    arm = FlexibleArm(params.with_payload(float(payload)))
    r = open_loop_response(arm, traj, dt)
    rows = _point_rows(r.t.size - 1, n_points)
    xs = [np.linspace(0.0, lk.length, n_x) for lk in params.links]
    defl = np.array([max(float(np.max(np.abs(arm.deflection(r.q[k], i, xs[i])))) for i in range(arm.n_joints))
                     for k in rows])
    tip = r.tip_ref[rows] + np.c_[defl, np.zeros_like(defl)]
    return evaluate_trial(r.t[rows], tip, r.tip_ref[rows], r.tau[rows], r.qd[rows, :arm.n_joints],
                          params.stall_torques(), params.no_load_speeds(), r_p, mode="open_loop",
                          payload=float(payload))


def _yao_variants(budget: Budget):
    """(key, label, what changes, params, trajectory, n_points) of the sensitivity table."""
    p0 = ArmParams.from_yaml(YAO["arm"])
    traj = yao1993_trajectory(L=YAO["L"], a=YAO["a"], b=YAO["b"], duration=YAO["T"])
    smooth = lambda tr: Yao1993SmoothStart(YAO["L"], tr, a=YAO["a"], b=YAO["b"], duration=YAO["T"])  # noqa: E731
    rows = [
        ("baseline", "as published", "EI = 1.0494 N m², ρ = 0.405 kg/m, 1 pinned–pinned mode/link, "
         "64 points, rest start", p0, traj, YAO["n_points"]),
        ("dense", "dense sampling", "constraints at every 1 ms step instead of 64 points",
         p0, traj, None),
        ("ei10", "I = 9.9e-11 m⁴", "EI × 10 (one digit of the exponent garbled)",
         _links(p0, flexural_rigidity=10 * p0.links[0].flexural_rigidity), traj, YAO["n_points"]),
        ("ei100", "I = 9.9e-10 m⁴", "EI × 100",
         _links(p0, flexural_rigidity=100 * p0.links[0].flexural_rigidity), traj, YAO["n_points"]),
        ("rho", "ρ = 4.05 kg/m", "linear density × 10 (reading '4.05 × 10⁻¹' as 4.05)",
         _links(p0, linear_density=4.05), traj, YAO["n_points"]),
        ("modes2", "2 modes/link", "two pinned–pinned modes per link", p0.with_modes(2), traj,
         YAO["n_points"]),
        ("clamped", "clamped–free modes", "cantilever mode shape (hub angle as joint angle)",
         _links(p0, mode_shape="clamped_free"), traj, YAO["n_points"]),
        ("rigid", "rigid links", "0 modes: no deflection (actuator reference)", p0.with_modes(0),
         traj, YAO["n_points"]),
        ("smooth1", "smooth start, t_r = 1 s", "acceleration ramped in over 1 s (≈ 1 period)",
         p0, smooth(1.0), YAO["n_points"]),
        ("smooth2", "smooth start, t_r = 2 s", "acceleration ramped in over 2 s", p0, smooth(2.0),
         YAO["n_points"]),
        ("elbow025", "elbow mass 0.25 kg", "Yao's joint mass M_1 (not in App. 2) = 0.25 kg",
         _joints(p0, 1, mass=0.25), traj, YAO["n_points"]),
        ("elbow05", "elbow mass 0.5 kg", "M_1 = 0.5 kg", _joints(p0, 1, mass=0.5), traj,
         YAO["n_points"]),
        ("hub", "hub inertia 0.01 kg m²", "actuator inertia J_i = 0.01 kg m² at both joints",
         _joints(p0, None, hub_inertia=0.01), traj, YAO["n_points"]),
    ]
    if budget.yao_variants == "short":
        keep = {"baseline", "ei10", "rho", "smooth1", "rigid"}
        rows = [r for r in rows if r[0] in keep]
    return rows


def run_yao(budget: Budget, plots: Path) -> dict:
    p0 = ArmParams.from_yaml(YAO["arm"])
    traj = yao1993_trajectory(L=YAO["L"], a=YAO["a"], b=YAO["b"], duration=YAO["T"])
    r_p, m_e, npts = YAO["r_p"], YAO["m_e"], YAO["n_points"]
    out: dict = {"main": {}, "variants": [], "evidence": {}, "reading": {}}
    _log("Yao 1993: actuator only / both constraints, iteration and bisection")
    for key, cons in (("actuator", ("actuator",)), ("both", ("actuator", "accuracy"))):
        it = open_loop_mlcc(p0, traj, r_p, m_init=m_e, constraints=cons, n_points=npts)
        bis = open_loop_mlcc_bisection(p0, traj, r_p, m_init=m_e, constraints=cons,
                                       n_points=npts, tol=budget.bisect_tol)
        out["main"][key] = dict(iteration=it.mlcc_kg, bisection=bis.mlcc_kg,
                                binding=it.binding_constraint, binding_bis=bis.binding_constraint,
                                converged=it.converged, iterations=len(it.iterations),
                                stop=it.stop_reason, first_iterate=it.iterations[0],
                                t_joint=tuple(it.final.joint_time_of_max_ratio) if it.final else None,
                                ratio_joint=tuple(it.final.joint_max_torque_ratio) if it.final else None,
                                no_load_dev=it.no_load.max_deviation,
                                no_load_t=it.no_load.time_of_max_deviation)

    # ---- evidence: what the deviation is and where it comes from
    arm0 = FlexibleArm(p0)
    resp0 = open_loop_response(arm0, traj)
    q_r = resp0.q[:, :2]
    rigid = np.array([arm0.rigid_tip_position(q) for q in q_r])
    eq23 = np.linalg.norm(resp0.tip - rigid, axis=1)          # |B_f − B_r| (Yao eq. 23)
    alpha1 = arm0.links[0].tip_slope[0] * resp0.q[:, 2]       # link-1 tip slope φ1'(L)·q11
    slope_part = p0.links[1].length * np.abs(alpha1)
    mask = resp0.deviation > 1e-4 * resp0.deviation.max()
    t_dense = np.linspace(0.0, YAO["T"], 61)
    qs0 = quasi_static_deviation(arm0, traj, t_dense)
    i_pk = int(np.argmax(resp0.deviation))
    q_start = traj.sample(np.array([0.0]))[0][0]
    freqs = arm0.natural_frequencies(np.r_[q_start, np.zeros(arm0.n_modes)]) / (2 * math.pi)
    # period of the coupled first mode from the deviation's oscillation (rest-to-peak = half period)
    ev = out["evidence"]
    ev.update(peak=float(resp0.deviation[i_pk]), t_peak=float(resp0.t[i_pk]),
              qs_t0=float(qs0[0]), qs_max=float(qs0.max()), amplification=float(resp0.deviation[i_pk] / qs0[0]),
              eq23_vs_dev=float(np.max(np.abs(eq23 - resp0.deviation))),
              slope_rel=float(np.max(np.abs(slope_part[mask] - resp0.deviation[mask]) / resp0.deviation[mask])),
              locked_freq_hz=float(freqs[0]), coupled_freq_hz=float(1.0 / (2.0 * resp0.t[i_pk])),
              ei=p0.links[0].flexural_rigidity, acc0=(-2 * YAO["a"], 2 * YAO["b"]))
    qs_start = start_state_trial(p0, traj, 0.0, r_p, ("actuator", "accuracy"), "quasi_static", npts)
    rest_start = start_state_trial(p0, traj, 0.0, r_p, ("actuator", "accuracy"), "rest", npts)
    ev.update(qs_start_peak=qs_start.max_deviation, rest_start_peak=rest_start.max_deviation)
    # deviation per kg: quasi-static at t = 0 and dynamic peak
    arm341 = FlexibleArm(p0.with_payload(YAO["dlcc_both"]))
    ev["qs_t0_341"] = float(quasi_static_deviation(arm341, traj, [0.0])[0])
    ev["peak_341"] = float(open_loop_response(arm341, traj).deviation.max())

    # ---- the reading of the load coefficient (Yao eq. 9, 12, 16, 17: one shot from m_e)
    first = out["main"]["actuator"]["first_iterate"]            # (m_e, C_a, C_p, C)
    resp_e = open_loop_response(arm0.with_payload(m_e), traj)
    rows = _point_rows(resp0.t.size - 1, npts)
    from flexarm_sim import torque_envelope
    lo, hi = torque_envelope(resp0.qd[rows, :2], p0.stall_torques(), p0.no_load_speeds())
    tau_n, tau_e = resp0.tau[rows], resp_e.tau[rows]
    tau_a = np.maximum(hi - tau_e, lo - tau_e)                   # eq. 12c as printed
    den = tau_e.max(axis=0) - tau_n.max(axis=0)                  # eq. 16: max − max per joint
    c_lit = np.min(tau_a / den[None, :])
    dn, de = resp0.deviation[rows], resp_e.deviation[rows]
    cp_lit = float(np.min((r_p - de) / (de.max() - dn.max())))
    out["reading"] = dict(one_shot=m_e * first[1], one_shot_extra=m_e * (first[1] - 1.0),
                          literal_den=tuple(float(x) for x in den), literal_c=float(c_lit),
                          literal_m=float(m_e * c_lit), literal_cp=cp_lit,
                          dev_e=float(de.max()))

    # ---- sensitivity table
    _log("Yao 1993: sensitivity variants")
    for key, label, what, params, tr, n_points in _yao_variants(budget):
        t0 = time.perf_counter()
        a = open_loop_mlcc(params, tr, r_p, m_init=m_e, constraints=("actuator",), n_points=n_points)
        b = open_loop_mlcc(params, tr, r_p, m_init=m_e, n_points=n_points)
        out["variants"].append(dict(
            key=key, label=label, what=what, actuator=a.mlcc_kg, both=b.mlcc_kg,
            binding=b.binding_constraint, converged=a.converged and b.converged,
            no_load_dev=a.no_load.max_deviation, no_load_t=a.no_load.time_of_max_deviation,
            t_joint1=a.final.joint_time_of_max_ratio[0] if a.final and a.mlcc_kg > 0 else None,
            seconds=time.perf_counter() - t0))
    _log("Yao 1993: quasi-static start (sweep + bisection)")
    a_qs, _, _ = start_state_dlcc(p0, traj, r_p, ("actuator",), "quasi_static", tol=budget.bisect_tol * 10)
    b_qs, bind_qs, _ = start_state_dlcc(p0, traj, r_p, ("actuator", "accuracy"), "quasi_static",
                                         tol=budget.bisect_tol * 10)
    _log("Yao 1993: link deflection instead of the tip shift (sweep + bisection)")
    res_ld = search_max_payload(lambda m: link_deflection_trial(p0, traj, m, r_p, npts), 0.0, 3.0,
                                coarse_points=7, tol=budget.bisect_tol * 10)
    fails = sorted((mm, v) for mm, v in res_ld.trials if not v.passed)
    ld0 = link_deflection_trial(p0, traj, 0.0, r_p, npts)
    out["variants"].append(dict(key="linkdefl", label="deflection = link deflection",
                                what="R_p applied to max over links and x of abs w_i(x) (the links' own deflection, here the "
                                     "modal amplitude) instead of the tip shift (bisection)",
                                actuator=None, both=res_ld.mlcc_kg or 0.0,
                                binding=fails[0][1].binding_constraint if fails else None, converged=True,
                                no_load_dev=ld0.max_deviation, no_load_t=ld0.time_of_max_deviation,
                                t_joint1=None, seconds=0.0))
    out["variants"].append(dict(key="qs", label="quasi-static start",
                                what="modes start in equilibrium under the initial acceleration "
                                     "(bisection, not the iteration)",
                                actuator=a_qs, both=b_qs, binding=bind_qs, converged=True,
                                no_load_dev=qs_start.max_deviation,
                                no_load_t=qs_start.time_of_max_deviation, t_joint1=None, seconds=0.0))
    # an EI factor sweep for the plot
    out["ei_sweep"] = []
    for f in ((1, 3, 10, 30, 100) if not budget.quick else (1, 10, 100)):
        pe = _links(p0, flexural_rigidity=f * p0.links[0].flexural_rigidity)
        b = open_loop_mlcc(pe, traj, r_p, m_init=m_e, n_points=npts)
        a = open_loop_mlcc(pe, traj, r_p, m_init=m_e, n_points=npts, constraints=("actuator",))
        out["ei_sweep"].append((f, a.mlcc_kg, b.mlcc_kg, b.binding_constraint, b.no_load.max_deviation))
    out["plots"] = _yao_plots(p0, traj, out, plots)
    return out


# ------------------------------------------------------------------- plotting helpers
def _figure(figsize=(8, 5)):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure
    fig = Figure(figsize=figsize, dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _yao_plots(p0, traj, res, plots: Path) -> dict:
    from flexarm_sim import torque_envelope
    plots.mkdir(parents=True, exist_ok=True)
    files = {}
    arm0 = FlexibleArm(p0)
    m_act = res["main"]["actuator"]["iteration"]
    fig = _figure((9, 4.6))
    ax = fig.subplots()
    t_qs = np.linspace(0, YAO["T"], 61)
    for m, color, lab in ((0.0, "black", "no load"), (YAO["dlcc_both"], "tab:orange", "0.341 kg (Yao's DLCC, both)"),
                          (m_act, "tab:blue", f"{m_act:.3f} kg (our actuator-only DLCC)")):
        arm = arm0.with_payload(m)
        r = open_loop_response(arm, traj)
        ax.plot(r.t, 1e3 * r.deviation, color=color, lw=1.4, label=f"{lab}, rest start")
        ax.plot(t_qs, 1e3 * quasi_static_deviation(arm, traj, t_qs), color=color, lw=1.0, ls="--",
                label=f"{lab}, quasi-static deflection")
    ax.axhline(1e3 * YAO["r_p"], color="tab:red", lw=1.0, label="R_p = 10 mm")
    ax.set_xlabel("time [s]")
    ax.set_ylabel("|flexible tip − rigid tip| [mm]")
    ax.set_title("Yao 1993 arm, eq. 28: end-effector deviation (cf. Yao Fig. 10)", fontsize=10)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7.5, ncols=2, loc="upper right")
    files["yao_deviation"] = plots / "yao_deviation.png"
    fig.savefig(files["yao_deviation"])

    r = open_loop_response(arm0.with_payload(m_act), traj)
    lo, hi = torque_envelope(r.qd[:, :2], p0.stall_torques(), p0.no_load_speeds())
    fig = _figure((9, 4.4))
    axes = fig.subplots(1, 2, sharex=True)
    rows = _point_rows(r.t.size - 1, YAO["n_points"])
    for j, ax in enumerate(axes):
        ax.plot(r.t, r.tau[:, j], color="tab:blue", lw=1.3, label="required τ (eq. 2-I)")
        ax.plot(r.t[rows], r.tau[rows, j], "o", ms=2.5, color="tab:blue", label="64 points")
        ax.plot(r.t, hi[:, j], "--", color="tab:red", lw=1.0, label="τ_U")
        ax.plot(r.t, lo[:, j], "--", color="tab:green", lw=1.0, label="τ_L")
        ax.set_title(f"joint {j + 1}", fontsize=10)
        ax.set_xlabel("time [s]")
        ax.set_ylabel("torque [N m]")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7.5)
    fig.suptitle(f"Yao 1993 arm at the actuator-only DLCC {m_act:.3f} kg (cf. Yao Fig. 6)", fontsize=10)
    files["yao_torques"] = plots / "yao_torques.png"
    fig.savefig(files["yao_torques"])

    fig = _figure((6.5, 4.2))
    ax = fig.subplots()
    f, a, b = (np.array([x[i] for x in res["ei_sweep"]], dtype=float) for i in range(3))
    ax.semilogx(f, a, "o-", label="actuator only")
    ax.semilogx(f, b, "s-", label="both constraints")
    ax.axhline(YAO["dlcc_actuator"], color="tab:blue", ls=":", lw=1, label="Yao: 0.5 kg")
    ax.axhline(YAO["dlcc_both"], color="tab:orange", ls=":", lw=1, label="Yao: 0.341 kg")
    ax.set_xlabel("EI / (1.06e11 × 9.9e-12 N m²)")
    ax.set_ylabel("DLCC [kg]")
    ax.set_title("Yao 1993 arm: DLCC vs flexural rigidity (sensitivity, not a fit)", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    files["yao_ei"] = plots / "yao_ei_sweep.png"
    fig.savefig(files["yao_ei"])
    return {k: str(v) for k, v in files.items()}


# ============================================================== 2. the MLCC paper
def arm_variant_file(name: str, folder: Path, n_modes: int) -> Path:
    """A copy of a built-in arm file with ``n_modes`` per link (for a 1-mode plant)."""
    data = yaml.safe_load(resolve_arm_file(name).read_text())
    for link in data["links"]:
        link["n_modes"] = {"value": int(n_modes), "unit": "1",
                           "source": f"reproduce.py: {name} with {n_modes} mode(s) per link"}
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


def _robust_trial(config: SearchConfig, diverged: list) -> Callable:
    """in_process_trial; a trial whose loop diverges (NaN torque) counts as an accuracy failure."""
    def trial(m, _index):
        try:
            return in_process_trial(config, m)[0], None
        except (ValueError, FloatingPointError) as exc:
            diverged.append((float(m), str(exc)))
            nj = config.plant_params().n_joints
            return TrialVerdict(
                passed=False, binding_constraint="accuracy", mode="closed_loop",
                max_deviation=math.inf, max_torque_ratio=math.inf, saturation_time=config.duration,
                first_violation_time=0.0, violated=("accuracy",), accuracy_bound=config.accuracy_bound,
                accuracy_utilisation=math.inf, time_of_max_deviation=0.0, first_accuracy_violation=0.0,
                first_actuator_violation=None, joint_max_torque_ratio=(math.inf,) * nj,
                joint_saturation_time=(config.duration,) * nj, joint_time_of_max_ratio=(0.0,) * nj,
                saturated=True, payload=float(m), extra={"diverged": str(exc)}), None
    return trial


def search(config: SearchConfig, folder: Path) -> dict:
    """run_search into a fresh ``folder``; the summary plus timing and divergence notes."""
    if folder.exists():
        shutil.rmtree(folder)
    diverged: list = []
    t0 = time.perf_counter()
    doc = run_search(config, folder, closed_loop_trial=_robust_trial(config, diverged),
                     log=lambda _msg: None)
    doc = dict(doc)
    doc["_seconds"] = time.perf_counter() - t0
    doc["_diverged"] = diverged
    return doc


def _summ(doc: dict) -> dict:
    cl = doc.get("closed_loop") or {}
    mlcc = doc.get("mlcc_closed_loop_kg")
    rows = sorted(doc.get("trials", []), key=lambda r: r["payload_kg"])
    at = [r for r in rows if mlcc is not None and abs(r["payload_kg"] - mlcc) < 1e-12]
    above = [r for r in rows if mlcc is not None and r["payload_kg"] > mlcc and not r["passed"]]
    edge = None
    if at and above:
        edge = dict(m_pass=mlcc, dev_pass=at[0]["max_deviation_m"], sat_pass=at[0]["saturation_time_s"],
                    m_fail=above[0]["payload_kg"], dev_fail=above[0]["max_deviation_m"],
                    sat_fail=above[0]["saturation_time_s"])
    return dict(edge=edge, open=doc.get("mlcc_open_loop_kg"), open_binding=doc.get("binding_constraint_open_loop"),
                closed=doc.get("mlcc_closed_loop_kg"), closed_binding=doc.get("binding_constraint_closed_loop"),
                status=cl.get("status"), monotonic=cl.get("monotonic"), n_trials=len(doc.get("trials", [])),
                open_dev=(doc.get("open_loop") or {}).get("max_deviation_m"),
                open_ratio=(doc.get("open_loop") or {}).get("max_torque_ratio"),
                diverged=len(doc.get("_diverged", [])), seconds=doc.get("_seconds"))


def _closed_at(doc: dict, payload) -> Optional[dict]:
    rows = [r for r in doc.get("trials", []) if payload is not None and abs(r["payload_kg"] - payload) < 1e-12]
    return rows[0] if rows else None


def run_mlcc(budget: Budget, scratch: Path, plots: Path) -> dict:
    from .report import write_report
    out: dict = {"main": {}, "alt": {}, "grid": {}, "lambda_p": {}}
    for arm in MLCC_PAPER:
        _log(f"MLCC paper, {arm}: main case")
        cfg = mlcc_config(arm, budget)
        folder = scratch / f"{arm}_main"
        doc = search(cfg, folder)
        s = _summ(doc)
        s["no_load_closed"] = _closed_at(doc, 0.0)
        # no-load deviations, open vs closed loop (does the controller improve the accuracy?)
        from .mlcc import open_loop_trial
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
        _log(f"MLCC paper, {arm}: Yao eq. 28 trajectory (alternative)")
        alt = mlcc_config(arm, budget, hold=0.0, payload_max=100.0,
                          trajectory={"trajectory.type": "yao1993", "trajectory.a": 0.1,
                                      "trajectory.b": 0.01, "trajectory.duration": 3.0})
        out["alt"][arm] = _summ(search(alt, scratch / f"{arm}_yao28"))
        # the paper's λ' > 0 (eq. 8), a small positive value
        _log(f"MLCC paper, {arm}: closed loop with lambda' = +0.05")
        lp = mlcc_config(arm, budget, open_loop=False, lambda_prime=0.05)
        out["lambda_p"][arm] = _summ(search(lp, scratch / f"{arm}_lambda_p"))
        for r_p in budget.rp_grid:
            for T in budget.t_grid:
                if r_p == MLCC_RP and T == MLCC_T:
                    out["grid"][arm, r_p, T] = s          # the main case
                    continue
                _log(f"MLCC paper, {arm}: sensitivity R_p = {r_p * 1e3:g} mm, T = {T:g} s")
                g = mlcc_config(arm, budget, r_p=r_p, T=T, payload_max=GRID_PAYLOAD_MAX)
                out["grid"][arm, r_p, T] = _summ(search(g, scratch / f"{arm}_grid_{r_p * 1e3:g}mm_{T:g}s"))
    return out


# ============================================================== 3. observer and unmodelled modes
def _rate_errors(config: SearchConfig, payload: float) -> dict:
    verdict, rec = in_process_trial(config, payload)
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
    out: dict = {"rates": [], "plant_modes": {}, "case": {}}
    for arm in MLCC_PAPER:
        r_p, s = feasible_case(mlcc, arm)
        out["case"][arm] = r_p
        cfg = mlcc_config(arm, budget, r_p=r_p, payload_max=10.0 if r_p == MLCC_RP else GRID_PAYLOAD_MAX)
        loads = [0.0, float(s["closed"])] if s["closed"] else [0.0]
        for gains_name, extra in (("default (k12 = 1e3)", {}),
                                  ("paper (k12 = 1e5)", {f"observer.{k}": v for k, v in PAPER_OBSERVER_GAINS.items()})):
            c = (SearchConfig.from_dict({**cfg.to_dict(), "controller": {**cfg.controller, **extra}})
                 if extra else cfg)
            for m in loads:
                _log(f"observer: {arm}, {gains_name}, {m:.3f} kg")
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
        for label, plant in (("2 modes/link (paper)", arm), ("1 mode/link", str(one))):
            _log(f"unmodelled mode: {arm}, plant {label}")
            cfg = mlcc_config(plant, budget, controller_arm=arm, r_p=r_p,
                              payload_max=10.0 if r_p == MLCC_RP else GRID_PAYLOAD_MAX)
            tag = "2mode" if plant == arm else "1mode"
            out["plant_modes"][arm, label] = _summ(search(cfg, scratch / f"{arm}_plant_{tag}"))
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
    path.write_text("# written by flexarm_payload.reproduce (case 4: the ROS graph)\n"
                    + yaml.safe_dump(doc, sort_keys=False))
    return path


def run_ros(budget: Budget, scratch: Path, timeout: float = 900.0) -> dict:
    from .cli import config_from_sections, load_params_file
    from .demo import graph_env, run_graph_search
    folder = scratch / "ros_graph"
    if folder.exists():
        shutil.rmtree(folder)
    graph_out = folder / "graph"
    params = ros_params_file(folder / "params.yaml", budget, graph_out)
    env = graph_env(ROS_DOMAIN_ID)
    logs = folder / "logs"
    logs.mkdir(parents=True, exist_ok=True)
    _log(f"ROS graph: plant + controller + search on ROS_DOMAIN_ID={ROS_DOMAIN_ID} (localhost)")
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
    _log("ROS graph: the same search in-process")
    config = config_from_sections(load_params_file(params))
    t1 = time.perf_counter()
    local = run_search(config, folder / "in_process", log=lambda _m: None)
    res["in_process_seconds"] = time.perf_counter() - t1
    gt = {round(r["payload_kg"], 12): r for r in graph["trials"]}
    lt = {round(r["payload_kg"], 12): r for r in local["trials"]}
    common = sorted(set(gt) & set(lt))
    res.update(
        graph=_summ(graph), local=_summ(local), same_digest=graph.get("config_digest") == local.get("config_digest"),
        same_payloads=set(gt) == set(lt), n_trials=(len(gt), len(lt)),
        max_dev_diff=max((abs(gt[m]["max_deviation_m"] - lt[m]["max_deviation_m"]) for m in common), default=None),
        differing=[(m, gt[m]["index"], gt[m]["max_deviation_m"], lt[m]["max_deviation_m"],
                    gt[m]["max_torque_ratio"], lt[m]["max_torque_ratio"]) for m in common
                   if gt[m]["max_deviation_m"] != lt[m]["max_deviation_m"]
                   or gt[m]["max_torque_ratio"] != lt[m]["max_torque_ratio"]],
        same_verdicts=all(gt[m]["passed"] == lt[m]["passed"] for m in common))
    return res


# ============================================================== 5. planned trajectory vs quintic
#: Robotica 2009's motion (Section 5): p0 = (0.5, 0) → pf = (0.5, 0.5), elbow up at both, t_f = 1 s;
#: planned on the rigid arm at its maximum payload, tracked on the flexible EI = 50 arm
OPT = dict(planner="robotica2009_rigid", plant="robotica2009_ei50", p0=(0.5, 0.0), pf=(0.5, 0.5),
           elbows=("up", "up"), tf=1.0, hold=0.5, r_p=0.01)
#: the three references of the comparison (labels of the document's table)
OPT_CASES = ("optimal + feed-forward", "optimal", "quintic")


def plan_max_payload(folder: Path, *, planner=OPT["planner"], tf=OPT["tf"], m_min=1.0, step=1.0,
                     e=0.05) -> dict:
    """The planner arm's maximum payload (Robotica 2009 Fig. 2 search, ``optimal.max_payload`` from
    ``m_min`` by ``step`` to the accuracy ``e``) along OPT's motion, and its trajectory file
    (t, q1, q2, tau1, tau2: ``optimal.write_trajectory``)."""
    from . import optimal as op
    arm = FlexibleArm(ArmParams.from_yaml(planner))
    L1, L2 = (link.length for link in arm.params.links)
    q0, qf = op.boundary_configs(OPT["p0"], OPT["pf"], L1, L2)[OPT["elbows"]]
    with np.errstate(divide="ignore", invalid="ignore"):   # the barrier's trial steps (as flexarm-plan)
        res = op.max_payload(arm, q0, qf, tf, m_min=m_min, step=step, e=e, solve_kw=op.solve_settings(arm))
    if res.best is None:
        raise RuntimeError(f"no optimal trajectory for {planner} even at {m_min} kg")
    folder.mkdir(parents=True, exist_ok=True)
    path = op.write_trajectory(res.best, folder / f"{planner}_maxpayload.csv")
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
        _log(f"planned trajectory: maximum payload of {planner} (optimal.max_payload) ...")
        plan = plan_max_payload(scratch / "optimal", planner=planner, **(plan_kw or {}))
        _log(f"planned trajectory: {plan['m_plan']:.4f} kg in {plan['seconds']:.0f} s")
    out = {"plan": plan, "rows": {}}
    for plant, modes in plants:
        for label, cfg in feedforward_configs(plan, budget, plant=plant, modes_per_link=modes,
                                              **config_kw).items():
            _log(f"closed-loop MLCC on {plant} along the {label} reference")
            tag = label.replace(" + ", "_").replace(" ", "_")
            doc = search(cfg, scratch / f"ff_{Path(plan['planner']).stem}_{Path(plant).stem}_{tag}")
            s = _summ(doc)
            at = _closed_at(doc, s["closed"])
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
    L.append(f"Planner: `optimal.max_payload` on `{plan['planner']}` (Robotica 2009 Fig. 2 search, w2 = 0, "
             f"e = {plan['e']:g} kg), q = ({q0[0]:.0f}°, {q0[1]:.0f}°) → ({qf[0]:.0f}°, {qf[1]:.0f}°) in "
             f"{plan['tf']:g} s: maximum payload **{plan['m_plan']:.3f} kg** "
             f"({plan['seconds']:.0f} s; the optimal torques sit on the motor envelope "
             f"{100 * plan['saturation']:.0f} % of the time), written with `optimal.write_trajectory` "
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
        L.append(f"| `{plant}` ({s['config'].controller['modes_per_link']}) | {label} | {_closed_text(s)} | "
                 f"{s['closed_binding']} | {_mm(s['dev_at_mlcc'])} | {'yes' if s['planned_passed'] else 'no'} / "
                 f"{_mm(s['planned_dev'])} / {s['planned_saturation']:.3f} | {sweep} | {s['n_trials']} |")
    L.append("")
    for plant in dict.fromkeys(p for p, _ in rows):
        ff, opt, qu = (rows[plant, c] for c in OPT_CASES)
        txt = (f"* `{plant}`: along the optimal trajectory the closed loop (eq. 27) carries {_closed_text(opt)} kg, "
               f"along the quintic {_closed_text(qu)} kg; at the planned payload the optimal trajectory "
               f"{'passes' if opt['planned_passed'] else 'fails'} ({_mm(opt['planned_dev'])} mm) with eq. 27 and "
               f"{'passes' if ff['planned_passed'] else 'fails'} ({_mm(ff['planned_dev'])} mm) with feed-forward, "
               f"the quintic {'passes' if qu['planned_passed'] else 'fails'} ({_mm(qu['planned_dev'])} mm).")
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


# ============================================================== 6. the document
def _kg(v, digits=3) -> str:
    if v is None:
        return "none"
    if isinstance(v, float) and math.isinf(v):
        return "∞"
    return f"{v:.{digits}f}"


def _pct(v) -> str:
    return "—" if v is None else f"{100 * v:+.0f} %"


def _mm(v) -> str:
    return "—" if v is None else f"{1e3 * v:.2f}"


def _closed_text(s) -> str:
    if s["closed"] is None:
        return "0 (fails at no load)" if s["status"] == "below_range" else "none"
    txt = _kg(s["closed"])
    if s["status"] == "above_range":
        txt = f"≥ {txt} (all passed)"
    if s.get("monotonic") is False:
        txt += " (non-monotonic)"
    return txt


def _rel(path: str, doc: Path) -> str:
    return os.path.relpath(path, doc.parent)


def _git() -> tuple:
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True,
                              text=True, timeout=10).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], cwd=REPO,
                               capture_output=True, text=True, timeout=10).stdout.strip()
        return head or "unknown", bool(dirty)
    except (OSError, subprocess.SubprocessError):
        return "unknown", False


def write_document(doc_path: Path, budget: Budget, yao: dict, mlcc: dict, obs: dict,
                   ros: Optional[dict], seconds: float) -> None:
    head, dirty = _git()
    L: list = []
    w = L.append
    cmd = "make reproduce" + ("  (python -m flexarm_payload.reproduce --quick)" if budget.quick else
                              "  (python -m flexarm_payload.reproduce)")
    w("# Reproduction of the seed papers' figures")
    w("")
    w(f"Generated by `{cmd}` on {datetime.datetime.now().astimezone().strftime('%Y-%m-%d %H:%M %Z')}, "
      f"commit `{head}`{' (with uncommitted changes in the working tree)' if dirty else ''}; "
      f"{'QUICK (coarse) run; ' if budget.quick else ''}total runtime {seconds / 60:.1f} min on this machine. "
      "Every number and plot below comes from that command; nothing is edited by hand. "
      "Scratch output (search folders, parameter files, node logs) is in `out/reproduce/`.")
    w("")
    w("Reading guide: *ours* is this code base, *paper* the published figure, *rel.* = (ours − paper)/paper. "
      "Statements marked **most likely explanation** are our interpretation of the evidence, not facts "
      "from the papers.")
    w("")

    # ---------------------------------------------------------------- Yao
    m, ev, rd = yao["main"], yao["evidence"], yao["reading"]
    w("## 1. Yao 1993 — DLCC of the Appendix 2 arm")
    w("")
    w("Arm `flexarm_sim/config/yao1993.yaml` (L = 1.05 m, ρ = 0.405 kg/m, EI = 1.06e11 × 9.9e-12 = "
      f"{ev['ei']:.4f} N m², one pinned–pinned mode per link, stall torque 0.63 N m, no-load speed 3.5 rad/s, "
      "no gravity, no joint masses); trajectory eq. 28 (x = L − 0.1 t², y = L + 0.01 t², 0–3 s, "
      "q(0) = (0, 90°), modes at rest at t = 0); R_p = 10 mm; m_e = 0.1 kg; constraints checked at 64 "
      "points; open loop (prescribed joint motion, `open_loop_mlcc` / `open_loop_mlcc_bisection`).")
    w("")
    w("| case | paper | ours: iteration | ours: bisection | rel. | binding (ours) | assumptions |")
    w("|---|---|---|---|---|---|---|")
    for key, label, paper in (("actuator", "actuator constraint only", YAO["dlcc_actuator"]),
                              ("both", "actuator + accuracy (R_p = 10 mm)", YAO["dlcc_both"])):
        r = m[key]
        bind = r["binding"]
        if key == "actuator":
            bind += f" (joint 1 at t = {r['t_joint'][0]:.2f} s; paper: joint 1 at ≈ 1.2 s)"
        else:
            bind += f" (no-load arm already {1e3 * r['no_load_dev']:.2f} mm > R_p at t = {r['no_load_t']:.2f} s)"
        w(f"| {label} | {paper} kg | {_kg(r['iteration'])} kg | {_kg(r['bisection'], 4)} kg | "
          f"{_pct(rel_diff(r['iteration'], paper))} | {bind} | App. 2 values as printed; point mass load |")
    w("")
    w(f"Plots: [deviation vs time]({_rel(yao['plots']['yao_deviation'], doc_path)}) (cf. Yao Fig. 10), "
      f"[torques vs envelope at the actuator-only DLCC]({_rel(yao['plots']['yao_torques'], doc_path)}) "
      f"(cf. Fig. 6), [DLCC vs EI]({_rel(yao['plots']['yao_ei'], doc_path)}).")
    w("")
    w("### Evidence: what the deviation is")
    w("")
    w(f"* **It is eq. 23.** In open loop the joints follow the rigid inverse kinematics exactly, so the deviation "
      f"from the desired path equals |B_f − B_r| (flexible vs rigid tip at the same joint angles): max difference "
      f"{ev['eq23_vs_dev']:.1e} m.")
    w(f"* **It is entirely the L2·φ1 slope coupling** (Yao App. 1): pinned–pinned modes have w(L) = 0, so the tip "
      f"moves only because link 2 is rotated by link 1's tip slope α1 = φ1'(L1)·q11; |dev − L2·|α1|| / dev ≤ "
      f"{ev['slope_rel']:.1e} over the trial. Without that term the tip deflection of this model would be "
      "identically zero, the accuracy bound could never bind and the two DLCCs would coincide — contradicting "
      "Yao's 0.341 < 0.5 kg; so the term must stay (it is also printed in Yao's Jacobian).")
    w(f"* **The no-load violation is a start transient on top of a sub-R_p quasi-static deflection.** Eq. 28 starts "
      f"from rest with the full acceleration (ẍ, ÿ) = ({ev['acc0'][0]:g}, {ev['acc0'][1]:g}) m/s² (a step). The "
      f"quasi-static deflection (eq. 2-II with q̇_f = q̈_f = 0) is {1e3 * ev['qs_t0']:.2f} mm at t = 0 and "
      f"never exceeds {1e3 * ev['qs_max']:.2f} mm; the undamped first mode answers the step with the classical "
      f"dynamic amplification: peak {1e3 * ev['peak']:.2f} mm at t = {ev['t_peak']:.2f} s = half a period of the "
      f"first mode (≈ {ev['coupled_freq_hz']:.2f} Hz from the response; {ev['locked_freq_hz']:.2f} Hz with the "
      f"joints locked at q(0)), ratio {ev['amplification']:.2f} ≈ 2. Starting the modes in their quasi-static "
      f"equilibrium instead, the no-load peak is {1e3 * ev['qs_start_peak']:.2f} mm < R_p "
      f"(same pipeline from rest: {1e3 * ev['rest_start_peak']:.2f} mm).")
    w(f"* **But the load sensitivity is far above what Yao's 0.341 kg implies.** At 0.341 kg our quasi-static "
      f"deflection at t = 0 is already {1e3 * ev['qs_t0_341']:.1f} mm and the dynamic peak "
      f"{1e3 * ev['peak_341']:.1f} mm, i.e. ≈ {1e3 * (ev['qs_t0_341'] - ev['qs_t0']) / YAO['dlcc_both']:.0f} mm/kg "
      f"quasi-statically; for 0.341 kg to stay within 10 mm the deflection can grow by at most "
      f"{10 / YAO['dlcc_both']:.0f} mm/kg even from a zero no-load deflection.")
    w(f"* **EI arithmetic is right.** 1.06e11 N/m² × 9.9e-12 m⁴ = {ev['ei']:.4f} N m². With ρ = 0.405 kg/m and "
      "E = 106 GPa (a copper alloy, ≈ 8500 kg/m³, assumed) the cross-section is A ≈ 4.8e-5 m² and "
      "I = 9.9e-12 m⁴ means a ≈ 30 mm × 1.6 mm strip bent about its weak axis — the classic thin "
      "flexible-arm test strip, so the printed I is physically self-consistent. I = 9.9e-10 would need a "
      "3 mm × 16 mm bar bent about its strong axis (possible, but then the arm is hardly flexible, see the "
      "EI rows). ρ = 4.05 kg/m makes the no-load arm exceed the 0.63 N m motors (DLCC 0 even under the "
      "actuator constraint alone), so the printed 4.05 × 10⁻¹ kg/m is right.")
    w("* **Mode normalisation cannot matter**: the tip deviation is L2·φ1'(L1)·q11 and the Lagrangian is invariant "
      "under q11 → c·q11, φ1 → φ1/c, so any normalisation gives the same deviation and torques.")
    w("")
    w("### Reading of the load coefficient (Yao eq. 9, 12, 16, 17)")
    w("")
    w(f"Yao computes the DLCC in one shot from m_e = {YAO['m_e']} kg (eq. 17b, m_load = c·m_e); the MLCC paper "
      "iterates (step 11). With our point-wise coefficient (total allowable load in units of the trial load, "
      "`mlcc.py` docstring):")
    w("")
    w("| reading | actuator-only DLCC |")
    w("|---|---|")
    w(f"| iterated to the fixed point (our default) | {_kg(m['actuator']['iteration'])} kg |")
    w(f"| one shot from m_e, c = total allowable / m_e | {_kg(rd['one_shot'])} kg |")
    w(f"| one shot, c = remaining/increase taken literally (extra load), m = c·m_e | {_kg(rd['one_shot_extra'])} kg |")
    w(f"| as printed: τ_a/(max τ_e − max τ_n), max over the 64 points per joint | c = {rd['literal_c']:.1f} "
      f"(denominators {rd['literal_den'][0]:+.2e}, {rd['literal_den'][1]:+.2e} N m): negative, meaningless |")
    w("")
    w(f"Under both constraints every reading gives 0 kg here (the printed C_p is {rd['literal_cp']:.2f} < 0, "
      "because the no-load arm is already outside R_p).")
    w("")
    w("### Sensitivity (one change at a time; load-coefficient iteration unless noted)")
    w("")
    w("| variant | change | actuator only [kg] | both [kg] | binding (both) | no-load peak deviation | "
      "joint-1 binding time |")
    w("|---|---|---|---|---|---|---|")
    for v in yao["variants"]:
        tj = "—" if v["t_joint1"] is None else f"{v['t_joint1']:.2f} s"
        act = "(= as published)" if v["actuator"] is None else _kg(v["actuator"])
        w(f"| {v['label']} | {v['what']} | {act} | {_kg(v['both'])} | {v['binding']} | "
          f"{_mm(v['no_load_dev'])} mm at {v['no_load_t']:.2f} s | {tj} |")
    w(f"| *Yao 1993* | | *{YAO['dlcc_actuator']}* | *{YAO['dlcc_both']}* | *accuracy* | *< 10 mm* | *≈ 1.2 s* |")
    w("")
    w("EI sweep (plot above): " + "; ".join(
        f"EI × {f:g}: {_kg(a)} / {_kg(b)} kg ({bd})" for f, a, b, bd, _ in yao["ei_sweep"]) + " (actuator only / both).")
    w("")
    w("### Explanation")
    w("")
    base = next(v for v in yao["variants"] if v["key"] == "baseline")
    ld = next(v for v in yao["variants"] if v["key"] == "linkdefl")
    w(f"*Both constraints, 0 kg vs 0.341 kg.* Established: the no-load arm violates R_p only through the start "
      f"transient of eq. 28's abrupt start (quasi-static {1e3 * ev['qs_t0']:.2f} mm, peak "
      f"{1e3 * base['no_load_dev']:.2f} mm, ratio ≈ 2); removing the transient (quasi-static start, or ramping the "
      "acceleration in) makes the no-load arm feasible, but the DLCC stays far below 0.341 kg because our "
      "deflection grows by tens of mm per kg. None of the documented-value readings (64 points vs dense, 1 vs "
      "2 modes, mode normalisation, ρ) closes that gap; a much stiffer link does (EI × 10 → accuracy-bound "
      "DLCC near 1 kg; EI × 100 → actuator-bound), and so, partly, does judging the links' own deflection "
      f"instead of the tip shift ({_kg(ld['both'])} kg: for L1 = L2 the tip shift L2·φ1'(L1)·q11 is π times the "
      "link-1 deflection q11). **Most likely explanation:** the quantity Yao compared with R_p was several "
      "times smaller per kg than the tip shift of an exact assumed-modes model of the Appendix 2 arm — "
      "either a different deflection measure (Yao's Jacobian is written in the link-end deflections y_i "
      "and slopes φ_i, which for simply supported modes are not the modal amplitudes) or a less flexible "
      "model (Yao "
      "neglected \"relatively insignificant terms such as second-order deformations\" symbolically (Mathematica) "
      "and solved the kinematic and deflection equations together, eq. 25–27, a model we cannot "
      "reconstruct from the text); the text does not allow deciding which. Yao's Fig. 10 (deflection inside 10 mm at 0.341 kg) is incompatible with "
      f"the printed EI, ρ and trajectory in our model by a factor of {ev['peak_341'] / YAO['r_p']:.1f} in deflection "
      f"(our peak at 0.341 kg: {1e3 * ev['peak_341']:.1f} mm). We do not change the documented values to match.")
    w("")
    w(f"*Actuator only, {_kg(m['actuator']['iteration'])} vs 0.5 kg.* Established: rigid links give "
      f"{_kg(next((v['actuator'] for v in yao['variants'] if v['key'] == 'rigid'), None))} kg (binding at the end, "
      "highest speed); the flexible vibration adds torque and moves the binding point to the vibration peak "
      f"(joint 1 at {m['actuator']['t_joint'][0]:.2f} s; Yao: joint 1 at ≈ 1.2 s, joint 2 never at its bound — "
      "as ours). The figure is sensitive to what Appendix 2 leaves out: Yao's model has joint masses M_i and "
      "actuator inertias J_i \"to account for actuator and gearing inertia\", not listed in App. 2 (elbow mass "
      "0.25 / 0.5 kg, hub inertia: see table), to the start transient (quasi-static start: "
      f"{_kg(next((v['actuator'] for v in yao['variants'] if v['key'] == 'qs'), None))} kg), and above all to the "
      "coefficient reading: the torque at the binding point is far from linear in the load (the load lowers the "
      "vibration frequency and moves the binding point), so Yao's one-shot extrapolation from m_e = 0.1 kg "
      f"(eq. 17b) gives {_kg(rd['one_shot'])} kg with our coefficient and {_kg(rd['one_shot_extra'])} kg with the "
      "literal remaining/increase ratio, against the converged fixed point. **Most likely explanation:** "
      "Yao's one-shot linear extrapolation (it alone brings us within "
      f"{_pct(rel_diff(rd['one_shot_extra'], YAO['dlcc_actuator']))} of 0.5 kg), plus unlisted joint masses or "
      "inertias of Yao's model for the rest; the text does not allow a firmer attribution.")
    w("")

    # ---------------------------------------------------------------- MLCC
    w("## 2. MLCC paper — Tables 1 and 2")
    w("")
    w("**Trajectory and R_p (the paper publishes neither).** Chosen: a joint-space rest-to-rest quintic "
      f"q = ({MLCC_Q0[0]:g}, {MLCC_Q0[1]:g}) → ({MLCC_QF[0]:g}, {MLCC_QF[1]:g}) rad in {MLCC_T:g} s, then "
      f"{MLCC_HOLD:g} s of hold (3 s trial, the project's documented default, `smc.py`), R_p = 10 mm. Reasons: "
      "step 1 asks for \"the actuator path within which the arms are in fully extended configurations\" — the "
      "motion starts with the arm fully extended (q2 = 0); the introduction frames the task as a "
      "\"point-to-point task\"; Fig. 4's caption (open loop: the elastic variables \"do not converge to zero\") "
      "and Fig. 6's (closed loop: \"convergence of flexible link vibrations\") need a rest-to-rest motion with "
      "a hold; R_p = 10 mm is the bound of Yao 1993, on which the paper builds. Yao's eq. 28 with L = 1 m "
      "(starts at q2 = 90°, not extended, ends moving) is reported as the alternative. Controller: SMC of "
      "`smc.py` with its defaults (λ = 10, K = 25 as in the paper's Table 1; Φ = 0.1, λ' = 0, observer "
      "k12 = 1e3), nominal model = the same arm with 1 mode/link, plant 2 modes/link, the controller's "
      "payload estimate following the trial payload; no gravity; closed-loop search 0–10 kg, "
      f"{budget.coarse_points} coarse points, tolerance {budget.tolerance} kg.")
    w("")
    w("| arm | quantity | paper | ours | rel. | binding (ours) | assumptions |")
    w("|---|---|---|---|---|---|---|")
    for arm, s in mlcc["main"].items():
        p = MLCC_PAPER[arm]
        ratio = (s["closed"] / s["open"]) if s["closed"] and s["open"] else None
        pr = p["closed"] / p["open"]
        tab = p["table"]
        w(f"| {tab} | open-loop MLCC | {p['open']} kg | {_kg(s['open'])} kg | {_pct(rel_diff(s['open'], p['open']))} | "
          f"{s['open_binding']} | quintic 2 s + 1 s hold, R_p = 10 mm |")
        closed_val = s["closed"] if s["closed"] is not None else (0.0 if s["status"] == "below_range" else None)
        w(f"| {tab} | closed-loop MLCC | {p['closed']} kg | {_closed_text(s)} kg | {_pct(rel_diff(closed_val, p['closed']))} | "
          f"{s['closed_binding'] or ('accuracy (no-load trial fails)' if s['status'] == 'below_range' else '—')} | "
          "SMC defaults, 1-mode nominal model |")
        w(f"| {tab} | closed / open | {pr:.2f} | {'—' if ratio is None else f'{ratio:.2f}'} | "
          f"{_pct(rel_diff(ratio, pr))} | | |")
    w("")
    plot_links = []
    for arm, s in mlcc["main"].items():
        links = ", ".join(f"[{k.replace('_', ' ')}]({_rel(v, doc_path)})" for k, v in sorted(s["plots"].items()))
        plot_links.append(f"{MLCC_PAPER[arm]['table']}: {links}")
    w("Plots (in the style of the paper's Figs. 4–9, from `report.write_report`): " + "; ".join(plot_links) + ".")
    w("")
    w("Alternative trajectory and the paper's λ' > 0:")
    w("")
    w("| arm | case | open loop [kg] (binding) | closed loop [kg] (binding) |")
    w("|---|---|---|---|")
    for arm in MLCC_PAPER:
        a, lp = mlcc["alt"][arm], mlcc["lambda_p"][arm]
        w(f"| {MLCC_PAPER[arm]['table']} | Yao eq. 28, L = 1 m, 3 s, R_p = 10 mm (search 0–100 kg) | "
          f"{_kg(a['open'])} ({a['open_binding']}) | {_closed_text(a)} ({a['closed_binding']}) |")
        w(f"| {MLCC_PAPER[arm]['table']} | main case, λ' = +0.05 | — | {_closed_text(lp)} ({lp['closed_binding']}) |")
    w("")
    w("### Checks of the paper's qualitative claims")
    w("")
    claims = []
    for arm, s in mlcc["main"].items():
        tab = MLCC_PAPER[arm]["table"]
        cl = s["closed"] if s["closed"] is not None else 0.0
        op = s["open"] or 0.0
        tol = budget.tolerance
        verdict = ("yes" if cl > op + tol else "no" if cl < op - tol
                   else f"equal within the search tolerance ({tol:g} kg)")
        claims.append(f"* {tab}: closed loop beats open loop? **{verdict}** ({_kg(cl)} vs {_kg(op)} kg). No-load "
                      f"deviation open / closed loop: {_mm(s['no_load_open_dev'])} / {_mm(s['no_load_closed_dev'])} mm. "
                      f"Open loop limited by **{s['open_binding']}** (paper: accuracy), closed loop by "
                      f"**{s['closed_binding'] or 'accuracy at no load'}** (paper: actuator).")
    for c in claims:
        w(c)
    s1, s2 = mlcc["main"]["mlcc_table1"], mlcc["main"]["mlcc_table2"]
    g1 = (s1["closed"] or 0.0) / s1["open"] if s1["open"] else None
    g2 = (s2["closed"] or 0.0) / s2["open"] if s2["open"] else None
    med = {}
    for arm in MLCC_PAPER:
        rs = [s["closed"] / s["open"] for (a, _r, _t), s in mlcc["grid"].items()
              if a == arm and s["open"] and s["closed"] and s["status"] == "found"]
        med[arm] = float(np.median(rs)) if rs else None
    m1, m2 = med["mlcc_table1"], med["mlcc_table2"]
    more = ("—" if m1 is None or m2 is None else "yes" if m2 > m1 + 0.02 else "no" if m2 < m1 - 0.02
            else "no clear difference")
    w(f"* Does the softer Table 2 arm gain more from closed loop (paper: 1.41 vs 1.24)? **{more}**: main case "
      f"{'—' if g1 is None else f'{g1:.2f}'} (Table 1) vs {'— (open-loop MLCC 0)' if not g2 else f'{g2:.2f}'} "
      f"(Table 2); median closed/open over the grid cells where both are found: "
      f"{'—' if m1 is None else f'{m1:.2f}'} (Table 1) vs {'—' if m2 is None else f'{m2:.2f}'} (Table 2).")
    w("")
    w("### Sensitivity: MLCC over R_p × motion time T (quintic, T s + 1 s hold)")
    w("")
    w("Cells: open loop / closed loop [kg] with the binding constraint (act = actuator, acc = accuracy) and "
      "closed/open in parentheses; '0*' = the no-load closed-loop trial already fails R_p; closed-loop search "
      f"0–{GRID_PAYLOAD_MAX:g} kg (the 10 mm / {MLCC_T:g} s cell is the main case, searched 0–10 kg).")
    w("")
    for arm in MLCC_PAPER:
        w(f"**{MLCC_PAPER[arm]['table']}** (paper: {MLCC_PAPER[arm]['open']} / {MLCC_PAPER[arm]['closed']} kg, "
          "trajectory and R_p unpublished)")
        w("")
        w("| R_p \\ T | " + " | ".join(f"{T:g} s" for T in budget.t_grid) + " |")
        w("|---|" + "---|" * len(budget.t_grid))
        for r_p in budget.rp_grid:
            cells = []
            for T in budget.t_grid:
                s = mlcc["grid"][arm, r_p, T]
                o = f"{_kg(s['open'], 2)} {BIND[s['open_binding']]}"
                if s["closed"] is None:
                    c = "0*" if s["status"] == "below_range" else "none"
                elif s["status"] == "above_range":
                    c = f"≥ {_kg(s['closed'], 2)}"
                else:
                    c = f"{_kg(s['closed'], 2)} {BIND[s['closed_binding']]}"
                ratio = f" ({s['closed'] / s['open']:.2f})" if s["closed"] and s["open"] else ""
                cells.append(f"{o} / {c}{ratio}")
            w(f"| {r_p * 1e3:g} mm | " + " | ".join(cells) + " |")
        w("")
    # who wins over the grid
    wins = {arm: [] for arm in MLCC_PAPER}
    for (arm, r_p, T), s in mlcc["grid"].items():
        if s["open"] and s["closed"] and s["status"] == "found":
            wins[arm].append(s["closed"] / s["open"])
    for arm, rs in wins.items():
        if rs:
            w(f"* {MLCC_PAPER[arm]['table']}: closed/open over the cells where both are > 0: "
              f"{min(rs):.2f} – {max(rs):.2f} (median {float(np.median(rs)):.2f}, {len(rs)} cells).")
        else:
            w(f"* {MLCC_PAPER[arm]['table']}: no cell with both MLCCs > 0.")
    n_div = sum(s["diverged"] for s in mlcc["grid"].values())
    if n_div:
        w(f"* {n_div} closed-loop trial(s) of the grid diverged (NaN torque) and were counted as accuracy failures.")
    w("")
    w("### Explanation")
    w("")
    by_bind = {"accuracy": [], "actuator": []}
    for (arm, r_p, T), g in mlcc["grid"].items():
        if g["open"] and g["closed"] and g["status"] == "found" and g["open_binding"] in by_bind:
            by_bind[g["open_binding"]].append((g["closed"] / g["open"], arm, r_p, T))
    def rng(v):
        return "—" if not v else f"{min(x[0] for x in v):.2f}–{max(x[0] for x in v):.2f} ({len(v)} cells)"
    e1 = s1.get("edge")
    w("*Where ours differs from the paper by more than 10 %.* The closed loop tracks the joint (chord) angles; "
      "with pinned–pinned modes the tip deviation is the slope coupling L2·α1, which the joint-angle sliding "
      "surface (λ' = 0) does not act on — so the closed loop hardly changes the tip deviation (no-load: "
      f"{_mm(s1['no_load_open_dev'])} mm open vs {_mm(s1['no_load_closed_dev'])} mm closed on Table 1, "
      f"{_mm(s2['no_load_open_dev'])} vs {_mm(s2['no_load_closed_dev'])} mm on Table 2). It therefore cannot "
      "raise an accuracy-limited MLCC: over the grid cells where the open loop is accuracy-limited, closed/open "
      f"= {rng(by_bind['accuracy'])}. Its gain comes from the actuator side: the open-loop inverse dynamics must "
      "stay inside the envelope at every point, whereas a clamped, saturating closed loop passes as long as the "
      "tip stays within R_p; where the open loop is actuator-limited, closed/open = "
      f"{rng(by_bind['actuator'])}, larger with a looser R_p and on the slower (3–4 s) motions (Table 1 grid).")
    if e1:
        w(f"On the main Table 1 case (2 s) that gain is almost nil because the loop falls off a cliff once it "
          f"saturates: {_kg(e1['m_pass'])} kg passes with {1e3 * e1['dev_pass']:.2f} mm "
          f"({e1['sat_pass']:.3f} s saturated), {_kg(e1['m_fail'])} kg fails with {1e3 * e1['dev_fail']:.1f} mm "
          f"({e1['sat_fail']:.3f} s saturated) — hence the same closed-loop MLCC for every R_p from 10 to 40 mm.")
    w("")
    w("The paper's pattern — open loop accuracy-limited, closed loop actuator-limited and 24–41 % higher — "
      "needs a closed loop that *reduces* the elastic tip error (its λ' > 0 couples q_f into the surface); "
      "in our model λ' = +0.05 changes little (table above) and larger tip couplings are unstable (`smc.py`: "
      "non-minimum-phase tip output). Ratios like the paper's do occur in our grid, but for the other reason "
      "(an actuator-limited open loop on a slow motion with a loose bound). The absolute values depend "
      "strongly on the unpublished motion and R_p: the Table 2 arm goes from 0 kg at 10 mm / 2 s to several kg "
      "on slower motions or looser bounds; Yao's eq. 28 on these arms is so gentle that the MLCCs are tens of "
      f"kg ({_kg(mlcc['alt']['mlcc_table1']['open'], 1)} kg open loop on Table 1), an order of magnitude above "
      "the paper's, so the paper's motion was far more demanding than eq. 28. **Most likely explanation:** the "
      "paper's trajectory and R_p, and a controller that damps the elastic tip motion, none of which is "
      "published; we do not tune either toward the paper's figures.")
    w("")
    w("*Set-up pitfall found while reproducing*: `SearchConfig(arm=...)` sets the plant only; the controller's "
      "nominal model comes from `controller['arm']`, whose default is `mlcc_table1`. A Table 2 search without "
      "`controller={'arm': 'mlcc_table2'}` runs the Table 2 plant under a Table 1 (10× stiffer) nominal model "
      "and diverges at every payload. All searches here set both.")
    w("")

    # ---------------------------------------------------------------- observer
    w("## 3. Observer and unmodelled modes (MLCC Figs. 6–7)")
    w("")
    cases = "; ".join(f"{MLCC_PAPER[a]['table']}: R_p = {1e3 * r:g} mm" for a, r in obs["case"].items())
    w("RMS over the whole closed-loop trial (quintic 2 s + 1 s hold) of q̇_f − estimate for the modes the "
      "observer models (first mode of each link; the plant has two), at no load and at the closed-loop MLCC. "
      "Relative = RMS error / RMS of the true rate. Case (the main case, or where it has no closed-loop MLCC the "
      f"smallest grid R_p that has one): {cases}.")
    w("")
    w("| arm | observer gains | payload [kg] | RMS error link 1 [mm/s] (rel.) | link 2 [mm/s] (rel.) | "
      "max abs q_f, modelled / unmodelled mode [mm] | max tip deviation [mm] |")
    w("|---|---|---|---|---|---|---|")
    for r in obs["rates"]:
        tab = MLCC_PAPER[r["arm"]]["table"]
        if "error" in r:
            w(f"| {tab} | {r['gains']} | {r['payload']:.3f} | diverged: {r['error'][:60]} | | | |")
            continue
        cells = [f"{1e3 * e:.2f} ({e / t:.2f})" if t > 0 else f"{1e3 * e:.2f}" for e, t in zip(r["rms"], r["rms_true"])]
        w(f"| {tab} | {r['gains']} | {r['payload']:.3f} | {cells[0]} | {cells[1] if len(cells) > 1 else '—'} | "
          f"{1e3 * r['max_modelled']:.2f} / {1e3 * r['max_unmodelled']:.3f} | {_mm(r['max_dev'])} |")
    w("")
    w("MLCC with the unmodelled second mode in the plant or not (same cases; controller and observer: "
      "1 mode/link in both; the 1-mode plant is a copy of the arm file with `n_modes: 1`, written to "
      "`out/reproduce/arms/` and passed to `SearchConfig` by path):")
    w("")
    w("| arm | plant | open loop [kg] (binding) | closed loop [kg] (binding) |")
    w("|---|---|---|---|")
    for (arm, label), s in obs["plant_modes"].items():
        w(f"| {MLCC_PAPER[arm]['table']} | {label} | {_kg(s['open'])} ({s['open_binding']}) | "
          f"{_closed_text(s)} ({s['closed_binding']}) |")
    w("")
    def rel_range(gains):
        vals = [e / t for r in obs["rates"] if r.get("gains") == gains and "rms" in r
                for e, t in zip(r["rms"], r["rms_true"]) if t > 0]
        return (min(vals), max(vals)) if vals else None
    d_rng, p_rng = rel_range("default (k12 = 1e3)"), rel_range("paper (k12 = 1e5)")
    if d_rng and p_rng:
        w(f"The paper (Fig. 6) shows a good estimate of the modal rates with and without load. Ours: with the "
          f"default gains the RMS error is {d_rng[0]:.2f}–{d_rng[1]:.2f} of the RMS rate; with the paper's gains "
          f"(k12 = 1e5: equivalent-injection rate k22/k12 = 1 s⁻¹, `smc.py`) {p_rng[0]:.2f}–{p_rng[1]:.2f}, i.e. "
          "the estimate is poor where the rates are small (stiff Table 1 arm) — the loop stays stable because "
          "the SMC's λ' = 0 surface uses the estimate only through the model terms N̂(q̇_f).")
        w("")
    for arm in MLCC_PAPER:
        two, one = obs["plant_modes"][arm, "2 modes/link (paper)"], obs["plant_modes"][arm, "1 mode/link"]
        if two["closed"] is not None and one["closed"] is not None and one["open"]:
            w(f"* {MLCC_PAPER[arm]['table']}: the unmodelled second mode changes the closed-loop MLCC from "
              f"{_kg(one['closed'])} (1-mode plant) to {_kg(two['closed'])} kg "
              f"({_pct(rel_diff(two['closed'], one['closed']))}), the open-loop one from {_kg(one['open'])} to "
              f"{_kg(two['open'])} kg."
              + (f" With the 1-mode plant the closed loop is *below* the open loop ({_kg(one['closed'])} < "
                 f"{_kg(one['open'])} kg): closed ≥ open is not a law of this model." if
                 one["closed"] < one["open"] - 1e-9 else ""))
    w("")

    # ---------------------------------------------------------------- ROS
    w("## 4. The same search through the ROS graph")
    w("")
    if ros is None:
        w("Skipped (`--no-ros`).")
    elif "error" in ros:
        w(f"**Failed**: {ros['error']}.")
    else:
        g, lo = ros["graph"], ros["local"]
        w(f"Plant, controller and search as three processes (`flexarm-plant`, `flexarm-controller`, "
          f"`flexarm-search`, lockstep over DDS, ROS_DOMAIN_ID {ROS_DOMAIN_ID}, localhost only) with one "
          f"parameters file (`out/reproduce/ros_graph/params.yaml`: Table 1, main case, tolerance "
          f"{budget.ros_tolerance} kg, no bags), then the in-process search (`flexarm-mlcc` path: "
          "`cli.config_from_sections` of the same file → `run_search`).")
        w("")
        w("| | open-loop MLCC [kg] | closed-loop MLCC [kg] | binding (closed) | trials | wall time |")
        w("|---|---|---|---|---|---|")
        w(f"| ROS graph | {_kg(g['open'], 4)} | {_closed_text(g)} | {g['closed_binding']} | {g['n_trials']} | "
          f"{ros['graph_seconds']:.0f} s |")
        w(f"| in-process | {_kg(lo['open'], 4)} | {_closed_text(lo)} | {lo['closed_binding']} | {lo['n_trials']} | "
          f"{ros['in_process_seconds']:.0f} s |")
        w("")
        same = (g["closed"] == lo["closed"] and ros["same_payloads"] and ros["same_verdicts"])
        w(f"Same configuration digest: {ros['same_digest']}; same trial payloads: {ros['same_payloads']}; same "
          f"verdicts: {ros['same_verdicts']}; largest difference of a trial's max deviation: "
          f"{ros['max_dev_diff']:.1e} m. **{'Same MLCC, same trials' if same else 'DIFFERENT results'}.**")
        n_same = ros["n_trials"][0] - len(ros["differing"])
        w("")
        w(f"{n_same} of {ros['n_trials'][0]} trials have bit-identical max deviation and torque ratio in both paths.")
        for m_, idx, gd, ld, gr, lr in ros["differing"]:
            w(f"* Trial {idx + 1} of the graph search ({m_:.4f} kg) differs: max deviation {1e3 * gd:.3f} mm "
              f"(graph) vs {1e3 * ld:.3f} mm (in-process), max torque ratio {gr:.4f} vs {lr:.4f}"
              + (" — the first trial after the nodes start: a start-up effect of the graph (the nodes have "
                 "already run one default trial before the search's first reset), not of the search; "
                 "reported to the owners of the nodes." if idx == 0 else "."))
    w("")
    doc_path.parent.mkdir(parents=True, exist_ok=True)
    doc_path.write_text("\n".join(L) + "\n")


# ============================================================== main
def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m flexarm_payload.reproduce",
                                     description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="coarse version (smoke run)")
    parser.add_argument("--no-ros", action="store_true", help="skip case 4 (the ROS graph)")
    parser.add_argument("--out", default=None,
                        help="document path (default docs/reproduction.md; plots next to it in "
                             "<stem>/; scratch in out/reproduce)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    budget = Budget.make(args.quick)
    doc_path = Path(args.out) if args.out else REPO / "docs" / "reproduction.md"
    plots = doc_path.parent / doc_path.stem
    scratch = REPO / "out" / ("reproduce_quick" if args.quick else "reproduce")
    for d in (plots, scratch):
        if d.exists():
            shutil.rmtree(d)
        d.mkdir(parents=True)
    yao = run_yao(budget, plots)
    mlcc = run_mlcc(budget, scratch, plots)
    obs = run_observer(budget, mlcc, scratch)
    ros = None if args.no_ros else run_ros(budget, scratch)
    ff = [run_feedforward(budget, scratch)]
    if not args.quick:  # the same motion planned on the flexible arm itself (Table V's search)
        ff.append(run_feedforward(budget, scratch, planner=OPT["plant"], plants=((OPT["plant"], 1),),
                                  plan_kw=dict(m_min=5.0, step=0.5)))
    robotica = doc_path.with_name(f"{doc_path.stem}_robotica2009.md")
    _log("Robotica 2009: optimal control (Tables II-V, minimum vibration) ...")
    from .optimal import reproduce_robotica2009
    robotica.write_text(reproduce_robotica2009(plots / "robotica2009", flexible=not args.quick,
                                               table4=not args.quick, progress=_log,
                                               link_prefix=f"{plots.name}/robotica2009") + "\n")
    seconds = time.perf_counter() - t0
    write_document(doc_path, budget, yao, mlcc, obs, ros, seconds)
    with doc_path.open("a") as doc:
        for number, res in zip(("5", "5b"), ff):
            doc.write("\n".join(feedforward_section(res, number)) + "\n")
        doc.write(f"\n## Robotica 2009\n\nOptimal maximum-payload trajectories: [{robotica.name}]({robotica.name}) "
                  "(Tables II–V and minimum vibration; `--quick` skips the flexible Table V searches and "
                  "Table IV).\n")
    _log(f"wrote {doc_path} and {len(list(plots.glob('*.png')))} plots in {plots} ({seconds / 60:.1f} min)")
    return 0 if (ros is None or "error" not in ros) else 1


if __name__ == "__main__":
    raise SystemExit(main())
