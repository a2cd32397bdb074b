"""The controller's nominal model: M̂, N̂ of the rigid part (MLCC paper eq. 4, 22–25).

Plant, eq. 2::

    (I)  M_rr q̈_r + M_rf q̈_f + N_r = u
    (II) M_fr q̈_r + M_ff q̈_f + N_f = 0

N = Coriolis/centrifugal + K q + gravity + damping. From (II),
``q̈_f = −M_ff⁻¹ (M_fr q̈_r + N_f)`` (eq. 3 corrected; the extracted eq. 3, 4 have
sign typos); into (I)::

    M̄ q̈_r + N̄ = u,   M̄ = M_rr − M_rf M_ff⁻¹ M_fr,   N̄ = N_r − M_rf M_ff⁻¹ N_f   (eq. 4 corrected)

M̄ is the Schur complement of M_ff in M, hence symmetric positive definite.

Payload range (eq. 22–25): with bounds m_min ≤ m ≤ m_max, M̄ is evaluated at
both (M̄ grows with m in the Loewner order: the payload adds m JᵀJ ⪰ 0 to M
and the Schur complement is monotone) and M̂ is their matrix geometric mean
``M̂ = A^{1/2} (A^{-1/2} B A^{-1/2})^{1/2} A^{1/2}`` (A = M̄(m_min), B = M̄(m_max);
the SPD geometric mean, symmetric in A, B, equal to (AB)^{1/2} when they
commute, so that Ψ⁻¹ ≤ M̂⁻¹M̄ ≤ Ψ, eq. 24). N̂ is the midpoint
½(N̄(m_min) + N̄(m_max)) (the estimate minimising the worst-case |ΔN|; N is
affine in m). The observer then uses the mid-payload model (M, N affine in m).
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, jit_cache, kernels


class NominalModelData(NamedTuple):
    """The nominal model as the compiled law sees it (constant during a trial)."""
    km: kernels.KernelModel  # the controller arm's kernel model
    m_lo: float              # payload (or the lower bound of the payload range)
    m_hi: float              # upper bound of the payload range (= m_lo without a range)
    i_p: float               # payload rotary inertia
    use_range: bool          # m_lo != m_hi: M̂ is the geometric mean of eq. 23


class NominalWorkspace(NamedTuple):
    """Preallocated arrays of :func:`model_eval` (n = n_dof, nj joints, nf modes)."""
    q: np.ndarray      # (n,) the model's state
    qd: np.ndarray     # (n,)
    M: np.ndarray      # (n, n) mass matrix (mid payload)
    h: np.ndarray      # (n,) bias (mid payload)
    M2: np.ndarray     # (n, n) mass matrix at m_hi (payload range)
    h2: np.ndarray     # (n,)
    Mhat: np.ndarray   # (nj, nj) M̂
    Nhat: np.ndarray   # (nj,) N̂
    A: np.ndarray      # (nj, nj) M̄(m_lo) (payload range)
    B: np.ndarray      # (nj, nj) M̄(m_hi)
    Na: np.ndarray     # (nj,) N̄(m_lo)
    Nb: np.ndarray     # (nj,) N̄(m_hi)
    out3: np.ndarray   # (3,) tip and potential energy of mass_bias (unused)
    Mff: np.ndarray    # (nf, nf) M_ff and its Cholesky factor
    b_f: np.ndarray    # (nf,) right-hand side of the M_ff solves
    x_f: np.ndarray    # (nf,) their solution
    b_n: np.ndarray    # (n,) right-hand side of the full forward dynamics (observer)
    x_n: np.ndarray    # (n,) its solution


@njit(cache=True, nogil=True)
def nominal_workspace(nj, nf):
    """A :class:`NominalWorkspace` for nj joints and nf modes."""
    n = nj + nf
    return NominalWorkspace(np.zeros(n), np.zeros(n), np.empty((n, n)), np.empty(n),
                            np.empty((n, n)), np.empty(n), np.empty((nj, nj)), np.empty(nj),
                            np.empty((nj, nj)), np.empty((nj, nj)), np.empty(nj), np.empty(nj),
                            np.empty(3), np.empty((nf, nf)), np.empty(nf), np.empty(nf),
                            np.empty(n), np.empty(n))


@njit(cache=True, nogil=True, inline='always')
def schur(M, h, Mbar, Nbar, ws, km):
    """Eq. 4: M̄ = M_rr − M_rf M_ff⁻¹ M_fr, N̄ = N_r − M_rf M_ff⁻¹ N_f (Cholesky of M_ff); the
    sizes from the model's kernel model ``km``, known at compile time (the loops unrolled)."""
    nj = len(km.joint_dims)
    nf = len(km.dims) - nj
    for i in range(nj):
        Nbar[i] = h[i]
        for k in range(nj):
            Mbar[i, k] = M[i, k]
    if nf == 0:
        return
    Mff, b, x = ws.Mff, ws.b_f, ws.x_f
    for i in range(nf):
        for k in range(nf):
            Mff[i, k] = M[nj + i, nj + k]
    kernels.cholesky_factor_n(Mff, nf)
    for c in range(nj + 1):  # columns of M_fr, then N_f
        for i in range(nf):
            b[i] = M[nj + i, c] if c < nj else h[nj + i]
        kernels.cholesky_solve_n(Mff, b, x, nf)
        for i in range(nj):
            acc = 0.0
            for k in range(nf):
                acc += M[i, nj + k] * x[k]
            if c < nj:
                Mbar[i, c] -= acc
            else:
                Nbar[i] -= acc


