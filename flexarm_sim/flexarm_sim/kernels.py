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

from . import jit_cache, motor

# The dynamics entry points use error_model='numpy': a diverged state (a zero pivot of M, an
# infinite joint speed in the motor limit) gives inf/NaN, which the callers report as a
# non-finite state (SimulationError), never a ZeroDivisionError from inside the kernel.

#: the envelope formula and the Coulomb law of :mod:`flexarm_sim.motor`, compiled for the kernels
torque_bounds = njit(cache=True, nogil=True, inline='always')(motor.torque_bounds)
coulomb_friction = njit(cache=True, nogil=True, inline='always')(motor.coulomb_friction)


@njit(cache=True, nogil=True, inline='always')
def clamped_torque(tau, qd, lim, j):
    """The torque motor j delivers for torque τ at joint speed q̇: τ clipped into
    [τ_L, τ_U] of :func:`torque_bounds` (as :func:`flexarm_sim.motor.clamp_torque`);
    ``lim`` a :class:`flexarm_sim.motor.MotorLimits`."""
    lower, upper = torque_bounds(qd, lim.k1[j], lim.k2[j], lim.torque_limit[j])
    return min(max(tau, lower), upper)


@njit(cache=True, nogil=True, inline='always')
def clamp_torques(tau, qd, lim, out, saturated):
    """out = :func:`clamped_torque` per joint; saturated[i] = out[i] != τ[i]."""
    for i in range(tau.shape[0]):
        v = clamped_torque(tau[i], qd[i], lim, i)
        out[i] = v
        saturated[i] = v != tau[i]


@njit(cache=True, nogil=True, inline='always')
def delivered_torque(command, qd, km, j):
    """The torque joint j's motor delivers for ``command`` at joint speed q̇: the command
    times km.motor.command_gain (1 for a torque command, Ktg for a current), clipped into
    the envelope when km.clamp[0] (the plant's motor; 0: no limit)."""
    tau = km.motor.command_gain[j] * command
    if km.clamp[0] != 0:
        tau = clamped_torque(tau, qd, km.motor, j)
    return tau


@njit(cache=True, nogil=True, inline='always')
def cholesky_factor(A):
    """Cholesky factor of the SPD matrix A in place: its lower triangle becomes L (A = L Lᵀ);
    only the lower triangle of A is read, the strict upper triangle is left as it was."""
    cholesky_factor_n(A, A.shape[0])


@njit(cache=True, nogil=True, inline='always')
def cholesky_factor_n(A, n):
    """:func:`cholesky_factor` of the leading n × n block (n = A.shape[0]; a caller that
    knows n at compile time, e.g. ``len(km.dims)``, gets the loops unrolled)."""
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= A[j, k] * A[j, k]
        d = np.sqrt(d)
        A[j, j] = d
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= A[i, k] * A[j, k]
            A[i, j] = v / d


@njit(cache=True, nogil=True, inline='always')
def cholesky_solve(L, b, x):
    """x = (L Lᵀ)⁻¹ b by forward and back substitution (L: the lower triangle of
    :func:`cholesky_factor`'s result); x may not alias b."""
    cholesky_solve_n(L, b, x, L.shape[0])


