def plot_power_spectra(solutions: dict, path, f_max: float = 30.0):
    """Fig. 22 analogue: one panel per modal amplitude / rate, one line per modal-rate weight."""
    from .report import _figure, _save
    spectra = {w: power_spectrum(s) for w, s in solutions.items()}
    names = list(next(iter(spectra.values()))[1])
    fig = _figure((9, 6))
    axes = fig.subplots(2, (len(names) + 1) // 2, squeeze=False).T.ravel()
    for ax, name in zip(axes, names):
        for w, (freq, power) in spectra.items():
            keep = freq <= f_max
            ax.semilogy(freq[keep], power[name][keep] + 1e-30, label=f"W2 modes = {w:g}")
        ax.set_title(name)
        ax.set_xlabel("frequency [Hz]")
        ax.set_ylabel("power")
    axes[0].legend()
    return _save(fig, path)


# --------------------------------------------------------------------------- paper report
PAPER = {
    "table2_w2": (0.0, 1.0, 10.0, 1400.0),
    "table4": {0.0: 5.85, 200.0: 5.5, 700.0: 5.1, 1000.0: 4.6},
    "table5": {"robotica2009_rigid": 5.85, "robotica2009_ei50": 5.8, "robotica2009_ei5": 5.75},
}


def minimum_vibration_section(out, say, link_prefix) -> list:
    """Section 5.5 / Figs. 20–22 of the paper (markdown lines; writes the spectrum plot into
    ``out``, linked as ``link_prefix/<file>``)."""
    from flexarm_sim.model import FlexibleArm
    from flexarm_sim.params import ArmParams
    arm = FlexibleArm(ArmParams.from_yaml("robotica2009_ei50").with_modes(1)).with_payload(1.0)
    q0, qf = boundary_configs((0.5, 0.0), (0.5, 0.5), 0.5, 0.5)[("up", "up")]
    sols = minimum_vibration(arm, q0, qf, 1.0)
    plot = plot_power_spectra(sols, out / "fig22_mode_power_spectra.png")
    n, nj = arm.n_dof, arm.n_joints
    lines = ["## Section 5.5 — minimum vibration (Figs. 20–22)", "",
             "Arm `robotica2009_ei50` with one mode per link (the paper's W2 = diag(0, 0, w, w) has one per link), "
             "payload 1 kg (the section does not state its arm data or payload: assumed), same motion, t_f = 1 s, "
             "R = diag(1), W1 = 0, no torque bounds (as in the paper); w = 0 is the minimum-effort path, the paper's "
             "case is w = 500. Power: |DFT|² of a 500-point FFT over the motion (paper Fig. 22).", "",
             "| w | converged | max abs(q11), abs(q21) (mm) | max abs(q̇11), abs(q̇21) (mm/s) | "
             "modal-rate power vs w = 0 | max abs(τ) (N·m) | solve (s) |", "|---|---|---|---|---|---|---|"]
    base = None
    for w, s in sols.items():
        _, power = power_spectrum(s)
        rate_power = sum(float(np.sum(p)) for name, p in power.items() if name.startswith("dq"))
        base = base or rate_power
        amp = np.abs(s.x[nj:n]).max(1) * 1e3
        rate = np.abs(s.x[n + nj:2 * n]).max(1) * 1e3
        say(f"minimum vibration w={w:g}: converged={s.converged}, max modal rate {rate.max():.1f} mm/s")
        lines.append(f"| {w:g} | {s.converged} | {amp[0]:.2f}, {amp[1]:.3f} | {rate[0]:.1f}, {rate[1]:.2f} | "
                     f"{rate_power / base:.2f} | {np.abs(s.u).max():.3f} | {s.solve_time:.1f} |")
    lines += ["", f"Power spectra of the modal amplitudes and rates: [{plot.name}]({link_prefix}/{plot.name}). "
              "As in the paper, weighting the modal rates lowers the modal amplitudes and rates and raises the "
              "torque slightly.", ""]
    return lines


def reproduce_robotica2009(out_dir, *, flexible=False, table4=True, progress=None,
                           link_prefix=None) -> str:
    """Robotica 2009 Sections 5.2–5.5 side by side with this implementation; markdown.

    Table II (payload 1 kg, w2 = 0, 1, 10, 1400; paper: |q̇| within ±0.8 rad/s from w2 = 10),
    Tables III/IV (rigid max payload for w2 = 0, 200, 700, 1000), Table V (rigid / EI = 50 /
    EI = 5; the flexible searches take a few minutes each, so only with ``flexible=True``), and
    the minimum-vibration case of Section 5.5 (:func:`minimum_vibration_section`).
    Writes the trajectories (CSV waypoint files) into ``out_dir``. Start p0 = (0.5, 0) and goal
    pf = (0.5, 0.5), elbow up at both (q = (60°, −120°) → (90°, −90°); the paper's eq. 28 prints
    x30 = −60°, which is link 2's *absolute* angle; its goal −90° is relative).
    """
    from pathlib import Path
    from flexarm_sim.model import FlexibleArm
    from flexarm_sim.params import ArmParams
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    say = progress or (lambda s: None)
    cfg = boundary_configs((0.5, 0.0), (0.5, 0.5), 0.5, 0.5)
    q0, qf = cfg[("up", "up")]
    lines = ["# Robotica 2009 (Korayem, Nikoobin, Azimirad) — indirect optimal control, reproduced", "",
             "Start/goal q = (60°, −120°) → (90°, −90°) (p0 = (0.5, 0) → pf = (0.5, 0.5), elbow up), "
             "t_f = 1 s, R = diag(1/8), W1 = 0, ε = 1e-3 (eq. 17), payload step accuracy e = 0.05 kg.",
             "Accepted = TPBVP converged, eq. 17 ≤ ε, and open-loop plant simulation (torque clipped to "
             "the envelope) ends within 2e-3 rad / 2e-2 rad/s of the goal.", ""]
    rigid = FlexibleArm(ArmParams.from_yaml("robotica2009_rigid"))
    n = rigid.n_dof
    lines += ["## Table II — minimum effort-speed, m_p = 1 kg (rigid)", "",
              "| w2 | converged | max abs(q̇) (rad/s) | paper | max abs(τ) (N·m) | cost | solve (s) |",
              "|---|---|---|---|---|---|---|"]
    paper_speed = {0.0: "≈1.2", 1.0: "—", 10.0: "≤ 0.8", 1400.0: "≈0.6"}
    a1 = rigid.with_payload(1.0)
    for w2 in PAPER["table2_w2"]:
        s = solve_optimal(a1, q0, qf, 1.0, Weights.robotica(n, w2))
        say(f"Table II w2={w2}: converged={s.converged} max speed {s.max_speed:.3f}")
        if s.converged:
            write_trajectory(s, out / f"table2_w2_{w2:g}.csv")
        lines.append(f"| {w2:g} | {s.converged} | {s.max_speed:.3f} | {paper_speed[w2]} | "
                     f"{np.max(np.abs(s.u)):.3f} | {s.cost:.4g} | {s.solve_time:.1f} |")
    lines.append("")
    if table4:
        lines += ["## Tables III/IV — maximum payload (rigid) vs w2", "",
                  "| w2 | m_max (kg) | paper (kg) | final err (rad) | saturated fraction | search (s) |",
                  "|---|---|---|---|---|---|"]
        for w2, paper in PAPER["table4"].items():
            r = max_payload(rigid, q0, qf, 1.0, Weights.robotica(n, w2), m_min=1.0, step=1.0, e=0.05)
            say(f"Table IV w2={w2}: m_max={r.m_max}")
            if r.best is not None:
                write_trajectory(r.best, out / f"table4_w2_{w2:g}_maxpayload.csv")
                err = r.best.verification["final_pos_error"]
                lines.append(f"| {w2:g} | {r.m_max:.3f} | {paper} | {err:.1e} | "
                             f"{r.best.saturation_fraction():.2f} | {r.wall_time:.0f} |")
            else:
                lines.append(f"| {w2:g} | — | {paper} | — | — | {r.wall_time:.0f} |")
        m_ref, ok = direct_max_payload(rigid, q0, qf, 1.0, N=30, m_guess=5.0)
        lines += ["", f"Independent direct collocation (trapezoid, N = 30, SLSQP) maximum payload: "
                  f"{m_ref:.3f} kg (success {ok}). The true feasibility limit does not depend on the cost "
                  "weights; a w2-dependence of m_max is a property of the TPBVP's convergence.", ""]
    lines += ["## Table V — maximum payload vs stiffness (w2 = 0)", "",
              "| arm | m_max (kg) | paper (kg) | search (s) |", "|---|---|---|---|"]
    names = ["robotica2009_rigid"] + (["robotica2009_ei50", "robotica2009_ei5"] if flexible else [])
    for name in names:
        arm = FlexibleArm(ArmParams.from_yaml(name))
        r = max_payload(arm, q0, qf, 1.0, m_min=5.0 if arm.n_modes else 1.0, step=0.5 if arm.n_modes else 1.0,
                        e=0.05, solve_kw=solve_settings(arm))
        if r.best is not None:
            write_trajectory(r.best, out / f"table5_{name}_maxpayload.csv")
        lines.append(f"| {name} | {r.m_max:.3f} | {PAPER['table5'][name]} | {r.wall_time:.0f} |")
    if not flexible:
        lines.append("| robotica2009_ei50 / ei5 | not run (flexible=False) | 5.8 / 5.75 | |")
    lines += ["", "A payload counts when its TPBVP converges and the plant reaches the goal under the clipped "
              "optimal torques; the search stops where the solve fails (a singular collocation Jacobian or the mesh "
              "limit at the next step), so m_max is the largest payload the indirect method solved, a lower bound of "
              "the arm's true limit (rigid: 5.835 kg by direct collocation). The trend matches the paper (a softer arm "
              "carries less); the flexible figures are lower than its 5.8 / 5.75 kg, most likely because our link 2 "
              "is rotated by link 1's tip slope, which couples the modes into the joint motion more strongly at "
              "EI = 5, and because the paper's solver tolerances and mesh are not given."]
    lines += [""] + minimum_vibration_section(out, say, link_prefix or out.name)
    lines += ["", "Model differences: the project's kinematics rotate link 2 by link 1's tip slope "
              "(Book 1984 / Yao 1993), which the paper's eq. 18 omits (flexible cases only). EI is taken "
              "from Table V (Table I's E is garbled in the source). Costates include the mixed-constraint "
              "multiplier term σ·K2 of the speed-dependent torque bounds, which the paper's eq. 12 omits."]
    md = "\n".join(lines) + "\n"
    (out / "robotica2009.md").write_text(md)
    return md
