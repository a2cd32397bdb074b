"""The TPBVP of the indirect method (Korayem, Nikoobin, Azimirad, Robotica 2009, eq. 5-17).

State X = [X1, X2] = [q, q̇] (joint angles then modal amplitudes, the project's ordering),
f(X, U) = [q̇; M(q)⁻¹(B U − h(q, q̇))] (eq. 5, 11), running cost (eq. 7)
``L = ½(‖X1‖²_W1 + ‖X2‖²_W2 + ‖U‖²_R)``, Hamiltonian H = L + ψᵀ f (eq. 8); boundary
conditions eq. 16 (X(0) and X(t_f) fixed, rest to rest).

Control law (eq. 13-15): U = clip(−R⁻¹ Bᵀ M⁻¹ ψ2, U⁻(q̇), U⁺(q̇)) inside the DC-motor envelope
U± = ±K1 − K2 q̇ (:func:`flexarm_sim.motor.torque_bounds`). Because the bounds depend on the
state (a mixed state-control constraint), the costate equation carries the multiplier term
``ψ̇2,joint += σ ⊙ K2`` with σ = ∂H/∂U = R U + Bᵀ M⁻¹ ψ2 (zero where unsaturated); the paper's
eq. 12 omits it (``mixed_multiplier=False`` gives the paper's literal form).

The non-smooth clip is solved by interior-point continuation: it is replaced by the exact
minimiser of H + barrier ``−δ Σ[log(U⁺−U) + log(U−U⁻)]`` (a smooth, strictly interior control
law, the unique root of a monotone scalar equation per joint); δ decreases geometrically and a
final solve uses the exact clip. By the envelope theorem the barrier's q̇-dependence gives the
same σ ⊙ K2 costate term.
"""

from __future__ import annotations

import dataclasses
from typing import Optional, Sequence

import numpy as np

from flexarm_sim.motor import torque_bounds
from flexarm_sim.symbolic import mass_bias_np

from .canonical import CanonicalSystem, canonical_system


def motor_constants(arm, torque_limits=True):
    """K1, K2, τ_max of eq. 14–15's envelope U± = ±K1 − K2 q̇ capped at ±τ_max
    (:func:`flexarm_sim.motor.torque_bounds`); without ``torque_limits`` (paper Section 5.5)
    K1 = ∞, K2 = 0, τ_max = ∞: no bound. The mixed multiplier uses K2 (exact where the line binds)."""
    nj = arm.n_joints
    if not torque_limits:
        return np.full(nj, np.inf), np.zeros(nj), np.full(nj, np.inf)
    lim = arm.params.motor_limits()
    if np.any(lim.command_gain != 1.0):
        raise ValueError(f"the planner plans torques: arm {arm.params.name!r} is commanded in current")
    return lim.k1, lim.k2, lim.torque_limit


@dataclasses.dataclass
class Weights:
    """Penalty matrices (diagonals) of eq. 7 and the accuracy matrices of eq. 17."""
    r: Sequence[float] = (1 / 8, 1 / 8)
    w1: Optional[Sequence[float]] = None   # length n_dof, default 0
    w2: Optional[Sequence[float]] = None   # length n_dof, default 0
    wp: float = 1.0
    wv: float = 1.0

    @classmethod
    def robotica(cls, n_dof: int, w2_joint: float = 0.0) -> "Weights":
        """Paper Sections 5.2/5.3: R = diag(1/8), W1 = 0, W2 = (w2, w2, 0, …), Wp = Wv = 1."""
        w2 = np.zeros(n_dof)
        w2[:2] = w2_joint
        return cls(r=(1 / 8, 1 / 8), w1=np.zeros(n_dof), w2=w2)