@njit(cache=True, nogil=True, inline='always')
def cholesky_solve_n(L, b, x, n):
    """:func:`cholesky_solve` with the size n given (as :func:`cholesky_factor_n`).

    Each step multiplies by the pivot's reciprocal: 1/L_ii depends on L alone, so the
    processor computes it ahead of the substitution chain (a multiply on the chain, not a
    divide)."""
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v * (1.0 / L[i, i])
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= L[k, i] * x[k]
        x[i] = v * (1.0 / L[i, i])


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
    cols: np.ndarray         # (L,) int: points of links <= i only move q[:cols[i]] (plant_columns)
    with_gravity: np.ndarray  # (1,) int: any(gravity != 0) (else no gravity points in seq_*)
    seq_start: np.ndarray    # (L+1,) int: link i's points in mass_bias order, seq_start[i]:seq_start[i+1]
    seq_zeta: np.ndarray     # (S, Z): its gravity points, then its tip (inertia points: link_xi)
    seq_w: np.ndarray        # (S,)
    seq_kind: np.ndarray     # (S,) int: 1 gravity point, 2 link tip, 3 payload
    link_xi: np.ndarray      # (L, Z, Z): Ξ_i = Σ w ζ ζᵀ over link i's inertia points (its moments)
    motor: motor.MotorLimits  # (nj,) arrays: the joints' motor envelopes and command gains
    clamp: np.ndarray        # (1,) int: 1 = the integrator limits the torque to the envelope at every stage
    coulomb: np.ndarray      # (nj,) Coulomb friction torque τ_c of each joint
    coulomb_v: np.ndarray    # (nj,) its regularisation speed v_c (τ_c tanh(q̇/v_c))
    with_coulomb: np.ndarray  # (1,) int: any(coulomb != 0) (else no friction term)
    dims: tuple              # (0,) * n: len(dims) = n as a compile-time constant (sizes the loops)
    joint_dims: tuple        # (0,) * n_joints: the joints' count as a compile-time constant


def plant_columns(angle, link_off, link_nm, n_dof: int) -> np.ndarray:
    """Per link i: 1 + the last column of q that can move a point of links ≤ i
    (the last link: n_dof, the payload uses the last tip's full Jacobian)."""
    link_off, link_nm = np.asarray(link_off), np.asarray(link_nm)
    n_links = link_off.shape[0]
    cols = np.empty(n_links, dtype=np.int64)
    m = 0
    for i in range(n_links):
        nz = np.nonzero(angle[i])[0]
        if nz.size:
            m = max(m, int(nz[-1]) + 1)
        if link_nm[i] > 0:
            m = max(m, int(link_off[i] + link_nm[i]))
        cols[i] = min(m, n_dof)
    if n_links:
        cols[-1] = n_dof
    return cols


def point_sequence(gp_start, gp_zeta, gp_w, tip_zeta, with_gravity=True):
    """(seq_start, seq_zeta, seq_w, seq_kind) of KernelModel: per link its gravity points (none
    when gravity is 0: they would add only ±0 to h and to the potential energy) and tip, then
    the payload slot, in the order _dynamics visits them (the inertia points enter through
    :func:`link_moments`)."""
    starts, zetas, ws, kinds = [0], [], [], []
    for i in range(tip_zeta.shape[0]):
        for p in range(gp_start[i], gp_start[i + 1] if with_gravity else gp_start[i]):
            zetas.append(gp_zeta[p]); ws.append(gp_w[p]); kinds.append(1)
        zetas.append(tip_zeta[i]); ws.append(0.0); kinds.append(2)
        if i == tip_zeta.shape[0] - 1:  # the payload (mass m_p at run time) at the last tip
            zetas.append(tip_zeta[i]); ws.append(0.0); kinds.append(3)
        starts.append(len(kinds))
    return (np.array(starts, dtype=np.int64),
            np.ascontiguousarray(np.array(zetas, dtype=float).reshape(len(kinds), tip_zeta.shape[1])),
            np.array(ws, dtype=float), np.array(kinds, dtype=np.int64))


def link_moments(pt_start, pt_zeta, pt_w) -> np.ndarray:
    """(L, Z, Z): Ξ_i = Σ_p w_p ζ_p ζ_pᵀ over the inertia points p of link i (KernelModel.link_xi)."""
    n_links, width = pt_start.shape[0] - 1, pt_zeta.shape[1]
    xi = np.zeros((n_links, width, width))
    for i in range(n_links):
        z, w = pt_zeta[pt_start[i]:pt_start[i + 1]], pt_w[pt_start[i]:pt_start[i + 1]]
        xi[i] = (z * w[:, None]).T @ z
    return xi


