"""Solve the TPBVP of the indirect method for one payload (Robotica 2009 Section 4).

``solve_bvp`` gets the exact Jacobian of the canonical system (``fun_jac``, with the control
law's own derivative dU/dy chained in) over a continuation in the barrier weight δ, then the
exact clip. The solution is accepted when the plant, driven open loop by the optimal torques,
meets the eq. 17 accuracy (:func:`flexarm_payload.planner.verify.verify`): re-integrating the
canonical system from the solver's ψ(0), the paper's literal check, is ill-conditioned (the
state-costate system is unstable forward in time, severely so for the flexible arm).
"""

from __future__ import annotations

import dataclasses
import time
from typing import Callable

import numpy as np
from scipy.integrate import solve_bvp

from .problem import OptimalProblem, Weights
from .verify import verify


class BVPNotConverged(RuntimeError):
    """The TPBVP solve (or its eq. 17 accuracy check) failed."""


@dataclasses.dataclass(frozen=True)
class SolveSettings:
    """How :func:`solve_optimal` solves: barrier continuation, collocation mesh and tolerance,
    eq. 17 accuracy ε, Jacobian, and the costate form."""
    deltas: tuple = (1.0, 0.1, 0.01)   # barrier weights δ of the continuation
    final_clip: bool = True            # a last solve with the exact clip
    tol: float = 1e-5                  # solve_bvp collocation tolerance
    nodes: int = 200                   # first mesh
    max_nodes: int = 6000
    eps: float = 1e-3                  # eq. 17 accuracy ε
    exact_jacobian: bool = True        # False: solve_bvp's finite differences (benchmark baseline)
    mixed_multiplier: bool = True      # False: the paper's literal eq. 12 (no σ ⊙ K2 term)


def solve_settings(arm) -> SolveSettings:
    """Settings per arm kind: the defaults for a rigid arm; for a flexible one a looser
    collocation tolerance, a shorter barrier continuation and a larger mesh (its modes need
    more nodes). Used by the planner CLI and the Robotica 2009 study."""
    if arm.n_modes == 0:
        return SolveSettings()
    return SolveSettings(tol=1e-3, deltas=(0.1, 0.01), nodes=300, max_nodes=4000)


@dataclasses.dataclass
class OptimalSolution:
    """A solved (or failed) TPBVP: trajectory, costates, torques and the eq. 17 check."""
    arm_name: str
    payload: float
    elbows: tuple
    q0: np.ndarray
    qf: np.ndarray
    tf: float
    t: np.ndarray          # dense output grid
    x: np.ndarray          # (2n, k) states
    psi: np.ndarray        # (2n, k) costates
    u: np.ndarray          # (nj, k) torques
    sigma: np.ndarray      # (nj, k) ∂H/∂U
    lo: np.ndarray
    hi: np.ndarray
    cost: float
    bc_error_eq17: float   # eq. 17 on the state the plant reaches (verify)
    bvp_residual: float
    n_nodes: int
    solve_time: float
    converged: bool
    message: str
    sol: object = None     # scipy's BVPResult
    problem: object = None
    verification: dict = None
    delta: float = 1.0     # barrier weight of the last successful stage (0 = exact clip)

    @property
    def max_speed(self):
        """Largest joint speed along the motion (rad/s)."""
        nj = self.u.shape[0]
        n = self.x.shape[0] // 2
        return float(np.max(np.abs(self.x[n:n + nj])))

    def saturation_fraction(self, tol=1e-3):
        """Fraction of the output grid where a torque is within ``tol`` of the envelope."""
        sat = (self.u <= self.lo + tol) | (self.u >= self.hi - tol)
        return float(np.mean(sat))


