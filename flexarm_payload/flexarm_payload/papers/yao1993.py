"""Yao 1993: the dynamic load-carrying capacity (DLCC) of the Appendix 2 arm, reproduced.

Section 1 of ``docs/reproduction.md``: the DLCC under the actuator constraint alone and under
both (Yao eq. 9-17; open loop, eq. 2-II), by the load-coefficient iteration and by bisection;
the evidence for the difference (eq. 23 deviation, quasi-static deflection, slope coupling);
the readings of the load coefficient; a sensitivity table over the suspected parameters.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path
from typing import Optional

import numpy as np

from flexarm_sim.prescribed import prescribed_motion
from flexarm_control.trajectories import Yao1993Trajectory, quintic_time_scaling, yao1993_trajectory
from flexarm_sim import ArmParams, FlexibleArm, torque_envelope

from flexarm_payload.openloop import open_loop_mlcc, open_loop_mlcc_bisection, open_loop_response
from flexarm_payload.sweep import search_max_payload
from flexarm_payload.verdict import TrialVerdict, evaluate_trial

from .common import Budget, kg, log, mm, pct, rel_diff, rel_path, table
from .plots import figure

#: Yao's case (Appendix 2 arm, eq. 28) and his published DLCCs (kg)
YAO = dict(arm="yao1993", L=1.05, a=0.1, b=0.01, T=3.0, r_p=0.01, m_e=0.1, n_points=64,
           dlcc_actuator=0.5, dlcc_both=0.341)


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
        s = quintic_time_scaling(tau)[0]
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
    """``params`` with the same changes applied to every link."""
    return dataclasses.replace(params, links=tuple(dataclasses.replace(lk, **changes)
                                                   for lk in params.links))


def _joints(params: ArmParams, index: Optional[int] = None, **changes) -> ArmParams:
    """``params`` with changes to joint ``index`` (every joint when None)."""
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
    """Indices of ``n_points`` evenly spread samples of a trial of ``n_steps`` steps."""
    return np.unique(np.rint(np.linspace(0, n_steps, n_points)).astype(int))


def start_state_trial(params: ArmParams, traj, payload: float, r_p: float, constraints,
                      start: str = "rest", n_points: int = 64, dt: float = 1e-3) -> TrialVerdict:
    """Open-loop (prescribed-motion) trial with the modes starting at rest or quasi-static.

    ``start='rest'`` is :func:`~flexarm_payload.openloop.open_loop_trial`'s case (cross-check);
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
                          params.motor_limits(), r_p,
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
                          params.motor_limits(), r_p, mode="open_loop",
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