# The integrator's path (full=False) computes only what the RK4 step reads, with the
# same floating-point operations in the same order as the full path (full=True, the
# public mass_bias), so both give the same q̈ bit for bit:
#
# * only the lower triangle of M is formed (the Cholesky solve reads nothing else);
# * the potential energy is not accumulated;
# * a point on link i only touches the columns q[:cols[i]] that can move it: the
#   skipped Jacobian entries are ±0, so their products add ±0 to sums that start at
#   +0 and are unchanged by it (a sum started at +0 never becomes −0 under
#   round-to-nearest);
# * gravity points are left out when gravity is zero (they subtract w·(J·0) = ±0; in
#   both paths).
# numba compiles with fastmath off (no reassociation, no FMA contraction).


@njit(cache=True, nogil=True, inline='always')
def _add_point(M, h, J, a, w, nc, full):
    """h += w Jᵀ a, M += w Jᵀ J (full, else its lower triangle) over the columns < nc."""
    for i in range(nc):
        ji0 = w * J[0, i]
        ji1 = w * J[1, i]
        h[i] += ji0 * a[0] + ji1 * a[1]
        for k in range(nc if full else i + 1):
            M[i, k] += ji0 * J[0, k] + ji1 * J[1, k]


@njit(cache=True, nogil=True, inline='always')
def _add_link_inertia(ws, km, li, q, qd, c, s, om, full):
    """M += Σ_p w JᵀJ, h += Σ_p w Jᵀa over link li's inertia points at once, from their moments
    Ξ = Σ w ζζᵀ (km.link_xi; the lower triangle of M, both triangles when full).

    A point ζ = [z0, px, φ...] of the link is at r = z0 O + px u + py v (u = R e_x, v = R e_y,
    py = Σ_j q_j φ_j), so with w_p = px v − py u:
    J_k = z0 JO_k + A_k w_p (k < off, A = km.angle[li]), J_{off+j} = φ_j v (the link's own
    modes; JO and A vanish there), a = z0 aO − ω² (px u + py v) − 2 ω ẏ u. The sums over the
    points are then moments of Ξ: Σ w z0 w_p = Ξ01 v − P0 u (P0 = Σ w z0 py), Σ w |w_p|² =
    Ξ11 + Σ w py², Σ w φ_j w_p·v = Ξ1j, Σ w φ_j φ_k = Ξjk, ...
    """
    M, h, JO, aO, D = ws[0], ws[1], ws[3], ws[4], ws[5]  # D: scratch rows (J is rebuilt after)
    xi = km.link_xi[li]
    A = km.angle[li]
    off = km.link_off[li]
    nm = km.link_nm[li]
    nc = km.cols[li]
    nch = min(off, nc)  # the columns that move the link's frame (joints, modes of earlier links)
    ux, uy, vx, vy = c, s, -s, c
    va = vx * aO[0] + vy * aO[1]
    p0 = 0.0  # Σ w z0 py
    v0 = 0.0  # Σ w z0 ẏ
    pyy = 0.0  # Σ w py²
    pyv = 0.0  # Σ w py ẏ
    for j in range(nm):  # the own modes: h, and M against each other
        pm = 0.0  # Σ w φ_j py
        for jj in range(nm):
            pm += xi[2 + j, 2 + jj] * q[off + jj]
        p0 += xi[0, 2 + j] * q[off + j]
        v0 += xi[0, 2 + j] * qd[off + j]
        pyy += q[off + j] * pm
        pyv += qd[off + j] * pm
        h[off + j] += xi[0, 2 + j] * va - om * om * pm
        for jj in range(j + 1):
            M[off + j, off + jj] += xi[2 + j, 2 + jj]
            if full and jj < j:
                M[off + jj, off + j] += xi[2 + j, 2 + jj]
    wx = xi[0, 1] * vx - p0 * ux
    wy = xi[0, 1] * vy - p0 * uy
    qx = xi[0, 1] * ux + p0 * vx
    qy = xi[0, 1] * uy + p0 * vy
    sq = xi[1, 1] + pyy
    wa = wx * aO[0] + wy * aO[1] + 2.0 * om * pyv
    for k in range(nch):
        D[0, k] = JO[0, k] * wx + JO[1, k] * wy  # JO_k · W
        D[1, k] = JO[0, k] * vx + JO[1, k] * vy  # JO_k · v
    for i in range(nch):  # the frame columns: h, M against each other and against the own modes
        ai = A[i]
        ja = JO[0, i]
        jb = JO[1, i]
        h[i] += (xi[0, 0] * (ja * aO[0] + jb * aO[1]) - om * om * (ja * qx + jb * qy)
                 - 2.0 * om * v0 * (ja * ux + jb * uy) + ai * wa)
        for k in range(i + 1):
            m = xi[0, 0] * (ja * JO[0, k] + jb * JO[1, k]) + A[k] * D[0, i] + ai * D[0, k] + ai * A[k] * sq
            M[i, k] += m
            if full and k < i:
                M[k, i] += m
        for j in range(nm):
            m = xi[0, 2 + j] * D[1, i] + ai * xi[1, 2 + j]
            M[off + j, i] += m
            if full:
                M[i, off + j] += m


