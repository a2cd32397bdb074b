"""Maximum payload of the indirect method (Robotica 2009 Fig. 2), and a direct reference."""

from __future__ import annotations

import dataclasses
import time
from typing import Callable, Optional

import numpy as np
from scipy.optimize import minimize

from flexarm_sim.motor import torque_bounds

from .problem import Weights, motor_constants, quintic_guess
from .solve import OptimalSolution, SolveSettings, solve_optimal


#: the search never raises the payload beyond this (kg)
PAYLOAD_CAP = 200.0


@dataclasses.dataclass
class PayloadSearch:
    """Result of :func:`max_payload`: the largest accepted payload and its solution."""
    m_max: float
    best: Optional[OptimalSolution]
    trials: list          # (payload, converged, verified, eq17 error, note)
    wall_time: float
    e: float


def max_payload(arm, q0, qf, tf=1.0, weights: Weights = None, *, m_min=0.0, step=1.0, e=0.05,
                settings: SolveSettings = None, progress: Callable[[str], None] = None,
                elbows=("?", "?"), arm_name="") -> PayloadSearch:
    """Paper Fig. 2: raise m_p by ``step`` (loop i) while the TPBVP converges to ε (eq. 17);
    on failure go back to the last good payload and halve the step (loop k) until step < e.

    A payload counts only if its solution also passes :func:`verify` (open-loop plant
    simulation with the optimal torques clipped to the envelope). Each trial is warm-started
    from the last accepted solution; ``settings`` (:class:`SolveSettings`, with the eq. 17 ε)
    apply to every solve.
    """
    say = progress or (lambda s: None)
    t0 = time.perf_counter()
    trials = []

    def attempt(m, guess):
        a = arm.with_payload(m)
        s = solve_optimal(a, q0, qf, tf, weights, guess=guess, settings=settings, elbows=elbows,
                          arm_name=arm_name)
        ver = s.verification if s.converged else None
        s.verification = ver
        good = bool(s.converged and ver["passed"])
        note = s.message if not s.converged else (
            "" if ver["passed"] else f"verification failed (pos {ver['final_pos_error']:.2e}, "
                                     f"vel {ver['final_vel_error']:.2e})")
        trials.append((m, s.converged, good, s.bc_error_eq17, note))
        say(f"  m_p = {m:.4g} kg: {'ok' if good else 'FAIL'} (eq.17 {s.bc_error_eq17:.2e}, "
            f"{s.solve_time:.1f} s, {s.n_nodes} nodes){' — ' + note if note else ''}")
        return good, s

    good, best = attempt(m_min, None)
    if not good:
        return PayloadSearch(np.nan, None, trials, time.perf_counter() - t0, e)
    m = m_min
    while step >= e and m + step <= PAYLOAD_CAP:
        ok, s = attempt(m + step, best)
        if ok:
            m, best = m + step, s
        else:
            step *= 0.5
    return PayloadSearch(m, best, trials, time.perf_counter() - t0, e)


def direct_max_payload(arm, q0, qf, tf=1.0, N=30, m_guess=1.0, maxiter=300):
    """Independent coarse reference: trapezoidal direct collocation (N intervals) maximising
    m_p subject to the plant dynamics (numba kernel ``forward_dynamics``), the motor envelope at
    the nodes and the rest-to-rest boundary conditions (SLSQP). Returns (m_max, success)."""
    n, nj = arm.n_dof, arm.n_joints
    K1, K2, cap = motor_constants(arm)
    q0f = np.zeros(n)
    qff = np.zeros(n)
    q0f[:len(q0)] = q0
    qff[:len(qf)] = qf
    hstep = tf / N
    Q, V, _ = quintic_guess(q0f, qff, np.linspace(0, tf, N + 1), tf)
    nx = 2 * n * (N + 1)
    z0 = np.concatenate([[m_guess], Q.ravel(), V.ravel(), np.zeros(nj * (N + 1))])

    def unpack(z):
        Q = z[1:1 + n * (N + 1)].reshape(n, N + 1)
        V = z[1 + n * (N + 1):1 + nx].reshape(n, N + 1)
        T = z[1 + nx:].reshape(nj, N + 1)
        return z[0], Q, V, T

    def defects(z):
        m, Q, V, T = unpack(z)
        a = arm.with_payload(max(m, 0.0))
        A = np.stack([a.forward_dynamics(Q[:, k], V[:, k], T[:, k]) for k in range(N + 1)], 1)
        dq = Q[:, 1:] - Q[:, :-1] - 0.5 * hstep * (V[:, 1:] + V[:, :-1])
        dv = V[:, 1:] - V[:, :-1] - 0.5 * hstep * (A[:, 1:] + A[:, :-1])
        bc = np.concatenate([Q[:, 0] - q0f, V[:, 0], Q[:, -1] - qff, V[:, -1]])
        return np.concatenate([dq.ravel(), dv.ravel(), bc])

    def env(z):
        _, _, V, T = unpack(z)
        lo, hi = torque_bounds(V[:nj], K1[:, None], K2[:, None], cap[:, None])
        return np.concatenate([(T - lo).ravel(), (hi - T).ravel()])

    obj = lambda z: -z[0]
    gobj = lambda z: np.r_[-1.0, np.zeros(z.size - 1)]
    res = minimize(obj, z0, jac=gobj, method="SLSQP",
                   constraints=[{"type": "eq", "fun": defects}, {"type": "ineq", "fun": env}],
                   bounds=[(0.0, None)] + [(None, None)] * (z0.size - 1),
                   options={"maxiter": maxiter, "ftol": 1e-9})
    return float(res.x[0]), bool(res.success and np.max(np.abs(defects(res.x))) < 1e-6)