def run(budget: Budget, plots: Path) -> dict:
    """Every figure of the Yao 1993 study (DLCCs, evidence, coefficient readings, sensitivity,
    plots into ``plots``)."""
    p0 = ArmParams.from_yaml(YAO["arm"])
    traj = yao1993_trajectory(L=YAO["L"], a=YAO["a"], b=YAO["b"], duration=YAO["T"])
    r_p, m_e, npts = YAO["r_p"], YAO["m_e"], YAO["n_points"]
    out: dict = {"main": {}, "variants": [], "evidence": {}, "reading": {},
                 "arm": dict(length=p0.links[0].length, density=p0.links[0].linear_density,
                             stall=p0.joints[0].stall_torque, no_load=p0.joints[0].no_load_speed)}
    log("Yao 1993: actuator only / both constraints, iteration and bisection")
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
    lo, hi = torque_envelope(resp0.qd[rows, :2], p0.motor_limits())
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
    log("Yao 1993: sensitivity variants")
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
    log("Yao 1993: quasi-static start (sweep + bisection)")
    a_qs, _, _ = start_state_dlcc(p0, traj, r_p, ("actuator",), "quasi_static", tol=budget.bisect_tol * 10)
    b_qs, bind_qs, _ = start_state_dlcc(p0, traj, r_p, ("actuator", "accuracy"), "quasi_static",
                                         tol=budget.bisect_tol * 10)
    log("Yao 1993: link deflection instead of the tip shift (sweep + bisection)")
    res_ld = search_max_payload(lambda m: link_deflection_trial(p0, traj, m, r_p, npts), 0.0, 3.0,
                                coarse_points=7, tol=budget.bisect_tol * 10)
    fails = sorted((m_, v) for m_, v in res_ld.trials if not v.passed)
    ld0 = link_deflection_trial(p0, traj, 0.0, r_p, npts)
    out["variants"].append(dict(key="linkdefl", label="deflection = link deflection",
                                what="R_p applied to max over links and x of abs w_i(x) (the links' own deflection, "
                                     "here the modal amplitude) instead of the tip shift (bisection)",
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
    out["plots"] = _plots(p0, traj, out, plots)
    return out


def _plots(p0, traj, res, plots: Path) -> dict:
    """The deviation (cf. Yao Fig. 10), torque (cf. Fig. 6) and EI-sweep plots; {name: path}."""
    plots.mkdir(parents=True, exist_ok=True)
    files = {}
    arm0 = FlexibleArm(p0)
    m_act = res["main"]["actuator"]["iteration"]
    fig = figure((9, 4.6))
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
    lo, hi = torque_envelope(r.qd[:, :2], p0.motor_limits())
    fig = figure((9, 4.4))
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

    fig = figure((6.5, 4.2))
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


# ------------------------------------------------------------------ the document
def _variant(yao: dict, key: str) -> Optional[dict]:
    return next((v for v in yao["variants"] if v["key"] == key), None)


def _main_table(yao: dict, doc_path: Path) -> list:
    m, ev, arm = yao["main"], yao["evidence"], yao["arm"]
    L = ["## 1. Yao 1993 — DLCC of the Appendix 2 arm", "",
         f"Arm `flexarm_sim/config/yao1993.yaml` (L = {arm['length']:g} m, ρ = {arm['density']:g} kg/m, "
         f"EI = 1.06e11 × 9.9e-12 = {ev['ei']:.4f} N m², one pinned–pinned mode per link, stall torque "
         f"{arm['stall']:g} N m, no-load speed {arm['no_load']:g} rad/s, no gravity, no joint masses); trajectory "
         f"eq. 28 (x = L − {YAO['a']:g} t², y = L + {YAO['b']:g} t², 0–{YAO['T']:g} s, q(0) = (0, 90°), modes at "
         f"rest at t = 0); R_p = {1e3 * YAO['r_p']:g} mm; m_e = {YAO['m_e']:g} kg; constraints checked at "
         f"{YAO['n_points']} points; open loop (prescribed joint motion, `open_loop_mlcc` / "
         "`open_loop_mlcc_bisection`).", ""]
    rows = []
    for key, label, paper in (("actuator", "actuator constraint only", YAO["dlcc_actuator"]),
                              ("both", f"actuator + accuracy (R_p = {1e3 * YAO['r_p']:g} mm)", YAO["dlcc_both"])):
        r = m[key]
        bind = r["binding"]
        if key == "actuator":
            bind += f" (joint 1 at t = {r['t_joint'][0]:.2f} s; paper: joint 1 at ≈ 1.2 s)"
        elif r["no_load_dev"] > YAO["r_p"]:
            bind += f" (no-load arm already {1e3 * r['no_load_dev']:.2f} mm > R_p at t = {r['no_load_t']:.2f} s)"
        rows.append((label, f"{paper} kg", f"{kg(r['iteration'])} kg", f"{kg(r['bisection'], 4)} kg",
                     pct(rel_diff(r['iteration'], paper)), bind, "App. 2 values as printed; point mass load"))
    L += table(("case", "paper", "ours: iteration", "ours: bisection", "rel.", "binding (ours)", "assumptions"),
               rows)
    L += ["", f"Plots: [deviation vs time]({rel_path(yao['plots']['yao_deviation'], doc_path)}) (cf. Yao Fig. 10), "
          f"[torques vs envelope at the actuator-only DLCC]({rel_path(yao['plots']['yao_torques'], doc_path)}) "
          f"(cf. Fig. 6), [DLCC vs EI]({rel_path(yao['plots']['yao_ei'], doc_path)}).", ""]
    return L


def _evidence(yao: dict) -> list:
    ev, rho = yao["evidence"], _variant(yao, "rho")
    below = "<" if ev["qs_start_peak"] < YAO["r_p"] else ">"
    L = ["### Evidence: what the deviation is", "",
         "* **It is eq. 23.** In open loop the joints follow the rigid inverse kinematics exactly, so the deviation "
         "from the desired path equals |B_f − B_r| (flexible vs rigid tip at the same joint angles): max difference "
         f"{ev['eq23_vs_dev']:.1e} m.",
         "* **It is entirely the L2·φ1 slope coupling** (Yao App. 1): pinned–pinned modes have w(L) = 0, so the tip "
         "moves only because link 2 is rotated by link 1's tip slope α1 = φ1'(L1)·q11; |dev − L2·|α1|| / dev ≤ "
         f"{ev['slope_rel']:.1e} over the trial. Without that term the tip deflection of this model would be "
         "identically zero, the accuracy bound could never bind and the two DLCCs would coincide — contradicting "
         "Yao's 0.341 < 0.5 kg; so the term must stay (it is also printed in Yao's Jacobian).",
         "* **The no-load violation is a start transient on top of a sub-R_p quasi-static deflection.** Eq. 28 starts "
         f"from rest with the full acceleration (ẍ, ÿ) = ({ev['acc0'][0]:g}, {ev['acc0'][1]:g}) m/s² (a step). The "
         f"quasi-static deflection (eq. 2-II with q̇_f = q̈_f = 0) is {1e3 * ev['qs_t0']:.2f} mm at t = 0 and "
         f"never exceeds {1e3 * ev['qs_max']:.2f} mm; the undamped first mode answers the step with the classical "
         f"dynamic amplification: peak {1e3 * ev['peak']:.2f} mm at t = {ev['t_peak']:.2f} s = half a period of the "
         f"first mode (≈ {ev['coupled_freq_hz']:.2f} Hz from the response; {ev['locked_freq_hz']:.2f} Hz with the "
         f"joints locked at q(0)), ratio {ev['amplification']:.2f} ≈ 2. Starting the modes in their quasi-static "
         f"equilibrium instead, the no-load peak is {1e3 * ev['qs_start_peak']:.2f} mm {below} R_p "
         f"(same pipeline from rest: {1e3 * ev['rest_start_peak']:.2f} mm).",
         "* **But the load sensitivity is far above what Yao's 0.341 kg implies.** At 0.341 kg our quasi-static "
         f"deflection at t = 0 is already {1e3 * ev['qs_t0_341']:.1f} mm and the dynamic peak "
         f"{1e3 * ev['peak_341']:.1f} mm, i.e. ≈ {1e3 * (ev['qs_t0_341'] - ev['qs_t0']) / YAO['dlcc_both']:.0f} mm/kg "
         f"quasi-statically; for 0.341 kg to stay within {1e3 * YAO['r_p']:g} mm the deflection can grow by at most "
         f"{1e3 * YAO['r_p'] / YAO['dlcc_both']:.0f} mm/kg even from a zero no-load deflection.",
         f"* **EI arithmetic is right.** 1.06e11 N/m² × 9.9e-12 m⁴ = {ev['ei']:.4f} N m². With ρ = 0.405 kg/m and "
         "E = 106 GPa (a copper alloy, ≈ 8500 kg/m³, assumed) the cross-section is A ≈ 4.8e-5 m² and "
         "I = 9.9e-12 m⁴ means a ≈ 30 mm × 1.6 mm strip bent about its weak axis — the classic thin "
         "flexible-arm test strip, so the printed I is physically self-consistent. I = 9.9e-10 would need a "
         "3 mm × 16 mm bar bent about its strong axis (possible, but then the arm is hardly flexible, see the "
         "EI rows)."
         + (f" ρ = 4.05 kg/m makes the no-load arm exceed the {yao['arm']['stall']:g} N m motors (DLCC "
            f"{kg(rho['actuator'])} kg even under the actuator constraint alone), so the printed 4.05 × 10⁻¹ kg/m "
            "is right." if rho is not None and not rho["actuator"] else ""),
         "* **Mode normalisation cannot matter**: the tip deviation is L2·φ1'(L1)·q11 and the Lagrangian is invariant "
         "under q11 → c·q11, φ1 → φ1/c, so any normalisation gives the same deviation and torques.", ""]
    return L


def _reading(yao: dict) -> list:
    m, rd = yao["main"], yao["reading"]
    L = ["### Reading of the load coefficient (Yao eq. 9, 12, 16, 17)", "",
         f"Yao computes the DLCC in one shot from m_e = {YAO['m_e']} kg (eq. 17b, m_load = c·m_e); the MLCC paper "
         "iterates (step 11). With our point-wise coefficient (total allowable load in units of the trial load, "
         "`open_loop_mlcc` docstring):", ""]
    L += table(("reading", "actuator-only DLCC"), [
        ("iterated to the fixed point (our default)", f"{kg(m['actuator']['iteration'])} kg"),
        ("one shot from m_e, c = total allowable / m_e", f"{kg(rd['one_shot'])} kg"),
        ("one shot, c = remaining/increase taken literally (extra load), m = c·m_e", f"{kg(rd['one_shot_extra'])} kg"),
        (f"as printed: τ_a/(max τ_e − max τ_n), max over the {YAO['n_points']} points per joint",
         f"c = {rd['literal_c']:.1f} (denominators {rd['literal_den'][0]:+.2e}, {rd['literal_den'][1]:+.2e} N m)"
         + (": negative, meaningless" if rd["literal_c"] < 0 else ""))])
    L.append("")
    if not m["both"]["iteration"] and rd["literal_cp"] < 0:
        L += [f"Under both constraints every reading gives 0 kg here (the printed C_p is {rd['literal_cp']:.2f} < 0, "
              "because the no-load arm is already outside R_p).", ""]
    return L


def _sensitivity(yao: dict) -> list:
    L = ["### Sensitivity (one change at a time; load-coefficient iteration unless noted)", ""]
    rows = []
    for v in yao["variants"]:
        tj = "—" if v["t_joint1"] is None else f"{v['t_joint1']:.2f} s"
        act = "(= as published)" if v["actuator"] is None else kg(v["actuator"])
        rows.append((v["label"], v["what"], act, kg(v["both"]), v["binding"],
                     f"{mm(v['no_load_dev'])} mm at {v['no_load_t']:.2f} s", tj))
    rows.append(("*Yao 1993*", "", f"*{YAO['dlcc_actuator']}*", f"*{YAO['dlcc_both']}*", "*accuracy*",
                 f"*< {1e3 * YAO['r_p']:g} mm*", "*≈ 1.2 s*"))
    L += table(("variant", "change", "actuator only [kg]", "both [kg]", "binding (both)", "no-load peak deviation",
                "joint-1 binding time"), rows)
    L += ["", "EI sweep (plot above): " + "; ".join(
        f"EI × {f:g}: {kg(a)} / {kg(b)} kg ({bd})" for f, a, b, bd, _ in yao["ei_sweep"]) + " (actuator only / both).",
        ""]
    return L


def _readings_text(yao: dict, keys) -> str:
    """'label: x kg (binding)' of the variants ``keys`` that were run."""
    parts = [f"{v['label']}: {kg(v['both'])} kg ({v['binding']})" for v in map(lambda k: _variant(yao, k), keys)
             if v is not None]
    return "; ".join(parts) if parts else "not run"


def _explanation_both(yao: dict) -> str:
    ev, base, ld, qs = yao["evidence"], _variant(yao, "baseline"), _variant(yao, "linkdefl"), _variant(yao, "qs")
    smooth = [v for v in (_variant(yao, "smooth1"), _variant(yao, "smooth2")) if v is not None]
    feasible = qs["no_load_dev"] < YAO["r_p"] and all(v["no_load_dev"] < YAO["r_p"] for v in smooth)
    per_kg = 1e3 * (ev["qs_t0_341"] - ev["qs_t0"]) / YAO["dlcc_both"]
    return (f"*Both constraints, {kg(base['both'])} kg vs {YAO['dlcc_both']} kg.* Established: the no-load arm "
            f"violates R_p only through the start transient of eq. 28's abrupt start (quasi-static "
            f"{1e3 * ev['qs_t0']:.2f} mm, peak {1e3 * base['no_load_dev']:.2f} mm, ratio "
            f"{base['no_load_dev'] / ev['qs_t0']:.2f}); removing the transient (quasi-static start, or ramping the "
            f"acceleration in) {'makes' if feasible else 'does not make'} the no-load arm feasible, and the DLCC stays "
            f"at {kg(qs['both'])} kg (quasi-static start) "
            + "".join(f"/ {kg(v['both'])} kg ({v['label']}) " for v in smooth)
            + f"against {YAO['dlcc_both']} kg because our deflection grows by ≈ {per_kg:.0f} mm per kg. The "
            f"documented-value readings give: {_readings_text(yao, ('dense', 'modes2', 'rho'))} (mode normalisation "
            f"cannot matter, above); a stiffer link: {_readings_text(yao, ('ei10', 'ei100'))}; judging the links' own "
            f"deflection instead of the tip shift gives {kg(ld['both'])} kg (for L1 = L2 the tip shift "
            "L2·φ1'(L1)·q11 is π times the link-1 deflection q11). **Most likely explanation:** the quantity Yao "
            "compared with R_p was several times smaller per kg than the tip shift of an exact assumed-modes model of "
            "the Appendix 2 arm — either a different deflection measure (Yao's Jacobian is written in the link-end "
            "deflections y_i and slopes φ_i, which for simply supported modes are not the modal amplitudes) or a less "
            "flexible model (Yao neglected \"relatively insignificant terms such as second-order deformations\" "
            "symbolically (Mathematica) and solved the kinematic and deflection equations together, eq. 25–27, a model "
            "we cannot reconstruct from the text); the text does not allow deciding which. Yao's Fig. 10 (deflection "
            f"inside {1e3 * YAO['r_p']:g} mm at 0.341 kg) is incompatible with the printed EI, ρ and trajectory in our "
            f"model by a factor of {ev['peak_341'] / YAO['r_p']:.1f} in deflection (our peak at 0.341 kg: "
            f"{1e3 * ev['peak_341']:.1f} mm). We do not change the documented values to match.")


def _explanation_actuator(yao: dict) -> str:
    m, rd = yao["main"]["actuator"], yao["reading"]
    rigid, qs = _variant(yao, "rigid"), _variant(yao, "qs")
    ratio2 = m["ratio_joint"][1] if m["ratio_joint"] else None
    joint2 = ("joint 2 never at its bound" + ("" if ratio2 is None else " — as ours" if ratio2 < 1.0
                                               else f" — ours reaches {ratio2:.2f} of it"))
    rigid_t = "" if rigid is None or rigid["t_joint1"] is None else f", joint 1 binding at {rigid['t_joint1']:.2f} s"
    return (f"*Actuator only, {kg(m['iteration'])} vs {YAO['dlcc_actuator']} kg.* Established: rigid links give "
            f"{kg(None if rigid is None else rigid['actuator'])} kg{rigid_t}; the flexible vibration adds torque and "
            f"moves the binding point to the vibration peak (joint 1 at {m['t_joint'][0]:.2f} s; Yao: joint 1 at "
            f"≈ 1.2 s, {joint2}). The figure is sensitive to what Appendix 2 leaves out: Yao's model has joint masses "
            "M_i and actuator inertias J_i \"to account for actuator and gearing inertia\", not listed in App. 2 "
            "(elbow mass, hub inertia: see table), to the start transient (quasi-static start: "
            f"{kg(qs['actuator'])} kg), and above all to the coefficient reading: the torque at the binding point is "
            "far from linear in the load (the load lowers the vibration frequency and moves the binding point), so Yao's "
            f"one-shot extrapolation from m_e = {YAO['m_e']:g} kg (eq. 17b) gives {kg(rd['one_shot'])} kg with our "
            f"coefficient and {kg(rd['one_shot_extra'])} kg with the literal remaining/increase ratio, against the "
            "converged fixed point. **Most likely explanation:** Yao's one-shot linear extrapolation (it alone brings "
            f"us within {pct(rel_diff(rd['one_shot_extra'], YAO['dlcc_actuator']))} of {YAO['dlcc_actuator']} kg), "
            "plus unlisted joint masses or inertias of Yao's model for the rest; the text does not allow a firmer "
            "attribution.")


def section(yao: dict, doc_path: Path) -> list:
    """Section 1 of ``docs/reproduction.md`` (markdown lines) from the results of :func:`run`."""
    return (_main_table(yao, doc_path) + _evidence(yao) + _reading(yao) + _sensitivity(yao)
            + ["### Explanation", "", _explanation_both(yao), "", _explanation_actuator(yao), ""])