@njit(cache=True, nogil=True, inline='always')
def _dynamics(y, tau, dt, substeps, km, m_p, i_p, ws, out, full, accel_only):
    """The one implementation of the dynamics; ws = (M, h, O, JO, aO, J, a, r, kk, q, qd, v2, v3).

    full: M(q) (symmetric), h(q, q̇) of q = ws[9], q̇ = ws[10] into ws[0], ws[1];
    out[0:2] = tip position, out[2] = potential energy (the public mass_bias).
    accel_only: q̈ of q = ws[9], q̇ = ws[10] into kk[0] (forward dynamics).
    Else: advance y = [q, q̇] in place by dt, ``substeps`` classical RK4 steps, the
    command τ held; every stage applies :func:`delivered_torque` at its own q̇ (the motor
    limit holds at every instant, not only at the sample; no allocation).
    Coulomb friction τ_c tanh(q̇/v_c) of the joints enters h in every mode.

    Per link its inertia points enter at once through their moments (:func:`_add_link_inertia`:
    M += Σ w JᵀJ, h += Σ w Jᵀa), then the points (km.seq_*) are visited in order: gravity
    points (kind 1: h −= w Jᵀg), the link tip (kind 2: the next link's origin); after the
    last tip the payload (kind 3: M += w JᵀJ, h += w Jᵀa and kind 1 with w = m_p at the tip).
    """
    M, h, O, JO, aO, J, a, r, kk, q, qd, v2, v3 = ws
    n = len(km.dims)  # = q.shape[0], known at compile time
    n_links = km.link_off.shape[0]
    hs = dt / substeps
    once = full or accel_only
    mo = km.motor  # the motors' constants as locals (read in the stage loop: ~2x faster than via km)
    gain, k1, k2, cap = mo.command_gain, mo.k1, mo.k2, mo.torque_limit
    clamp = km.clamp[0] != 0
    for _ in range(1 if once else substeps):
        if not once:
            for i in range(n):
                q[i] = y[i]
                qd[i] = y[n + i]
        for st in range(1 if once else 4):
            # ---- M(q) (full, else its lower triangle) and h(q, q̇)
            for i in range(n):
                h[i] = 0.0
                for k in range(n if full else i + 1):
                    M[i, k] = 0.0
                JO[0, i] = 0.0
                JO[1, i] = 0.0
            O[0] = 0.0
            O[1] = 0.0
            aO[0] = 0.0
            aO[1] = 0.0
            g = km.gravity
            gravity = full or km.with_gravity[0] != 0
            potential = 0.0
            nc = n
            for li in range(n_links):
                th = 0.0
                om = 0.0
                for k in range(n):
                    th += km.angle[li, k] * q[k]
                    om += km.angle[li, k] * qd[k]
                c = np.cos(th)
                s = np.sin(th)
                off = km.link_off[li]
                nm = km.link_nm[li]
                nc = n if full else km.cols[li]
                _add_link_inertia(ws, km, li, q, qd, c, s, om, full)
                for p in range(km.seq_start[li], km.seq_start[li + 1]):
                    kind = km.seq_kind[p]
                    zeta = km.seq_zeta[p]
                    w = km.seq_w[p]
                    if kind == 1 and not gravity:
                        continue
                    if kind == 3:  # the payload: J, a, r still hold the last tip
                        if not m_p > 0.0:
                            continue
                        w = m_p
                    else:
                        # position r, Jacobian J (columns < nc) and J̇q̇ = a of the point ζ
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
                        for k in range(nc):  # ∂(R p)/∂θ = R S p = [−(R p)_y, (R p)_x]
                            J[0, k] = z0 * JO[0, k] - rpy * km.angle[li, k]
                            J[1, k] = z0 * JO[1, k] + rpx * km.angle[li, k]
                        for j in range(nm):  # ∂(R p)/∂q_ij = R e_y φ_j
                            J[0, off + j] += -s * zeta[2 + j]
                            J[1, off + j] += c * zeta[2 + j]
                        # a = ζ0 a_O − ω² R p + 2 ω R S ṗ, with ṗ = [0, ẇ]
                        a[0] = z0 * aO[0] - om * om * rpx - 2.0 * om * c * vy
                        a[1] = z0 * aO[1] - om * om * rpy - 2.0 * om * s * vy
                    if kind == 3:  # h += w Jᵀ a, M += w Jᵀ J (the last link: nc = n, the loops unrolled)
                        _add_point(M, h, J, a, w, n, full)
                    if kind == 1 or kind == 3:  # V −= w g·r, h −= w Jᵀ g
                        if full:
                            potential -= w * (g[0] * r[0] + g[1] * r[1])
                        if gravity:
                            for k in range(nc):
                                h[k] -= w * (J[0, k] * g[0] + J[1, k] * g[1])
                    elif kind == 2:
                        O[0] = r[0]
                        O[1] = r[1]
                        for k in range(nc):
                            JO[0, k] = J[0, k]
                            JO[1, k] = J[1, k]
                        aO[0] = a[0]
                        aO[1] = a[1]
            for ri in range(km.rot_inertia.shape[0]):
                for i in range(n):
                    for k in range(n if full else i + 1):
                        M[i, k] += km.rot_inertia[ri] * km.rot_omega[ri, i] * km.rot_omega[ri, k]
            if i_p > 0.0:
                for i in range(n):
                    for k in range(n if full else i + 1):
                        M[i, k] += i_p * km.payload_omega[i] * km.payload_omega[k]
            for i in range(n):
                acc = 0.0
                for k in range(n):
                    acc += km.stiffness[i, k] * q[k] + km.damping[i, k] * qd[k]
                    if full:
                        potential += 0.5 * q[i] * km.stiffness[i, k] * q[k]
                h[i] += acc
            if km.with_coulomb[0] != 0:  # h_i += τ_c tanh(q̇_i / v_c) on the joint coordinates
                for i in range(km.coulomb.shape[0]):
                    h[i] += coulomb_friction(qd[i], km.coulomb[i], km.coulomb_v[i])
            if full:
                out[0] = r[0]
                out[1] = r[1]
                out[2] = potential
                return
            # ---- q̈ = M⁻¹ (τ − h): Cholesky of the lower triangle of M (in place), kk[st] = q̈
            for i in range(n):
                h[i] = -h[i]
            if accel_only:  # forward dynamics: τ acts as given
                for i in range(tau.shape[0]):
                    h[i] += tau[i]
            else:  # the motors: command → torque, limited at this stage's joint speed
                for i in range(tau.shape[0]):  # as delivered_torque
                    t = gain[i] * tau[i]
                    if clamp:
                        lower, upper = torque_bounds(qd[i], k1[i], k2[i], cap[i])
                        t = min(max(t, lower), upper)
                    h[i] += t
            cholesky_factor_n(M, n)
            cholesky_solve_n(M, h, kk[st], n)
            if accel_only:
                return
            # ---- the RK4 stage update
            if st == 0:
                for i in range(n):
                    q[i] = y[i] + 0.5 * hs * y[n + i]
                    qd[i] = y[n + i] + 0.5 * hs * kk[0, i]
            elif st == 1:
                for i in range(n):
                    v2[i] = qd[i]
                for i in range(n):
                    q[i] = y[i] + 0.5 * hs * v2[i]
                    qd[i] = y[n + i] + 0.5 * hs * kk[1, i]
            elif st == 2:
                for i in range(n):
                    v3[i] = qd[i]
                for i in range(n):
                    q[i] = y[i] + hs * v3[i]
                    qd[i] = y[n + i] + hs * kk[2, i]
            else:
                for i in range(n):
                    v1 = y[n + i]
                    y[i] += hs / 6.0 * (v1 + 2.0 * v2[i] + 2.0 * v3[i] + qd[i])
                    y[n + i] += hs / 6.0 * (kk[0, i] + 2.0 * kk[1, i] + 2.0 * kk[2, i] + kk[3, i])