class OptimalProblem:
    """The canonical system of the paper's TPBVP for one arm (with its payload)."""

    def __init__(self, arm, q0, qf, tf, weights: Weights = None, mixed_multiplier: bool = True,
                 torque_limits: bool = True):
        self.arm = arm
        self.km = arm.kernel_model
        self.m_p = float(arm.payload_mass)
        self.i_p = float(arm.payload_inertia)
        self.n = arm.n_dof
        self.nj = arm.n_joints
        n = self.n
        self.q0 = np.zeros(n)
        self.qf = np.zeros(n)
        q0 = np.asarray(q0, float)
        qf = np.asarray(qf, float)
        self.q0[: q0.size] = q0
        self.qf[: qf.size] = qf
        self.tf = float(tf)
        self.weights = weights or Weights.robotica(n)
        w = self.weights
        self.R = np.asarray(w.r, float).reshape(self.nj)
        self.W1 = np.zeros(n) if w.w1 is None else np.asarray(w.w1, float).reshape(n)
        self.W2 = np.zeros(n) if w.w2 is None else np.asarray(w.w2, float).reshape(n)
        self.torque_limits = bool(torque_limits)
        self.K1, self.K2, self.cap = motor_constants(arm, torque_limits)
        self.mixed_multiplier = mixed_multiplier
        self.delta = 0.0   # barrier weight; 0 = exact clip
        self.canonical = canonical_system(self.km, self.i_p, n, self.nj)
        self.p = CanonicalSystem.parameters(self.m_p, self.R, self.W1, self.W2,
                                            self.K2 if mixed_multiplier else 0.0 * self.K2)

    # -- dynamics pieces (batched over the last axis) -------------------------------
    def envelope(self, v):
        """Torque bounds (U⁻, U⁺) at the joint rates of the columns of v (eq. 14-15)."""
        return torque_bounds(v[: self.nj], self.K1[:, None], self.K2[:, None], self.cap[:, None])

    def mass_bias(self, q, v):
        """M(q), h(q, q̇) along the columns of q, v (:func:`flexarm_sim.symbolic.mass_bias_np`)."""
        return mass_bias_np(self.km, self.m_p, self.i_p, q, v)

    def control(self, b, v):
        """U from ∂H/∂U = 0 (b = Bᵀ M⁻¹ ψ2): clip, or the barrier minimiser when δ > 0."""
        lo, hi = self.envelope(v)
        R = self.R[:, None]
        u_free = -b / R
        if self.delta <= 0.0:
            return np.clip(u_free, lo, hi)
        d = self.delta
        # g(u) = R u + b + d/(hi-u) - d/(u-lo), increasing on (lo, hi); bisection then Newton
        a_, c_ = lo.copy(), hi.copy()
        for _ in range(60):
            mid = 0.5 * (a_ + c_)
            g = R * mid + b + d / (hi - mid) - d / (mid - lo)
            pos = g > 0
            c_ = np.where(pos, mid, c_)
            a_ = np.where(pos, a_, mid)
        u = 0.5 * (a_ + c_)
        for _ in range(3):
            g = R * u + b + d / (hi - u) - d / (u - lo)
            dg = R + d / (hi - u) ** 2 + d / (u - lo) ** 2
            un = u - g / dg
            u = np.where((un > lo) & (un < hi), un, u)
        return u

    def rhs(self, t, y):
        """Canonical system [Ẋ; ψ̇] (eq. 11–12) with the control law substituted."""
        y = np.asarray(y, float)
        u = self.control(self._b(y), y[self.n:2 * self.n])
        return np.asarray(self.canonical.F(y, u, self.p))

    def rhs_jac(self, t, y):
        """d rhs / dy (4n, 4n, m): ∂F/∂y + ∂F/∂U · dU/dy, dU/dy from the control law."""
        n, nj = self.n, self.nj
        y = np.asarray(y, float)
        b = self._b(y)
        v = y[n:2 * n]
        u = self.control(b, v)
        F_y, F_u, b_y = self.canonical.partials(y, u, self.p)
        lo, hi = self.envelope(v)
        R = self.R[:, None]
        joints = np.arange(nj)
        if self.delta > 0.0:
            # implicit function theorem on g = RU + b + δ/(U⁺−U) − δ/(U−U⁻) = 0
            d = self.delta
            curv = d / (hi - u) ** 2 + d / (u - lo) ** 2
            g_y = b_y.copy()
            g_y[joints, n + joints] += self.K2[:, None] * curv
            du = -g_y / (R + curv)[:, None, :]
        else:
            du = -b_y / R[:, None, :]
            at_bound = (u != -b / R)
            du = np.where(at_bound[:, None, :], 0.0, du)
            du[joints, n + joints] = np.where(at_bound, -self.K2[:, None], du[joints, n + joints])
        return F_y + np.einsum("iam,ajm->ijm", F_u, du)

    def _b(self, y):  # b = Bᵀ M⁻¹ ψ2 at the columns of y
        return np.asarray(self.canonical.b(y, self.p))

    def bc(self, ya, yb):
        """Boundary residuals of eq. 16: X(0) = (q0, 0), X(t_f) = (qf, 0)."""
        n = self.n
        return np.concatenate([ya[:n] - self.q0, ya[n:2 * n], yb[:n] - self.qf, yb[n:2 * n]])

    def bc_jac(self, ya, yb):
        """Constant Jacobians of :meth:`bc` (X(0), X(t_f) fixed)."""
        n = self.n
        dya, dyb = np.zeros((4 * n, 4 * n)), np.zeros((4 * n, 4 * n))
        dya[:2 * n, :2 * n] = np.eye(2 * n)
        dyb[2 * n:, :2 * n] = np.eye(2 * n)
        return dya, dyb

    def control_of(self, y):
        """U, σ = ∂H/∂U (without the barrier) and the envelope along the columns of y."""
        n = self.n
        v = y[n:2 * n]
        b = self._b(np.asarray(y, float))
        u = self.control(b, v)
        lo, hi = self.envelope(v)
        return u, self.R[:, None] * u + b, lo, hi

    def initial_guess(self, t):
        """Quintic rest-to-rest joint motion, costates from its inverse-dynamics torque."""
        n, nj = self.n, self.nj
        q, v, a = quintic_guess(self.q0, self.qf, t, self.tf)
        M, h = self.mass_bias(q, v)
        tau = (np.einsum("mij,jm->mi", M, a) + h)[:, :nj].T
        lo, hi = self.envelope(v)
        tau = np.clip(tau, 0.9 * lo, 0.9 * hi)
        x = np.zeros((n, t.size))
        x[:nj] = -self.R[:, None] * tau
        lv = np.einsum("mij,jm->im", M, x)
        lq = -np.gradient(lv, t, axis=1)
        return np.concatenate([q, v, lq, lv])


def quintic_guess(q0, qf, t, tf):
    """Rest-to-rest quintic from q0 to qf over [0, tf] at the times t: (q, q̇, q̈), shape (n, len(t)).

    The polynomial is written out here (not :func:`flexarm_control.trajectories.quintic_time_scaling`)
    because the solver's path, and so the reported maximum payloads, depend on the guess's last bits.
    """
    s = np.asarray(t, float) / tf
    p = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
    dp = (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / tf
    ddp = (60 * s - 180 * s ** 2 + 120 * s ** 3) / tf ** 2
    dq = (np.asarray(qf, float) - np.asarray(q0, float))[:, None]
    return np.asarray(q0, float)[:, None] + dq * p, dq * dp, dq * ddp