def solve_optimal(arm, q0, qf, tf=1.0, weights: Weights = None, *, guess=None,
                  settings: SolveSettings = None, torque_limits=True,
                  progress: Callable[[str], None] = None, elbows=("?", "?"), arm_name="",
                  raise_on_failure=False) -> OptimalSolution:
    """Solve the paper's TPBVP for one payload (the arm's ``payload_mass``).

    ``guess``: a previous :class:`OptimalSolution` (warm start, e.g. the next payload step)
    or None (quintic guess). Continuation over barrier weights ``deltas`` then the exact clip.
    Returns the solution with ``converged`` = solve_bvp success AND eq. 17 error ≤ ε
    (``settings``: :class:`SolveSettings`, default for a rigid arm).
    ``torque_limits=False``: no motor envelope (paper Section 5.5); one smooth solve, no barrier.
    """
    s = settings or SolveSettings()
    prob = OptimalProblem(arm, q0, qf, tf, weights, s.mixed_multiplier, torque_limits)
    deltas, final_clip, nodes, eps = s.deltas, s.final_clip, s.nodes, s.eps
    if not torque_limits:
        deltas, final_clip = (), True
    t0 = time.perf_counter()
    say = progress or (lambda s: None)
    if guess is not None and getattr(guess, "sol", None) is not None:
        # resample the warm start on a fresh mesh (solve_bvp never removes nodes)
        tm = np.linspace(0.0, tf, max(nodes, 2))
        ym = guess.sol.sol(tm * guess.tf / tf)
        start_deltas = [d for d in deltas if d <= guess.delta] or list(deltas[-1:])
    else:
        tm = np.linspace(0.0, tf, nodes)
        ym = prob.initial_guess(tm)
        start_deltas = list(deltas)
    stages = list(start_deltas) + ([0.0] if final_clip else [])
    res = None
    ok = True
    msg = ""
    last_good = None
    for d in stages:
        prob.delta = d
        with np.errstate(all="ignore"):
            res = solve_bvp(prob.rhs, prob.bc, tm, ym, tol=s.tol, max_nodes=s.max_nodes, bc_tol=1e-8,
                            fun_jac=prob.rhs_jac if s.exact_jacobian else None, bc_jac=prob.bc_jac)
        say(f"  δ={d:g}: status {res.status} ({res.message.strip()}), nodes {res.x.size}, "
            f"max residual {np.max(res.rms_residuals):.2e}")
        if res.status != 0:
            ok = False
            msg = f"solve_bvp failed at barrier δ={d:g}: {res.message.strip()}"
            break
        tm, ym = res.x, res.y
        last_good = (d, res)
    elapsed = time.perf_counter() - t0
    if last_good is None:
        res_used, d_used = res, stages[0]
    else:
        d_used, res_used = last_good
    prob.delta = d_used
    sol = _package(prob, res_used, elbows, arm_name, elapsed, ok, msg, eps)
    sol.delta = d_used
    if not sol.converged and not sol.message:
        sol.message = f"eq. 17 boundary error {sol.bc_error_eq17:.3g} > ε = {eps:g}"
    if raise_on_failure and not sol.converged:
        raise BVPNotConverged(sol.message)
    return sol


def _package(prob, res, elbows, arm_name, elapsed, ok, msg, eps):
    """The OptimalSolution of a solve_bvp result on a 401-point grid, with its eq. 17 check."""
    n = prob.n
    t = np.linspace(0.0, prob.tf, 401)
    y = res.sol(t)
    u, sigma, lo, hi = prob.control_of(y)
    L = 0.5 * (np.sum(prob.W1[:, None] * y[:n] ** 2, 0) + np.sum(prob.W2[:, None] * y[n:2 * n] ** 2, 0)
               + np.sum(prob.R[:, None] * u ** 2, 0))
    cost = float(np.trapezoid(L, t))
    out = OptimalSolution(arm_name=arm_name, payload=prob.m_p, elbows=tuple(elbows),
                           q0=prob.q0, qf=prob.qf, tf=prob.tf, t=t, x=y[:2 * n], psi=y[2 * n:],
                           u=u, sigma=sigma, lo=lo, hi=hi, cost=cost, bc_error_eq17=float("inf"),
                           bvp_residual=float(np.max(res.rms_residuals)), n_nodes=int(res.x.size),
                           solve_time=elapsed, converged=False, message=msg, sol=res,
                           problem=prob)
    if ok:
        # eq. 17 on the states actually reached: the plant driven open loop by the optimal U(t)
        ver = verify(prob.arm, out, torque_limits=prob.torque_limits)
        out.verification = ver
        yb = ver["t_final_state"]
        ep, ev = yb[:n] - prob.qf, yb[n:]
        out.bc_error_eq17 = float(0.5 * prob.weights.wp * ep @ ep + 0.5 * prob.weights.wv * ev @ ev)
        out.converged = bool(out.bc_error_eq17 <= eps)
    return out