@njit(cache=True, nogil=True, error_model='numpy', **jit_cache.NO_RUNTIME)
def mass_bias(q, qd, km, m_p, i_p, M, h, out):
    """Fill M(q) and h(q, q̇); out[0:2] = tip position, out[2] = potential energy. The pass runs
    on work arrays of its own (:func:`workspace`, where the compiler knows that nothing aliases
    them), and M, h are copied out."""
    ws = workspace(km.dims)
    _own_state(ws, q, qd)
    _dynamics(ws[9], ws[9], 1.0, 1, km, m_p, i_p, ws, out, True, False)
    for i in range(q.shape[0]):
        h[i] = ws[1][i]
        for k in range(q.shape[0]):
            M[i, k] = ws[0][i, k]


@njit(cache=True, nogil=True, inline='always')
def _own_state(ws, q, qd):
    """The pass's q, q̇ (ws[9], ws[10]) ← q, q̇."""
    for i in range(q.shape[0]):
        ws[9][i] = q[i]
        ws[10][i] = qd[i]


@njit(cache=True, nogil=True, inline='always')
def workspace(dims):
    """Work arrays (M, h, O, JO, aO, J, a, r, kk, q, qd, v2, v3) of the dynamics pass for
    n = len(dims) coordinates (``km.dims``), on the stack of the compiled function this is
    inlined into (``jit_cache.stack_array``: no allocation, no reference counts, and the
    compiler sees that they alias nothing). They live until that function returns."""
    stack = jit_cache.stack_array
    return (stack(dims, "n,n"), stack(dims, "n"), stack(dims, "2"), stack(dims, "2,n"), stack(dims, "2"),
            stack(dims, "2,n"), stack(dims, "2"), stack(dims, "2"), stack(dims, "4,n"), stack(dims, "n"),
            stack(dims, "n"), stack(dims, "n"), stack(dims, "n"))


