"""The slow (quasi-static flexible) model along a reference: f̄(t), q_d(t) and τ_ff(t).

Offline part of the tip-tracking controller (Siciliano & Book's composite control, slow
subsystem; MLCC paper eq. 2 with q̈_f = 0 and q̇_f = 0). With the plant partitioned as in
:mod:`flexarm_control.nominal`, the flexible rows of eq. 2 (II) with the modal acceleration
and rate neglected define the quasi-static modal amplitudes f̄ along a joint motion q(t)::

    M_fr(q, f̄) q̈ + h_f(q, f̄, q̇, 0) = 0                      (solved for f̄ at every sample)

h_f holds the elastic force K_ff f̄, so the equation is solved by the chord iteration
f̄ ← f̄ − K_ff⁻¹ (M_fr q̈ + h_f) (the remaining f̄-dependence, centrifugal and payload terms,
is small beside K_ff). The deflection-compensated joint reference q_d(t) puts the
*deflected* tip of (q_d, f̄) on the rigid reference's tip path p*(t) = FK(q_ref(t)): the
deflected tip is a rigid chain with deflection-dependent lengths and angle offsets
(:func:`deflected_chain`, the tip kinematics of ``kernels.tip_position``, Yao 1993 eq. 21),
solved by damped Gauss–Newton on :func:`flexarm_sim.kinematics.planar_fk`. Along the
reference f̄ is evaluated at the configuration q_d with the reference's rates and
accelerations (q̇_ref, q̈_ref: the difference q̈_d − q̈_ref is of the order of f̄̈, which the
slow model neglects; feeding q̈_d back would differentiate f̄ twice per alternation and
diverge at the reference's jerk steps); f̄ and q_d alternate ``iterations`` times. The slow
part's torque is eq. 2 (I) on (q_d, f̄)::

    τ_ff = M_rr q̈_d + M_rf f̄̈ + h_r(q_d, f̄, q̇_d, f̄̇)

with q̇_d, q̈_d, f̄̇, f̄̈ by second-order finite differences on the control grid (zero where
the reference is at rest after its motion). All dynamics come from
``flexarm_sim.kernels.mass_bias`` (the plant's own kernel).

:func:`quasi_static_modes` is the public f̄ for a payload m along any joint motion;
:func:`slow_reference` the whole offline computation, cached per (arm, payload, reference,
grid); :func:`modal_trajectory` its f̄(t; m) as a function of m (what a payload identifier
precomputes on a payload grid).
"""

from __future__ import annotations

import hashlib
from collections import OrderedDict
from typing import NamedTuple

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, jit_cache, kernels
from flexarm_sim.kinematics import planar_fk

#: iterations of the chord solve of f̄ per sample, and its convergence tolerance (m)
MODE_ITERATIONS, MODE_TOL = 50, 1e-15
#: Gauss–Newton iterations on q_d, and the tip tolerance (m)
TIP_ITERATIONS, TIP_TOL = 100, 1e-13
#: Levenberg–Marquardt damping (m², against JᵀJ) and the largest joint step of one iteration (rad)
_DAMPING, _MAX_STEP = 1e-14, 0.05


class SlowReference(NamedTuple):
    """The tip-tracking reference on the control grid (one row per sample, rows t_k = k dt)."""
    q: np.ndarray        # (k, nj) deflection-compensated joint reference q_d
    qd: np.ndarray       # (k, nj) q̇_d
    qdd: np.ndarray      # (k, nj) q̈_d
    f: np.ndarray        # (k, nf) quasi-static modal amplitudes f̄
    fd: np.ndarray       # (k, nf) f̄̇
    fdd: np.ndarray      # (k, nf) f̄̈
    tau_ff: np.ndarray   # (k, nj) slow-model torque τ_ff
    Mrr: np.ndarray      # (k, nj, nj) M_rr(q_d, f̄): the joint loop's scaling
    tip_target: np.ndarray  # (k, 2) the rigid reference's tip p*