@njit(cache=True, nogil=True, **jit_cache.WITH_RUNTIME)
def _spd_sqrt(A):
    """(A^{1/2}, A^{-1/2}) of an SPD matrix by its eigen-decomposition."""
    w, V = np.linalg.eigh(A)
    n = A.shape[0]
    S = np.zeros((n, n))
    Si = np.zeros((n, n))
    for i in range(n):
        for k in range(n):
            a = 0.0
            b = 0.0
            for j in range(n):
                r = math.sqrt(max(w[j], 0.0))
                a += V[i, j] * r * V[k, j]
                b += V[i, j] / r * V[k, j]
            S[i, k] = a
            Si[i, k] = b
    return S, Si


@njit(cache=True, nogil=True, **jit_cache.WITH_RUNTIME)
def _geomean(A, B):
    S, Si = _spd_sqrt(A)
    C = Si @ B @ Si
    C = 0.5 * (C + C.T)
    Cs, _ = _spd_sqrt(C)
    G = S @ Cs @ S
    return 0.5 * (G + G.T)


@njit(cache=True, nogil=True, **jit_cache.WITH_RUNTIME)
def _geomean_into(A, B, out):
    """out ← A # B (:func:`_geomean`), returning nothing: called from code compiled without
    numba's runtime, a returned array would never be released."""
    G = _geomean(A, B)
    for i in range(out.shape[0]):
        for k in range(out.shape[1]):
            out[i, k] = G[i, k]


def geometric_mean_spd(A, B) -> np.ndarray:
    """Matrix geometric mean A # B = A^{1/2} (A^{-1/2} B A^{-1/2})^{1/2} A^{1/2} of SPD A, B (eq. 23)."""
    return _geomean(np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(B, dtype=float))


@njit(cache=True, nogil=True, inline='always')
def model_eval(model, ws):
    """Nominal M̂, N̂ (eq. 4 / eq. 23) at (ws.q, ws.qd) into ws.Mhat, ws.Nhat; ws.M, ws.h
    hold the (mid-payload) full model."""
    q, qd, M, h, Mhat, Nhat = ws.q, ws.qd, ws.M, ws.h, ws.Mhat, ws.Nhat
    if model.use_range:
        M2, h2, A, B, Na, Nb = ws.M2, ws.h2, ws.A, ws.B, ws.Na, ws.Nb
        kernels.mass_bias(q, qd, model.km, model.m_lo, model.i_p, M, h, ws.out3)
        kernels.mass_bias(q, qd, model.km, model.m_hi, model.i_p, M2, h2, ws.out3)
        schur(M, h, A, Na, ws, model.km)
        schur(M2, h2, B, Nb, ws, model.km)
        _geomean_into(A, B, Mhat)
        nj, n = Mhat.shape[0], M.shape[0]
        for i in range(nj):
            Nhat[i] = 0.5 * (Na[i] + Nb[i])
        for i in range(n):
            h[i] = 0.5 * (h[i] + h2[i])
            for k in range(n):
                M[i, k] = 0.5 * (M[i, k] + M2[i, k])
    else:
        kernels.mass_bias(q, qd, model.km, model.m_lo, model.i_p, M, h, ws.out3)
        schur(M, h, Mhat, Nhat, ws, model.km)


class NominalModel:
    """The controller's own FlexibleArm with a payload value or a payload range ``(m_min, m_max)``."""

    def __init__(self, arm: FlexibleArm, payload=None):
        self.arm = arm
        if payload is None:
            payload = arm.payload_mass
        if np.ndim(payload) == 0:
            m_lo = m_hi = float(payload)
        else:
            m_lo, m_hi = (float(v) for v in payload)
            if not 0.0 <= m_lo <= m_hi:
                raise ValueError(f"payload range must satisfy 0 <= m_min <= m_max, got {payload!r}")
        self.data = NominalModelData(arm.kernel_model, m_lo, m_hi, float(arm.payload_inertia),
                                     m_lo != m_hi)
        self.nj, self.nf = arm.n_joints, arm.n_modes

    @property
    def mid_mass(self) -> float:
        """The mid payload ½(m_min + m_max) of the observer's model."""
        return 0.5 * (self.data.m_lo + self.data.m_hi)

    def workspace(self) -> NominalWorkspace:
        """A fresh :class:`NominalWorkspace` for this model."""
        return nominal_workspace(self.nj, self.nf)

    def evaluate(self, q, qd, ws: NominalWorkspace | None = None):
        """(M̂, N̂, M, N) at the full controller state (M, N at the mid payload); arrays of ``ws``."""
        ws = self.workspace() if ws is None else ws
        ws.q[:] = q
        ws.qd[:] = qd
        model_eval(self.data, ws)
        return ws.Mhat, ws.Nhat, ws.M, ws.h


jit_cache.refresh_on_change(__name__, depends_on=(kernels,))