@njit(cache=True, nogil=True, error_model='numpy', **jit_cache.NO_RUNTIME)
def accel(q, qd, tau, km, m_p, i_p, qdd):
    """Forward dynamics: q̈ = M⁻¹ (B τ − h), τ acting on the joint coordinates."""
    ws = workspace(km.dims)
    _own_state(ws, q, qd)
    _dynamics(ws[9], tau, 1.0, 1, km, m_p, i_p, ws, ws[2], False, True)
    for i in range(q.shape[0]):
        qdd[i] = ws[8][0, i]


@njit(cache=True, nogil=True, error_model='numpy', **jit_cache.NO_RUNTIME)
def rk4_step(y, tau, dt, substeps, km, m_p, i_p):
    """Advance the state y = [q, q̇] in place by dt with ``substeps`` classical RK4
    steps, τ held. The work arrays are this call's own, on its stack (:func:`workspace`): a
    workspace passed in from outside could alias y or τ as far as the compiler knows, which
    keeps it from holding values in registers across the stores of the pass."""
    ws = workspace(km.dims)
    _dynamics(y, tau, dt, substeps, km, m_p, i_p, ws, ws[2], False, False)


#: what :func:`step_period` returns
STEP_OK, STEP_BAD_COMMAND, STEP_BAD_STATE = 0, 1, 2