@njit(cache=True, nogil=True)
def _modes_at(model, q_r, qd_r, qdd_r, Lk, f, ws, tol, max_iter):
    """f ← the root of M_fr q̈ + h_f(q, f, q̇, 0) (chord iteration with K_ff = Lk Lkᵀ).

    model = (km, m_p, i_p), ws = (M, h, out3, q, qd) scratch. Starts from the given f;
    returns the residual norm at the returned f."""
    km, m_p, i_p = model
    M, h, out3, q, qd = ws
    nj = q_r.shape[0]
    nf = f.shape[0]
    r = np.empty(nf)
    dx = np.empty(nf)
    res = 0.0
    converged = False
    for it in range(max_iter + 1):
        for i in range(nj):
            q[i] = q_r[i]
            qd[i] = qd_r[i]
        for i in range(nf):
            q[nj + i] = f[i]
            qd[nj + i] = 0.0
        kernels.mass_bias(q, qd, km, m_p, i_p, M, h, out3)
        res = 0.0
        for i in range(nf):
            acc = h[nj + i]
            for j in range(nj):
                acc += M[nj + i, j] * qdd_r[j]
            r[i] = acc
            res += acc * acc
        if converged or it == max_iter:
            break
        kernels.cholesky_solve(Lk, r, dx)
        step = 0.0
        for i in range(nf):
            f[i] -= dx[i]
            step = max(step, abs(dx[i]))
        converged = step <= tol
    return np.sqrt(res)


@njit(cache=True, nogil=True)
def _modes_along(km, m_p, i_p, Q, QD, QDD, F, RES, tol, max_iter):
    """F[k] = f̄ at every row k of (Q, QD, QDD), warm-started from the previous row."""
    nj = Q.shape[1]
    nf = F.shape[1]
    n = nj + nf
    Lk = np.empty((nf, nf))
    for i in range(nf):
        for j in range(nf):
            Lk[i, j] = km.stiffness[nj + i, nj + j]
    kernels.cholesky_factor(Lk)
    ws = (np.empty((n, n)), np.empty(n), np.empty(3), np.empty(n), np.empty(n))
    f = np.zeros(nf)
    for k in range(Q.shape[0]):
        RES[k] = _modes_at((km, m_p, i_p), Q[k], QD[k], QDD[k], Lk, f, ws, tol, max_iter)
        for i in range(nf):
            F[k, i] = f[i]


@njit(cache=True, nogil=True)
def _slow_torques(km, m_p, i_p, Q, QD, QDD, F, FD, FDD, TAU, MRR):
    """TAU[k] = M_rr q̈_d + M_rf f̄̈ + h_r at (q_d, f̄, q̇_d, f̄̇); MRR[k] = M_rr."""
    nj = Q.shape[1]
    nf = F.shape[1]
    n = nj + nf
    M, h, out3, q, qd = np.empty((n, n)), np.empty(n), np.empty(3), np.empty(n), np.empty(n)
    for k in range(Q.shape[0]):
        for i in range(nj):
            q[i] = Q[k, i]
            qd[i] = QD[k, i]
        for i in range(nf):
            q[nj + i] = F[k, i]
            qd[nj + i] = FD[k, i]
        kernels.mass_bias(q, qd, km, m_p, i_p, M, h, out3)
        for i in range(nj):
            acc = h[i]
            for j in range(nj):
                acc += M[i, j] * QDD[k, j]
                MRR[k, i, j] = M[i, j]
            for j in range(nf):
                acc += M[i, nj + j] * FDD[k, j]
            TAU[k, i] = acc


jit_cache.refresh_on_change(__name__, depends_on=(kernels,))


def _payload(arm: FlexibleArm, payload):
    return (float(arm.payload_mass if payload is None else payload), float(arm.payload_inertia))


