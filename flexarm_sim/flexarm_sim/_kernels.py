"""Compiled (numba) kernels of the flexible-arm dynamics.

The arm is described to the kernels by a :class:`KernelModel` of flat arrays
(built by :mod:`flexarm_sim.model`). Equations of motion (MLCC paper eq. 1,
Robotica 2009 eq. 3)::

    M(q) q̈ + h(q, q̇) = B τ,   h = Σ_p w_p J_pᵀ a_p − Σ_g w_g J_gᵀ g + K q + D q̇

where for every mass point p (position r_p(q), Jacobian J_p = ∂r_p/∂q,
velocity-product acceleration a_p = J̇_p q̇), M = Σ_p w_p J_pᵀ J_p + Σ I Ω Ωᵀ.
This is Lagrange's equation written as Σ dm (∂r/∂q)ᵀ r̈ (Kane's form), exact
for T = ½ Σ dm |ṙ|². A link's distributed mass enters through virtual points
ζ_k with Σ_k ζ_k ζ_kᵀ = Ξ = ∫ρ ζ ζᵀ dx (the modal moments): since J and a are
linear in ζ, these few points reproduce the link integrals exactly.

Kinematics (Book 1984 / Yao 1993 Appendix 1): link i has origin O_i and
absolute angle θ_i; a point of body coordinates p = [x, w(x)] is at
r = O_i + R(θ_i) p; the next link starts at the deflected tip and is rotated
by the tip slope α_i = Σ φ'_ij(L) q_ij, so θ = A q with a constant matrix A.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit


class KernelModel(NamedTuple):
    link_off: np.ndarray     # (L,) int: index of the link's first mode in q
    link_nm: np.ndarray      # (L,) int: modes of the link
    angle: np.ndarray        # (L, n): θ_i = angle[i] · q (absolute link angles)
    tip_zeta: np.ndarray     # (L, Z): ζ of the link tip [1, L, φ(L)]
    pt_start: np.ndarray     # (L+1,) int: inertia points of link i are pt_start[i]:pt_start[i+1]
    pt_zeta: np.ndarray      # (P, Z)
    pt_w: np.ndarray         # (P,)
    gp_start: np.ndarray     # (L+1,) int: gravity points (first moments)
    gp_zeta: np.ndarray      # (G, Z)
    gp_w: np.ndarray         # (G,)
    rot_omega: np.ndarray    # (R, n): angular velocity rows of rotary inertias
    rot_inertia: np.ndarray  # (R,)
    stiffness: np.ndarray    # (n, n)
    damping: np.ndarray      # (n, n)
    gravity: np.ndarray      # (2,)
    payload_omega: np.ndarray  # (n,): angular velocity row of the payload


@njit(cache=True, fastmath=False)
def _point(zeta, c, s, om, off, nm, q, qd, O, JO, aO, angle_row, J, a, r):
    """Position r, Jacobian J and J̇q̇ = a of the point ζ on a link."""
    px = zeta[1]
    py = 0.0
    vy = 0.0
    for j in range(nm):
        py += q[off + j] * zeta[2 + j]
        vy += qd[off + j] * zeta[2 + j]
    z0 = zeta[0]
    rpx = c * px - s * py
    rpy = s * px + c * py
    r[0] = z0 * O[0] + rpx
    r[1] = z0 * O[1] + rpy
    n = q.shape[0]
    for k in range(n):  # ∂(R p)/∂θ = R S p = [−(R p)_y, (R p)_x]
        J[0, k] = z0 * JO[0, k] - rpy * angle_row[k]
        J[1, k] = z0 * JO[1, k] + rpx * angle_row[k]
    for j in range(nm):  # ∂(R p)/∂q_ij = R e_y φ_j
        J[0, off + j] += -s * zeta[2 + j]
        J[1, off + j] += c * zeta[2 + j]
    # a = ζ0 a_O − ω² R p + 2 ω R S ṗ, with ṗ = [0, ẇ]
    a[0] = z0 * aO[0] - om * om * rpx - 2.0 * om * c * vy
    a[1] = z0 * aO[1] - om * om * rpy - 2.0 * om * s * vy


@njit(cache=True)
def _accumulate(w, J, a, M, h):
    n = M.shape[0]
    for i in range(n):
        ji0 = w * J[0, i]
        ji1 = w * J[1, i]
        h[i] += ji0 * a[0] + ji1 * a[1]
        for k in range(n):
            M[i, k] += ji0 * J[0, k] + ji1 * J[1, k]


@njit(cache=True)
def mass_bias(q, qd, km, m_p, i_p, M, h, out):
    """Fill M(q) and h(q, q̇); out[0:2] = tip position, out[2] = potential energy."""
    n = q.shape[0]
    n_links = km.link_off.shape[0]
    M[:, :] = 0.0
    h[:] = 0.0
    O = np.zeros(2)
    JO = np.zeros((2, n))
    aO = np.zeros(2)
    J = np.zeros((2, n))
    a = np.zeros(2)
    r = np.zeros(2)
    potential = 0.0
    for i in range(n_links):
        th = 0.0
        om = 0.0
        for k in range(n):
            th += km.angle[i, k] * q[k]
            om += km.angle[i, k] * qd[k]
        c = np.cos(th)
        s = np.sin(th)
        off = km.link_off[i]
        nm = km.link_nm[i]
        row = km.angle[i]
        for p in range(km.pt_start[i], km.pt_start[i + 1]):
            _point(km.pt_zeta[p], c, s, om, off, nm, q, qd, O, JO, aO, row, J, a, r)
            _accumulate(km.pt_w[p], J, a, M, h)
        for p in range(km.gp_start[i], km.gp_start[i + 1]):
            _point(km.gp_zeta[p], c, s, om, off, nm, q, qd, O, JO, aO, row, J, a, r)
            w = km.gp_w[p]
            potential -= w * (km.gravity[0] * r[0] + km.gravity[1] * r[1])
            for k in range(n):
                h[k] -= w * (J[0, k] * km.gravity[0] + J[1, k] * km.gravity[1])
        _point(km.tip_zeta[i], c, s, om, off, nm, q, qd, O, JO, aO, row, J, a, r)
        O[:] = r
        JO[:, :] = J
        aO[:] = a
    # payload point mass at the last tip (J, a, r still hold it)
    if m_p > 0.0:
        _accumulate(m_p, J, a, M, h)
        potential -= m_p * (km.gravity[0] * r[0] + km.gravity[1] * r[1])
        for k in range(n):
            h[k] -= m_p * (J[0, k] * km.gravity[0] + J[1, k] * km.gravity[1])
    out[0] = r[0]
    out[1] = r[1]
    for ri in range(km.rot_inertia.shape[0]):
        for i in range(n):
            for k in range(n):
                M[i, k] += km.rot_inertia[ri] * km.rot_omega[ri, i] * km.rot_omega[ri, k]
    if i_p > 0.0:
        for i in range(n):
            for k in range(n):
                M[i, k] += i_p * km.payload_omega[i] * km.payload_omega[k]
    for i in range(n):
        acc = 0.0
        for k in range(n):
            acc += km.stiffness[i, k] * q[k] + km.damping[i, k] * qd[k]
            potential += 0.5 * q[i] * km.stiffness[i, k] * q[k]
        h[i] += acc
    out[2] = potential


@njit(cache=True)
def _solve_spd(M, b, x):
    """Solve M x = b for symmetric positive definite M (Cholesky, in place)."""
    n = M.shape[0]
    for j in range(n):
        d = M[j, j]
        for k in range(j):
            d -= M[j, k] * M[j, k]
        d = np.sqrt(d)
        M[j, j] = d
        for i in range(j + 1, n):
            v = M[i, j]
            for k in range(j):
                v -= M[i, k] * M[j, k]
            M[i, j] = v / d
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= M[i, k] * x[k]
        x[i] = v / M[i, i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= M[k, i] * x[k]
        x[i] = v / M[i, i]


@njit(cache=True)
def accel(q, qd, tau, km, m_p, i_p, qdd):
    """Forward dynamics: q̈ = M⁻¹ (B τ − h), τ acting on the joint coordinates."""
    n = q.shape[0]
    M = np.empty((n, n))
    h = np.empty(n)
    out = np.empty(3)
    mass_bias(q, qd, km, m_p, i_p, M, h, out)
    for i in range(n):
        h[i] = -h[i]
    for i in range(tau.shape[0]):
        h[i] += tau[i]
    _solve_spd(M, h, qdd)


@njit(cache=True)
def rk4(x, tau, dt, substeps, km, m_p, i_p):
    """Advance the state x = [q, q̇] by dt with ``substeps`` classical RK4 steps, τ held."""
    n = x.shape[0] // 2
    h = dt / substeps
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    q = np.empty(n)
    qd = np.empty(n)
    y = x.copy()
    for _ in range(substeps):
        accel(y[:n], y[n:], tau, km, m_p, i_p, k1)
        for i in range(n):
            q[i] = y[i] + 0.5 * h * y[n + i]
            qd[i] = y[n + i] + 0.5 * h * k1[i]
        accel(q, qd, tau, km, m_p, i_p, k2)
        v2 = qd.copy()
        for i in range(n):
            q[i] = y[i] + 0.5 * h * v2[i]
            qd[i] = y[n + i] + 0.5 * h * k2[i]
        accel(q, qd, tau, km, m_p, i_p, k3)
        v3 = qd.copy()
        for i in range(n):
            q[i] = y[i] + h * v3[i]
            qd[i] = y[n + i] + h * k3[i]
        accel(q, qd, tau, km, m_p, i_p, k4)
        for i in range(n):
            v1 = y[n + i]
            y[i] += h / 6.0 * (v1 + 2.0 * v2[i] + 2.0 * v3[i] + qd[i])
            y[n + i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return y


@njit(cache=True)
def tip_position(q, km, out):
    """End-effector position (kinematics only): out[0:2] = r of the last link's tip."""
    n = q.shape[0]
    ox = 0.0
    oy = 0.0
    for i in range(km.link_off.shape[0]):
        th = 0.0
        for k in range(n):
            th += km.angle[i, k] * q[k]
        c = np.cos(th)
        s = np.sin(th)
        px = km.tip_zeta[i, 1]
        py = 0.0
        for j in range(km.link_nm[i]):
            py += q[km.link_off[i] + j] * km.tip_zeta[i, 2 + j]
        ox += c * px - s * py
        oy += s * px + c * py
    out[0] = ox
    out[1] = oy


@njit(cache=True)
def rollout(x0, taus, dt, substeps, km, m_p, i_p, stall, no_load, clamp, states, applied):
    """Many control periods in one call: τ_k clipped to the envelope at q̇(t_k) (as
    motor.clamp_torque), held over the period, RK4; states[0] = x0, states[k+1] after τ_k."""
    n = x0.shape[0] // 2
    nj = taus.shape[1]
    x = x0.copy()
    states[0] = x
    tau = np.empty(nj)
    for k in range(taus.shape[0]):
        for j in range(nj):
            t = taus[k, j]
            if clamp:
                k2 = stall[j] / no_load[j]
                lower = -stall[j] - k2 * x[n + j]
                upper = stall[j] - k2 * x[n + j]
                t = min(max(t, lower), upper)
            tau[j] = t
            applied[k, j] = t
        x = rk4(x, tau, dt, substeps, km, m_p, i_p)
        states[k + 1] = x