@njit(cache=True, nogil=True, inline='always', error_model='numpy', **jit_cache.NO_RUNTIME)
def step_period(x, command, dt, substeps, km, m_p, i_p, y, applied):
    """One control period of the plant under a held command (``Simulator.step`` and the
    in-process closed loop): a non-finite command → STEP_BAD_COMMAND, nothing done; else
    applied ← the torque at the sample (:func:`sample_torques`), y ← x advanced by dt
    (:func:`rk4_step`), and STEP_BAD_STATE if y is not finite, else STEP_OK."""
    for i in range(command.shape[0]):
        if not np.isfinite(command[i]):
            return STEP_BAD_COMMAND
    sample_torques(x, command, km, applied)
    for i in range(x.shape[0]):
        y[i] = x[i]
    rk4_step(y, command, dt, substeps, km, m_p, i_p)
    for i in range(y.shape[0]):
        if not np.isfinite(y[i]):
            return STEP_BAD_STATE
    return STEP_OK


@njit(cache=True, nogil=True)
def periods(x, command, dt, substeps, km, m_p, i_p, y, applied, tip, status):
    """:func:`step_period` once per ``next()``, a generator: before each ``next()`` the caller
    writes the command; status[0] ← step_period's status, and after a good period x ← the new
    state and tip ← its :func:`tip_position` (else x is left as it was). The arguments are typed
    and unboxed once, when the generator is made: for the kernel model's many arrays that costs
    about as much as the period's integration at every call from Python."""
    n = x.shape[0] // 2
    while True:
        status[0] = step_period(x, command, dt, substeps, km, m_p, i_p, y, applied)
        if status[0] == STEP_OK:
            for i in range(x.shape[0]):
                x[i] = y[i]
            tip_position(x[:n], km, tip)
        yield True


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def tip_position(q, km, out):
    """End-effector position (kinematics only): out[0:2] = r of the last link's tip, as
    ``mass_bias`` computes it (the tip chain r = ζ0 O + R p only)."""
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
        z0 = km.tip_zeta[i, 0]
        ox = z0 * ox + (c * px - s * py)
        oy = z0 * oy + (s * px + c * py)
    out[0] = ox
    out[1] = oy


@njit(cache=True, nogil=True, inline='always')
def sample_torques(x, command, km, applied):
    """applied ← :func:`delivered_torque` of each joint at the joint speeds of state x (the
    torque at the start of a control period, what the plant reports)."""
    n = x.shape[0] // 2
    for j in range(command.shape[0]):
        applied[j] = delivered_torque(command[j], x[n + j], km, j)


@njit(cache=True, nogil=True, error_model='numpy')
def rollout(x0, commands, dt, substeps, km, m_p, i_p, states, applied):
    """Many control periods in one call: command k held over period k, RK4 with the motor
    limit at every stage (:func:`delivered_torque`); states[0] = x0, states[k+1] after
    command k; applied[k] = the torque at the start of period k (:func:`sample_torques`)."""
    x = x0.copy()
    states[0] = x
    for k in range(commands.shape[0]):
        sample_torques(x, commands[k], km, applied[k])
        rk4_step(x, commands[k], dt, substeps, km, m_p, i_p)
        states[k + 1] = x


jit_cache.refresh_on_change(__name__, depends_on=(motor, jit_cache))  # jit_cache: stack_array