def quasi_static_modes(arm: FlexibleArm, q, qd, qdd, payload=None, *, return_residual=False):
    """f̄ with M_fr q̈ + h_f(q, f̄, q̇, 0) = 0 at every row of the joint motion (q, q̇, q̈).

    ``arm``: the model (its modes per link define f̄); ``payload``: its payload mass m
    (default the arm's own), so f̄(t; m) on a payload grid is one call per m. Rows are
    (k, n_joints) arrays; returns (k, n_modes) (and the per-row residual norms).
    """
    q, qd, qdd = (np.ascontiguousarray(np.atleast_2d(a), dtype=float) for a in (q, qd, qdd))
    if not (q.shape == qd.shape == qdd.shape and q.shape[1] == arm.n_joints):
        raise ValueError(f"q, qd, qdd must be (k, {arm.n_joints}) arrays, got {q.shape}, {qd.shape}, {qdd.shape}")
    F = np.zeros((q.shape[0], arm.n_modes))
    res = np.zeros(q.shape[0])
    if arm.n_modes:
        m_p, i_p = _payload(arm, payload)
        _modes_along(arm.kernel_model, m_p, i_p, q, qd, qdd, F, res, MODE_TOL, MODE_ITERATIONS)
    return (F, res) if return_residual else F


def deflected_chain(arm: FlexibleArm, f):
    """The deflected arm as a rigid chain: (lengths ℓ, angle offsets c), rows (k, n_joints).

    Link i's deflected tip is at R(θ_i)[L_i, w_i(L_i)] from its origin, and link i+1 is
    rotated by the tip slope α_i (``kernels.tip_position``), so the deflected tip is the rigid
    tip (:func:`flexarm_sim.kinematics.planar_fk`) of lengths ℓ_i = |(L_i, w_i(L_i))| at the
    relative angles q_i + c_i, c_i = γ_i − γ_{i−1} + α_{i−1}, γ_i = atan2(w_i(L_i), L_i).
    """
    f = np.atleast_2d(np.asarray(f, dtype=float))
    L = np.array([lp.length for lp in arm.params.links])
    w, alpha = np.zeros((f.shape[0], arm.n_joints)), np.zeros((f.shape[0], arm.n_joints))
    off = 0
    for i, link in enumerate(arm.links):
        fi = f[:, off:off + link.n_modes]
        w[:, i], alpha[:, i] = fi @ np.asarray(link.tip_value), fi @ np.asarray(link.tip_slope)
        off += link.n_modes
    gamma = np.arctan2(w, L)
    c = gamma.copy()
    c[:, 1:] += alpha[:, :-1] - gamma[:, :-1]
    return np.hypot(L, w), c


def _chain_jacobian(lengths, phi):
    """∂planar_fk/∂φ, rows (k, 2, n): column j = Σ_{i≥j} ℓ_i (−sin Φ_i, cos Φ_i), Φ = cumsum φ."""
    Phi = np.cumsum(phi, axis=1)
    lx, ly = lengths * np.cos(Phi), lengths * np.sin(Phi)
    sx, sy = np.cumsum(lx[:, ::-1], axis=1)[:, ::-1], np.cumsum(ly[:, ::-1], axis=1)[:, ::-1]
    return np.stack([-sy, sx], axis=1)


def compensated_joints(arm: FlexibleArm, tip_target, f, q_guess):
    """(q_d, worst residual in m): joint angles whose deflected tip with modes f is on
    ``tip_target`` (rows (k, 2), (k, n_modes), (k, n_joints)).

    The deflected tip is the rigid tip of :func:`deflected_chain`; from φ = ``q_guess`` (the
    rigid reference: exact when ℓ = L, e.g. pinned–pinned modes) damped Gauss–Newton steps
    on :func:`flexarm_sim.kinematics.planar_fk` solve for φ, and q_d = φ − c. For a redundant
    arm the damping picks the small-step solution, for one link the least-squares one.
    """
    lengths, c = deflected_chain(arm, f)
    target = np.asarray(tip_target, dtype=float)
    phi = np.array(q_guess, dtype=float, ndmin=2)
    nj = phi.shape[1]
    res = np.zeros(phi.shape[0])
    for _ in range(TIP_ITERATIONS + 1):
        r = target - planar_fk(phi, lengths)
        res = np.hypot(r[:, 0], r[:, 1])
        todo = res > TIP_TOL
        if not todo.any():
            break
        J = _chain_jacobian(lengths[todo], phi[todo])
        A = np.einsum("kai,kaj->kij", J, J) + _DAMPING * np.eye(nj)
        dq = np.linalg.solve(A, np.einsum("kai,ka->ki", J, r[todo])[..., None])[..., 0]
        big = np.max(np.abs(dq), axis=1, keepdims=True)
        phi[todo] += dq * np.minimum(1.0, _MAX_STEP / np.maximum(big, 1e-300))
    return np.ascontiguousarray(phi - c), float(res.max(initial=0.0))


