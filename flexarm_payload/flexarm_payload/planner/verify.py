"""The eq. 17 check of a planned trajectory on the plant (Robotica 2009 eq. 17)."""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from flexarm_sim.motor import torque_bounds

from .problem import motor_constants


def verify(arm, sol, tol_pos=2e-3, tol_vel=2e-2, rtol=1e-10, atol=1e-12,
           torque_limits=True):
    """Forward-simulate the plant ``arm`` open loop with the solution's torque history U(t),
    clipped at every instant into the motor envelope at the plant's own joint speed (no clip
    without ``torque_limits``).

    Passes when the final joint-angle error ≤ ``tol_pos`` rad and joint-speed error ≤ ``tol_vel``
    rad/s (all coordinates incl. modes: max norm); ``max_envelope_clip`` reports how far the
    commanded torque left the envelope. ``sol``: an :class:`~flexarm_payload.planner.solve.OptimalSolution`
    (its control law is re-evaluated along the dense solution when it has one, else its
    torque samples are interpolated).
    """
    n, nj = arm.n_dof, arm.n_joints
    K1, K2, cap = motor_constants(arm, torque_limits)
    if sol.sol is not None and sol.problem is not None:
        prob = sol.problem

        def tau_cmd(t):
            return prob.control_of(sol.sol.sol(np.atleast_1d(t)))[0][:, 0]
    else:
        tau_cmd = CubicSpline(sol.t, sol.u, axis=1)

    def f(t, y):
        v = y[n:]
        tau = np.clip(tau_cmd(t), *torque_bounds(v[:nj], K1, K2, cap))
        return np.concatenate([v, arm.forward_dynamics(y[:n], v, tau)])

    y0 = np.concatenate([sol.q0, np.zeros(n)])
    out = solve_ivp(f, (0.0, sol.tf), y0, method="DOP853", rtol=rtol, atol=atol, dense_output=True)
    yb = out.y[:, -1]
    clip = 0.0
    if out.success:
        for tk in np.linspace(0.0, sol.tf, 201):
            vk = out.sol(tk)[n:n + nj]
            tc = tau_cmd(tk)
            clip = max(clip, float(np.max(np.abs(np.clip(tc, *torque_bounds(vk, K1, K2, cap)) - tc))))
    e_pos = float(np.max(np.abs(yb[:n] - sol.qf)))
    e_vel = float(np.max(np.abs(yb[n:])))
    passed = bool(out.success and e_pos <= tol_pos and e_vel <= tol_vel)
    return {"passed": passed, "final_pos_error": e_pos, "final_vel_error": e_vel,
            "max_envelope_clip": clip, "tol_pos": tol_pos, "tol_vel": tol_vel,
            "payload": float(arm.payload_mass), "t_final_state": yb}
