"""The arm dynamics generic in dtype, for symbolic (CasADi) evaluation.

:func:`mass_bias_np` is the same formulation as the numba kernel
:func:`flexarm_sim.kernels.mass_bias` (MLCC paper eq. 2, assumed modes) written with numpy
operations only, so it runs on float, complex and object arrays; on object arrays of CasADi
symbols it gives M(q) and h(q, q̇) as expressions (:func:`symbolic_mass_bias`), whose exact
derivatives the optimal-control planner uses (Robotica 2009 eq. 11-12). The test suite checks
it against the kernel.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from .motor import coulomb_friction


def mass_bias_np(km, m_p, i_p, q, qd):
    """M(q), h(q, q̇) for a batch: q, q̇ of shape (n, *batch), of any float, complex or
    object (CasADi symbols) dtype.

    Same formulation and arrays as :func:`flexarm_sim.kernels.mass_bias`; returns
    ``M`` of shape (*batch, n, n) and ``h`` of shape (*batch, n).
    """
    q = np.asarray(q)
    qd = np.asarray(qd)
    n = q.shape[0]
    batch = np.broadcast_shapes(q.shape[1:], qd.shape[1:])
    q = np.broadcast_to(q, (n,) + batch)
    qd = np.broadcast_to(qd, (n,) + batch)
    dt = np.result_type(q.dtype, qd.dtype, float)
    M = np.zeros(batch + (n, n), dt)
    h = np.zeros(batch + (n,), dt)
    O = np.zeros((2,) + batch, dt)
    JO = np.zeros((2, n) + batch, dt)
    aO = np.zeros((2,) + batch, dt)
    ex = (slice(None),) + (None,) * len(batch)
    grav = np.asarray(km.gravity, float)
    J = a = r = None

    def point(zeta, c, s, om, off, nm, row):
        px = zeta[1]
        py = sum(q[off + j] * zeta[2 + j] for j in range(nm)) if nm else 0.0
        vy = sum(qd[off + j] * zeta[2 + j] for j in range(nm)) if nm else 0.0
        z0 = zeta[0]
        rpx = c * px - s * py
        rpy = s * px + c * py
        r_ = np.stack([z0 * O[0] + rpx, z0 * O[1] + rpy])
        J0 = z0 * JO[0] - rpy[None] * row[ex]
        J1 = z0 * JO[1] + rpx[None] * row[ex]
        if nm:
            J0 = J0.copy()
            J1 = J1.copy()
            for j in range(nm):
                J0[off + j] = J0[off + j] - s * zeta[2 + j]
                J1[off + j] = J1[off + j] + c * zeta[2 + j]
        a0 = z0 * aO[0] - om * om * rpx - 2.0 * om * c * vy
        a1 = z0 * aO[1] - om * om * rpy - 2.0 * om * s * vy
        return np.stack([J0, J1]), np.stack([a0, a1]), r_

    def accumulate(w, J_, a_):
        nonlocal M, h
        h = h + w * np.moveaxis(J_[0] * a_[0][None] + J_[1] * a_[1][None], 0, -1)
        Jm = np.moveaxis(J_, 1, -1)  # (2, *batch, n)
        M = M + w * (Jm[0][..., :, None] * Jm[0][..., None, :] + Jm[1][..., :, None] * Jm[1][..., None, :])

    for i in range(km.link_off.shape[0]):
        row = np.asarray(km.angle[i], float)
        th = np.tensordot(row, q, axes=(0, 0))
        om = np.tensordot(row, qd, axes=(0, 0))
        c, s = np.cos(th), np.sin(th)
        off, nm = int(km.link_off[i]), int(km.link_nm[i])
        for p in range(km.pt_start[i], km.pt_start[i + 1]):
            J_, a_, _ = point(km.pt_zeta[p], c, s, om, off, nm, row)
            accumulate(km.pt_w[p], J_, a_)
        for p in range(km.gp_start[i], km.gp_start[i + 1]):
            if grav[0] == 0.0 and grav[1] == 0.0:
                continue
            J_, _, _ = point(km.gp_zeta[p], c, s, om, off, nm, row)
            h = h - km.gp_w[p] * np.moveaxis(J_[0] * grav[0] + J_[1] * grav[1], 0, -1)
        J, a, r = point(km.tip_zeta[i], c, s, om, off, nm, row)
        O, JO, aO = r, J, a
    if m_p > 0.0:
        accumulate(m_p, J, a)
        h = h - m_p * np.moveaxis(J[0] * grav[0] + J[1] * grav[1], 0, -1)
    for ri in range(km.rot_inertia.shape[0]):
        w_ = km.rot_omega[ri]
        M = M + km.rot_inertia[ri] * np.outer(w_, w_)
    if i_p > 0.0:
        M = M + i_p * np.outer(km.payload_omega, km.payload_omega)
    h = h + np.moveaxis(np.tensordot(km.stiffness, q, axes=(1, 0))
                        + np.tensordot(km.damping, qd, axes=(1, 0)), 0, -1)
    if km.with_coulomb[0] != 0:  # the joints' Coulomb friction, as the kernel
        nj = km.coulomb.shape[0]
        friction = np.zeros((n,) + batch, dt)
        friction[:nj] = coulomb_friction(qd[:nj], km.coulomb[ex], km.coulomb_v[ex])
        h = h + np.moveaxis(friction, 0, -1)
    return M, h


def symbolic_mass_bias(km, m_p, i_p, q, v):
    """M(q), h(q, q̇) as CasADi SX matrices from :func:`mass_bias_np` evaluated on object arrays
    of the symbols ``q``, ``v`` (SX column vectors)."""
    column = lambda x: np.array([[x[i]] for i in range(x.shape[0])], dtype=object)  # noqa: E731
    M, h = mass_bias_np(km, m_p, i_p, column(q), column(v))
    return (ca.vertcat(*[ca.horzcat(*[ca.SX(e) for e in row]) for row in M[0]]),
            ca.vertcat(*[ca.SX(e) for e in h[0]]))


def symbolic_cholesky_solve(M, B):
    """M⁻¹B for a symmetric positive definite SX matrix M (Cholesky; fewer operations, and a
    smaller derivative graph, than CasADi's generic symbolic QR)."""
    n = M.shape[0]
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        L[j][j] = ca.sqrt(M[j, j] - sum(L[j][k] ** 2 for k in range(j)))
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum(L[i][k] * L[j][k] for k in range(j))) / L[j][j]
    columns = []
    for c in range(B.shape[1]):
        z = []
        for i in range(n):
            z.append((B[i, c] - sum(L[i][k] * z[k] for k in range(i))) / L[i][i])
        x = [None] * n
        for i in reversed(range(n)):
            x[i] = (z[i] - sum(L[k][i] * x[k] for k in range(i + 1, n))) / L[i][i]
        columns.append(ca.vertcat(*x))
    return ca.horzcat(*columns)