def _derivatives(x, dt, rest):
    """(ẋ, ẍ) by second-order finite differences on the grid; zero on rows where ``rest``."""
    if x.shape[0] < 3:
        return np.zeros_like(x), np.zeros_like(x)
    xd = np.gradient(x, dt, axis=0, edge_order=2)
    xdd = np.gradient(xd, dt, axis=0, edge_order=2)
    xd[rest] = 0.0
    xdd[rest] = 0.0
    return np.ascontiguousarray(xd), np.ascontiguousarray(xdd)


def _compute(arm, ref, dt, iterations, payload, rest):
    q_ref, qd_ref, qdd_ref = ref
    rows = q_ref.shape[0]
    target = planar_fk(q_ref, [lp.length for lp in arm.params.links])
    q = q_ref.copy()
    f = np.zeros((rows, arm.n_modes))
    for _ in range(max(1, int(iterations))):
        f = quasi_static_modes(arm, q, qd_ref, qdd_ref, payload)
        q, _ = compensated_joints(arm, target, f, q_ref)
    qd, qdd = _derivatives(q, dt, rest)
    fd, fdd = _derivatives(f, dt, rest)
    nj = arm.n_joints
    tau, Mrr = np.empty((rows, nj)), np.empty((rows, nj, nj))
    m_p, i_p = _payload(arm, payload)
    _slow_torques(arm.kernel_model, m_p, i_p, q, qd, qdd, f, fd, fdd, tau, Mrr)
    return SlowReference(q, qd, qdd, f, fd, fdd, tau, Mrr, target)


_CACHE: "OrderedDict[str, SlowReference]" = OrderedDict()
_CACHE_SIZE = 64


def slow_reference(arm: FlexibleArm, trajectory, control_period, rows, iterations=3,
                   payload=None) -> SlowReference:
    """The :class:`SlowReference` of ``trajectory`` on rows t_k = k·control_period, k < rows.

    ``iterations`` alternations of f̄ (along the current q_d) and q_d (tip on the path with
    that f̄), starting from q_d = q_ref. Cached per (arm parameters, payload, sampled
    reference, grid, iterations): a repeated call returns the same arrays (read-only).
    """
    dt, rows = float(control_period), int(rows)
    t = np.arange(rows) * dt
    ref = tuple(np.ascontiguousarray(a, dtype=float) for a in trajectory.sample(t))
    m = _payload(arm, payload)[0]
    h = hashlib.sha1(repr((arm.params, m, dt, rows, int(iterations), trajectory.duration)).encode())
    for a in ref:
        h.update(a.tobytes())
    key = h.hexdigest()
    if key in _CACHE:
        _CACHE.move_to_end(key)
        return _CACHE[key]
    out = _compute(arm, ref, dt, iterations, m, t > trajectory.duration)
    for a in out:
        a.setflags(write=False)
    _CACHE[key] = out
    while len(_CACHE) > _CACHE_SIZE:
        _CACHE.popitem(last=False)
    return out


def modal_trajectory(arm: FlexibleArm, trajectory, control_period, rows, iterations=3):
    """The function m ↦ f̄(t_k; m), k < rows, of :func:`slow_reference` (the f̄ the tip-tracking
    controller built for payload m uses): a payload identifier's templates on a payload grid."""
    return lambda m: slow_reference(arm, trajectory, control_period, rows, iterations, payload=float(m)).f
