"""Sliding-mode control and sliding-mode observer of a flexible-link arm.

Pure library (numpy + numba, no ROS). Implements the CONTROLLER DESIGN and
STATE OBSERVER DESIGN sections of Korayem et al., "Determining Maximum Load
Carrying Capacity of Flexible Link Manipulators", Scientia Iranica 2010 (the
MLCC paper, eq. 2–41), the paper's open-loop (inverse-dynamics) case, and a
computed-torque baseline.

Derivation (signs re-derived from eq. 2; the extracted eq. 3, 4, 13–15 have typos)
-------------------------------------------------------------------------------
Plant, eq. 2::

    (I)  M_rr q̈_r + M_rf q̈_f + N_r = u
    (II) M_fr q̈_r + M_ff q̈_f + N_f = 0

N = Coriolis/centrifugal + K q + gravity + damping. From (II),
``q̈_f = −M_ff⁻¹ (M_fr q̈_r + N_f)`` (eq. 3 corrected); into (I)::

    M̄ q̈_r + N̄ = u,   M̄ = M_rr − M_rf M_ff⁻¹ M_fr,   N̄ = N_r − M_rf M_ff⁻¹ N_f   (eq. 4 corrected)

M̄ is the Schur complement of M_ff in M, hence symmetric positive definite.
Sliding surface, eq. 8, with e = q − q_ref, q_f,ref = 0 and Λ' (n_joints × n_modes)::

    s = (ė_r + Λ' ė_f) + λ (e_r + Λ' e_f)
    ṡ = q̈_r − q̈_ref + λ (ė_r + Λ' ė_f) + Λ' q̈_f          (Λ' q̈_f: a disturbance, eq. 10)

Asking ``q̈_r = q̈_ref − λ (ė_r + Λ' ė_f) − K sat(s/Φ)`` (eq. 12, with the
boundary layer of eq. 27) and eliminating q̈_r with eq. 4 gives::

    u = M̂ [q̈_ref − λ (ė_r + Λ' ė_f) − K sat(s/Φ)] + N̂            (eq. 15/27; eq. 14's q̇_ref is q̈_ref)

Feed-forward of planned torques (``feedforward=True``): a reference that carries
torques τ_ff(t) (a waypoints table with tau columns, e.g. the Robotica 2009
optimal torques of flexarm_payload.optimal) can supply the model terms::

    u = τ_ff + M̂ [−λ (ė_r + Λ' ė_f) − K sat(s/Φ)]                   (eq. 27 with τ_ff for M̂ q̈_ref + N̂)

If τ_ff is the inverse-dynamics torque of the reference, M̄(q_ref) q̈_ref + N̄(q_ref, q̇_ref),
and the model is exact, this is eq. 27 on the reference (e = 0): ṡ = −K sat(s/Φ);
off it the difference τ_ff − (M̂ q̈_ref + N̂) is O(e), a smooth disturbance. The motor
clamp and the observer are unchanged (the observer sees the applied torque).

With the exact model, ṡ = −K sat(s/Φ) + Λ' q̈_f: outside the layer |s| falls
at ≥ K − |Λ' q̈_f|; inside, ṡ + (K/Φ) s = Λ' q̈_f (eq. 30, a first-order
low-pass of bandwidth K/Φ). λ, K, Φ are per joint (diagonal).

Payload range (eq. 22–25): with bounds m_min ≤ m ≤ m_max, M̄ is evaluated at
both (M̄ grows with m in the Loewner order: the payload adds m JᵀJ ⪰ 0 to M
and the Schur complement is monotone) and M̂ is their matrix geometric mean
``M̂ = A^{1/2} (A^{-1/2} B A^{-1/2})^{1/2} A^{1/2}`` (A = M̄(m_min), B = M̄(m_max);
the SPD geometric mean, symmetric in A, B, equal to (AB)^{1/2} when they
commute, so that Ψ⁻¹ ≤ M̂⁻¹M̄ ≤ Ψ, eq. 24). N̂ is the midpoint
½(N̄(m_min) + N̄(m_max)) (the estimate minimising the worst-case |ΔN|; N is
affine in m). The observer then uses the mid-payload model (M, N affine in m).

Observer (eq. 32–41): from (I), q̈_r = M_rr⁻¹ (u − M_rf q̈_f − N_r); into (II)::

    [M_ff − M_fr M_rr⁻¹ M_rf] q̈_f = −N_f + M_fr M_rr⁻¹ N_r − M_fr M_rr⁻¹ u     (eq. 33, checked)

so f̂ (eq. 34–35) is the flexible block of the forward dynamics M⁻¹([u; 0] − N)
(the same number, computed here by one Cholesky solve of the full M) at
(q_r, q̇_r, measured q_f, x̂_2) with the applied (clamped) torque. The observer::

    x̂̇1 = x̂2 + k11 x̃1 + k12 sign(x̃1),  x̂̇2 = f̂ + k21 x̃1 + k22 sign(x̃1),  x̃1 = q_f − x̂1

Discretisation: explicit Euler of k12 sign(·) with k12 dt = 100 chatters and
diverges. We use the implicit (backward-Euler) discretisation of the set-valued
sign (Acary & Brogliato 2010): x̂1⁺ = x̂1 + dt (x̂2 + k11 e⁺ + k12 σ⁺),
e⁺ = y⁺ − x̂1⁺ with σ⁺ ∈ Sign(e⁺), i.e. with z = y⁺ − x̂1 − dt x̂2::

    (1 + dt k11) e⁺ + dt k12 σ = z
    |z| ≤ dt k12  →  e⁺ = 0, σ = z/(dt k12)          (on the sliding surface)
    otherwise     →  σ = sign z, e⁺ = (z − dt k12 σ)/(1 + dt k11)
    x̂1⁺ = y⁺ − e⁺,  x̂2⁺ = x̂2 + dt (f̂ + k21 e⁺ + k22 σ)

which is stable for any gain and reaches e = 0 in finite steps. Consequence:
on the surface, σ = z/(dt k12) ≈ x̃2/k12 (the Filippov equivalent injection),
so x̃̇2 ≈ f̃ − (k22/k12) x̃2: the velocity error decays at rate k22/k12, i.e.
1 s⁻¹ with the paper's gains k12 = k22 = 1e5 — the same as in continuous time;
the k21 term vanishes on the surface. Measured (tests/test_smc.py): from a
0.05 m/s initial error the paper gains leave 0.026 after 1 s (≈ e^{-0.65});
along the default trajectory the estimate error stays as large as q̇_f itself,
and with a 3 kg nominal payload on a 2 kg plant the model bias f̃ makes x̂2
drift, feed back through the Coriolis terms of f̂ and N̂, and the loop diverges
(NaN at t ≈ 1.5 s). DEFAULT_OBSERVER_GAINS therefore keeps k11, k21, k22 of
the paper and lowers k12 to 1e3 (rate k22/k12 = 100 s⁻¹; sliding needs
|x̃2| < k12, amply true): the 0.05 error falls to 4e-4 in 0.1 s and the
mismatch cases track. PAPER_OBSERVER_GAINS holds the paper's set.

Defaults (chosen, documented)
-----------------------------
* λ = 10 s⁻¹, K = 25 rad/s² per joint (brief).
* Φ = 0.1 rad/s. The sampled boundary-layer loop is, at high frequency,
  ė⁺ ≈ ė − dt (λ + K/Φ) M̄_true⁻¹ M̂ ė, stable only if dt (λ + K/Φ) ρ < 2 with
  ρ = max eig(M̄_plant⁻¹ M̂). The unmodelled second modes make the plant's
  high-frequency inertia (its Schur complement over both modes) much smaller
  than the 1-mode nominal M̄: ρ ≈ 5–6.5 on the Table 1 arm (0–3 kg payloads).
  Φ = 0.05 gives 0.51·6 ≈ 3 > 2: a period-2 (500 Hz) limit cycle (measured:
  torque total variation 37 kN·m in 3 s, |s| up to 0.17 rad/s); Φ = 0.1 gives
  0.26·6 ≈ 1.6 < 2 and the oscillation vanishes (TV 119 N·m) with unchanged
  tip error (1.7 mm). A wider layer only loses robustness (eq. 30).
* Λ' = 0 (DEFAULT_LAMBDA_P). With pinned–pinned modes the joint angle is the
  chord angle of its link, so link i's own modes do not move link i's tip:
  the diagonal coupling (link i → joint i) changes the sliding variable without
  changing the tip error. The tip depends on q_f only through the tip slopes
  α_i = φ'_i(L)·q_f,i rotating the next link (tip(q) = rigid_tip(q1, q2+α1)
  exactly); the "tip output" coupling Λ'[i+1, link i] = φ'_i(L) makes s the tip
  error, but that output is non-collocated (non-minimum-phase zero dynamics)
  and, treated as a disturbance (eq. 10), Λ' q̈_f injects the mode
  acceleration (ω²q_f, ~10³ rad/s²) into ṡ, far above K. Measured on the
  Table 1 arm (default trajectory, Φ = 0.1; max / RMS tip error, mm):
  Λ' = 0: 1.67 / 0.87; scalar −0.05: 1.61 / 0.82; +0.05: 1.73 / 0.93;
  −0.2: 1.45 / 0.71 but 0.76 mm residual in the hold (vs 0.20) and 2× torque
  TV; +0.2: chattering, 66 N·m peaks; ±1: unstable (0.18–0.53 m). Tip
  coupling φ'(L) (the tip-correcting sign): ×0.5 → 135 mm, ×1 → 324 mm
  (unstable, as the non-minimum-phase argument predicts); opposite sign
  ×0.5/×1: 3.5/5.6 mm (it adds the slope error instead of removing it).
  Λ' = 0 keeps the collocated joint-angle surface whose zero dynamics (eq. 7)
  are stable; the ≤ 6 % gain of small negative values is not worth the lost
  margin. Scalar Λ' means link i's modes on joint i; a full
  (n_joints × n_modes) matrix is accepted (tip_slope_coupling builds one).
* DEFAULT_TRAJECTORY: joint-space rest-to-rest quintic (0, 0) → (1, 0.5) rad
  in 2 s, held 1 s (simulate 3 s). Peak inverse-dynamics torque 22.0 / 7.3 N·m
  (33 % / 25 % of the stall torques 66 / 29 N·m) with no payload, 38 / 16 N·m
  (58 % / 54 %) closed loop with the 2 kg test payload; joint rates ≤ 0.94 rad/s
  (27 % of the no-load speed). It exercises the envelope without saturating
  it and leaves room for the payload search. Horizontal plane (no gravity).
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, kernels
from flexarm_sim.motor import clamp_torque
from flexarm_sim.simulator import DEFAULT_SUBSTEPS, Simulator

__all__ = [
    "DEFAULT_TRAJECTORY", "DEFAULT_DURATION", "DEFAULT_LAMBDA", "DEFAULT_K", "DEFAULT_PHI",
    "DEFAULT_LAMBDA_P", "DEFAULT_OBSERVER_GAINS", "PAPER_OBSERVER_GAINS",
    "StepResult", "mode_selection", "select_modes", "lambda_prime_matrix", "tip_slope_coupling",
    "SlidingModeController", "SlidingModeObserver", "OpenLoopController",
    "ComputedTorqueController", "ClosedLoopController", "prescribed_motion",
    "simulate_closed_loop", "motor_clamp", "geometric_mean_spd",
]

#: documented default reference (usable with flexarm_control.trajectories.make_trajectory)
DEFAULT_TRAJECTORY = {"type": "quintic", "q0": [0.0, 0.0], "qf": [1.0, 0.5], "duration": 2.0}
#: simulated time for the default trajectory (1 s of hold after the motion)
DEFAULT_DURATION = 3.0
DEFAULT_LAMBDA = 10.0
DEFAULT_K = 25.0
DEFAULT_PHI = 0.1
DEFAULT_LAMBDA_P = 0.0
#: the MLCC paper's observer gains (equivalent-injection rate k22/k12 = 1 1/s)
PAPER_OBSERVER_GAINS = {"k11": 100.0, "k12": 1e5, "k21": 100.0, "k22": 1e5}
#: default: paper gains with k12 = 1e3 (rate 100 1/s); see the module docstring
DEFAULT_OBSERVER_GAINS = {"k11": 100.0, "k12": 1e3, "k21": 100.0, "k22": 1e5}

_SWITCHING = {"sat": 0, "sign": 1}


class StepResult(NamedTuple):
    tau: np.ndarray         # clamped torque (what the motors can deliver)
    tau_raw: np.ndarray     # controller output before the clamp
    s: np.ndarray           # sliding variable per joint (zeros for non-SMC controllers)
    saturated: np.ndarray   # bool per joint: tau_raw left the envelope
    qd_f_hat: np.ndarray    # observer estimate of q̇_f (controller modes)
    q_f_hat: np.ndarray     # observer estimate of q_f
    q_ref: np.ndarray
    qd_ref: np.ndarray


# ----------------------------------------------------------------- helpers
def mode_selection(from_modes_per_link: Sequence[int], to_modes_per_link: Sequence[int]) -> np.ndarray:
    """Indices into a q_f with ``from_modes_per_link`` of the first ``to`` modes of each link.

    E.g. plant (2, 2) → controller (1, 1) gives [0, 2]: the first mode of each link.
    """
    src, dst = list(from_modes_per_link), list(to_modes_per_link)
    if len(src) != len(dst):
        raise ValueError(f"link counts differ: {src} vs {dst}")
    idx, off = [], 0
    for m_src, m_dst in zip(src, dst):
        if m_dst > m_src:
            raise ValueError(f"cannot select {m_dst} modes from a link with {m_src}")
        idx.extend(range(off, off + m_dst))
        off += m_src
    return np.array(idx, dtype=np.int64)


def select_modes(q_f, from_modes_per_link, to_modes_per_link) -> np.ndarray:
    """The modal coordinates of q_f (``from`` layout) that a ``to``-mode model uses."""
    return np.asarray(q_f, dtype=float)[..., mode_selection(from_modes_per_link, to_modes_per_link)]


def lambda_prime_matrix(value, modes_per_link: Sequence[int]) -> np.ndarray:
    """Λ' as an (n_joints × n_modes) matrix; a scalar couples link i's modes to joint i."""
    nj, nm = len(modes_per_link), int(sum(modes_per_link))
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0:
        out = np.zeros((nj, nm))
        off = 0
        for i, m in enumerate(modes_per_link):
            out[i, off:off + m] = float(arr)
            off += m
        return out
    if arr.ndim == 1 and arr.shape == (nj,):
        return lambda_prime_matrix(0.0, modes_per_link) + _diag_blocks(arr, modes_per_link)
    if arr.shape != (nj, nm):
        raise ValueError(f"lambda_prime must be a scalar, ({nj},) or ({nj}, {nm}), got {arr.shape}")
    return np.ascontiguousarray(arr)


def _diag_blocks(values, modes_per_link):
    nj, nm = len(modes_per_link), int(sum(modes_per_link))
    out = np.zeros((nj, nm))
    off = 0
    for i, m in enumerate(modes_per_link):
        out[i, off:off + m] = values[i]
        off += m
    return out


def tip_slope_coupling(arm: FlexibleArm, gain: float = 1.0) -> np.ndarray:
    """Λ' that makes e_r + Λ' q_f the tip-direction error: Λ'[i+1, link i modes] = φ'_i(L).

    For pinned–pinned links, tip(q) = rigid_tip(q_1, q_2 + α_1, …) exactly with
    α_i = φ'_i(L)·q_f,i (the tip slope rotating link i+1). Non-collocated: see
    the module docstring.
    """
    out = np.zeros((arm.n_joints, arm.n_modes))
    off = 0
    for i, link in enumerate(arm.links):
        if i + 1 < arm.n_joints:
            out[i + 1:, off:off + link.n_modes] = gain * np.asarray(link.tip_slope)
        off += link.n_modes
    return out


def geometric_mean_spd(A, B) -> np.ndarray:
    """Matrix geometric mean A # B = A^{1/2} (A^{-1/2} B A^{-1/2})^{1/2} A^{1/2} of SPD A, B."""
    return _geomean(np.ascontiguousarray(A, dtype=float), np.ascontiguousarray(B, dtype=float))


def motor_clamp(arm: FlexibleArm, tau, qd_r):
    """(clamped τ, saturated flags) via flexarm_sim.motor.clamp_torque (DC-motor eq. 42–43)."""
    stall, nl = arm.params.stall_torques(), arm.params.no_load_speeds()
    tau = np.asarray(tau, dtype=float)
    out = clamp_torque(tau, qd_r, stall, nl)
    return out, out != tau


# -------------------------------------------------------------- numba core
@njit(cache=True)
def _chol(A, L):
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / d
        for i in range(j):
            L[i, j] = 0.0


@njit(cache=True)
def _chol_solve(L, b, x):
    n = L.shape[0]
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v / L[i, i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= L[k, i] * x[k]
        x[i] = v / L[i, i]


@njit(cache=True)
def _schur(M, h, nj, Mbar, Nbar):
    """M̄ = M_rr − M_rf M_ff⁻¹ M_fr, N̄ = N_r − M_rf M_ff⁻¹ N_f."""
    n = M.shape[0]
    nf = n - nj
    for i in range(nj):
        Nbar[i] = h[i]
        for k in range(nj):
            Mbar[i, k] = M[i, k]
    if nf == 0:
        return
    Mff = np.empty((nf, nf))
    for i in range(nf):
        for k in range(nf):
            Mff[i, k] = M[nj + i, nj + k]
    L = np.empty((nf, nf))
    _chol(Mff, L)
    b = np.empty(nf)
    x = np.empty(nf)
    for c in range(nj + 1):  # columns of M_fr, then N_f
        for i in range(nf):
            b[i] = M[nj + i, c] if c < nj else h[nj + i]
        _chol_solve(L, b, x)
        for i in range(nj):
            acc = 0.0
            for k in range(nf):
                acc += M[i, nj + k] * x[k]
            if c < nj:
                Mbar[i, c] -= acc
            else:
                Nbar[i] -= acc


@njit(cache=True)
def _spd_sqrt(A):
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


@njit(cache=True)
def _geomean(A, B):
    S, Si = _spd_sqrt(A)
    C = Si @ B @ Si
    C = 0.5 * (C + C.T)
    Cs, _ = _spd_sqrt(C)
    G = S @ Cs @ S
    return 0.5 * (G + G.T)


@njit(cache=True)
def _motor_clamp(tau, qd, stall, no_load, out, sat):
    """Mirror of flexarm_sim.motor.clamp_torque (identical formula; tested equal)."""
    for i in range(tau.shape[0]):
        k2 = stall[i] / no_load[i]
        lo = -stall[i] - k2 * qd[i]
        hi = stall[i] - k2 * qd[i]
        v = min(max(tau[i], lo), hi)
        out[i] = v
        sat[i] = v != tau[i]


@njit(cache=True)
def _model_eval(km, m_lo, m_hi, i_p, use_range, q, qd, nj, M, h, Mhat, Nhat, out3):
    """Nominal M̂, N̂ (eq. 4 / eq. 23) at (q, q̇); M, h hold the (mid-payload) full model."""
    n = q.shape[0]
    if use_range:
        M2 = np.empty((n, n))
        h2 = np.empty(n)
        kernels.mass_bias(q, qd, km, m_lo, i_p, M, h, out3)
        kernels.mass_bias(q, qd, km, m_hi, i_p, M2, h2, out3)
        A = np.empty((nj, nj))
        B = np.empty((nj, nj))
        Na = np.empty(nj)
        Nb = np.empty(nj)
        _schur(M, h, nj, A, Na)
        _schur(M2, h2, nj, B, Nb)
        G = _geomean(A, B)
        for i in range(nj):
            Nhat[i] = 0.5 * (Na[i] + Nb[i])
            for k in range(nj):
                Mhat[i, k] = G[i, k]
        for i in range(n):
            h[i] = 0.5 * (h[i] + h2[i])
            for k in range(n):
                M[i, k] = 0.5 * (M[i, k] + M2[i, k])
    else:
        kernels.mass_bias(q, qd, km, m_lo, i_p, M, h, out3)
        _schur(M, h, nj, Mhat, Nhat)


@njit(cache=True)
def _smc_law(Mhat, Nhat, e_r, ed_r, q_f, qd_f, qddref, tau_ff, use_ff, lam, lamp, K, phi,
             switching, s, u):
    """Eq. 8 and 27: u = M̂[q̈_ref − λ(ė_r + Λ'ė_f) − K sat(s/Φ)] + N̂.

    ``use_ff``: the feed-forward form u = τ_ff + M̂[−λ(ė_r + Λ'ė_f) − K sat(s/Φ)], where
    the planned torque τ_ff replaces the model terms M̂ q̈_ref + N̂ of eq. 27.
    """
    nj = e_r.shape[0]
    nf = q_f.shape[0]
    v = np.empty(nj)
    for i in range(nj):
        yd = ed_r[i]
        y = e_r[i]
        for k in range(nf):
            yd += lamp[i, k] * qd_f[k]
            y += lamp[i, k] * q_f[k]
        s[i] = yd + lam[i] * y
        if switching == 1:
            sw = 1.0 if s[i] > 0.0 else (-1.0 if s[i] < 0.0 else 0.0)
        else:
            sw = min(max(s[i] / phi[i], -1.0), 1.0)
        if use_ff:
            v[i] = -lam[i] * yd - K[i] * sw
        else:
            v[i] = qddref[i] - lam[i] * yd - K[i] * sw
    for i in range(nj):
        acc = tau_ff[i] if use_ff else Nhat[i]
        for k in range(nj):
            acc += Mhat[i, k] * v[k]
        u[i] = acc


@njit(cache=True)
def _flex_accel(M, h, u, nj, out):
    """Flexible block of M⁻¹([u; 0] − h) = f̂ of eq. 34 (equal to the Schur form of eq. 33)."""
    n = M.shape[0]
    b = np.empty(n)
    for i in range(n):
        b[i] = -h[i]
    for i in range(nj):
        b[i] += u[i]
    L = np.empty((n, n))
    _chol(M, L)
    x = np.empty(n)
    _chol_solve(L, b, x)
    for i in range(n - nj):
        out[i] = x[nj + i]


@njit(cache=True)
def _observer_update(y, xh1, xh2, fhat, dt, k11, k12, k21, k22):
    """One implicit (backward-Euler) step of eq. 35; returns nothing, updates xh1, xh2."""
    for i in range(y.shape[0]):
        z = y[i] - xh1[i] - dt * xh2[i]
        thr = dt * k12
        if abs(z) <= thr:
            e = 0.0
            sig = z / thr if thr > 0.0 else 0.0
        else:
            sig = 1.0 if z > 0.0 else -1.0
            e = (z - thr * sig) / (1.0 + dt * k11)
        xh1[i] = y[i] - e
        xh2[i] = xh2[i] + dt * (fhat[i] + k21 * e + k22 * sig)


@njit(cache=True)
def _closed_loop_step(km, m_lo, m_hi, i_p, use_range, q_r, qd_r, q_f, qref, qdref, qddref,
                      tau_ff, use_ff, lam, lamp, K, phi, switching, vary_phi, phi_min, k_phi, dt,
                      obs_on, first, xh1, xh2, fhat, gains,
                      stall, no_load, u_raw, u, sat, s):
    """Observer update → SMC law → motor clamp → f̂ for the next observer step."""
    nj = q_r.shape[0]
    nf = q_f.shape[0]
    n = nj + nf
    if first:
        for i in range(nf):
            xh1[i] = q_f[i]
    elif obs_on:
        _observer_update(q_f, xh1, xh2, fhat, dt, gains[0], gains[1], gains[2], gains[3])
    q = np.empty(n)
    qd = np.empty(n)
    for i in range(nj):
        q[i] = q_r[i]
        qd[i] = qd_r[i]
    for i in range(nf):
        q[nj + i] = q_f[i]
        qd[nj + i] = xh2[i]
    M = np.empty((n, n))
    h = np.empty(n)
    Mhat = np.empty((nj, nj))
    Nhat = np.empty(nj)
    out3 = np.empty(3)
    _model_eval(km, m_lo, m_hi, i_p, use_range, q, qd, nj, M, h, Mhat, Nhat, out3)
    e_r = np.empty(nj)
    ed_r = np.empty(nj)
    for i in range(nj):
        e_r[i] = q_r[i] - qref[i]
        ed_r[i] = qd_r[i] - qdref[i]
    _smc_law(Mhat, Nhat, e_r, ed_r, q_f, xh2, qddref, tau_ff, use_ff, lam, lamp, K, phi,
             switching, s, u_raw)
    _motor_clamp(u_raw, qd_r, stall, no_load, u, sat)
    if nf > 0 and obs_on:
        _flex_accel(M, h, u, nj, fhat)
    if vary_phi:
        for i in range(nj):
            a = math.exp(-dt * lam[i])
            phi[i] = phi_min[i] + (phi[i] - phi_min[i]) * a + dt * k_phi[i] * abs(qddref[i])


@njit(cache=True)
def _prescribed(km, m_p, i_p, qr, qdr, qddr, dt, nsteps, qf0, qdf0, q_out, qd_out, qdd_out, tau_out):
    """RK4 of q̈_f = −M_ff⁻¹(M_fr q̈_r + N_f) along prescribed q_r (samples at half steps)."""
    nj = qr.shape[1]
    n = q_out.shape[1]
    nf = n - nj
    M = np.empty((n, n))
    h = np.empty(n)
    out3 = np.empty(3)
    Mff = np.empty((nf, nf))
    L = np.empty((nf, nf))
    b = np.empty(nf)
    x = np.empty(nf)
    q = np.empty(n)
    qd = np.empty(n)
    f = qf0.copy()
    fd = qdf0.copy()
    ks_v = np.empty((4, nf))
    ks_a = np.empty((4, nf))

    for k in range(nsteps + 1):
        for stage in range(4 if k < nsteps else 1):
            if stage == 0:
                j = 2 * k
                w = 0.0
            elif stage == 3:
                j = 2 * k + 2
                w = 1.0
            else:
                j = 2 * k + 1
                w = 0.5
            for i in range(nj):
                q[i] = qr[j, i]
                qd[i] = qdr[j, i]
            for i in range(nf):
                if stage == 0:
                    q[nj + i] = f[i]
                    qd[nj + i] = fd[i]
                else:
                    q[nj + i] = f[i] + w * dt * ks_v[stage - 1, i]
                    qd[nj + i] = fd[i] + w * dt * ks_a[stage - 1, i]
            kernels.mass_bias(q, qd, km, m_p, i_p, M, h, out3)
            for i in range(nf):
                acc = h[nj + i]
                for c in range(nj):
                    acc += M[nj + i, c] * qddr[j, c]
                b[i] = -acc
                for c in range(nf):
                    Mff[i, c] = M[nj + i, nj + c]
            if nf > 0:
                _chol(Mff, L)
                _chol_solve(L, b, x)
            for i in range(nf):
                ks_v[stage, i] = qd[nj + i]
                ks_a[stage, i] = x[i]
            if stage == 0:
                for i in range(n):
                    q_out[k, i] = q[i]
                    qd_out[k, i] = qd[i]
                for i in range(nj):
                    qdd_out[k, i] = qddr[j, i]
                for i in range(nf):
                    qdd_out[k, nj + i] = x[i]
                for i in range(nj):
                    acc = h[i]
                    for c in range(nj):
                        acc += M[i, c] * qddr[j, c]
                    for c in range(nf):
                        acc += M[i, nj + c] * x[c]
                    tau_out[k, i] = acc
        if k < nsteps:
            for i in range(nf):
                f[i] += dt / 6.0 * (ks_v[0, i] + 2.0 * ks_v[1, i] + 2.0 * ks_v[2, i] + ks_v[3, i])
                fd[i] += dt / 6.0 * (ks_a[0, i] + 2.0 * ks_a[1, i] + 2.0 * ks_a[2, i] + ks_a[3, i])


# ---------------------------------------------------------------- classes
def _per_joint(value, nj, name):
    arr = np.broadcast_to(np.asarray(value, dtype=float), (nj,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


class _Reference:
    """A trajectory sampled once on the control grid, with an off-grid fallback.

    ``feedforward=True``: the trajectory's feed-forward torques τ_ff(t)
    (``trajectory.feedforward``) are sampled too; they apply while the table
    defines them, 0 ≤ t ≤ duration (:meth:`feedforward`).
    """

    def __init__(self, trajectory, control_period, duration=None, feedforward=False):
        self.trajectory = trajectory
        self.dt = float(control_period)
        T = trajectory.duration if duration is None else float(duration)
        n = int(round(T / self.dt)) + 2
        t = np.arange(n) * self.dt
        self.q, self.qd, self.qdd = (np.ascontiguousarray(a) for a in trajectory.sample(t))
        self.has_ff = bool(feedforward)
        if self.has_ff:
            tau = trajectory.feedforward(t)
            if tau is None:
                raise ValueError("feedforward needs a trajectory with feed-forward torques "
                                 "(a waypoints table with tau columns)")
            self.ff = np.ascontiguousarray(tau, dtype=float)
            self.ff_on = np.ascontiguousarray(t <= trajectory.duration)
        else:
            self.ff = np.zeros_like(self.q)
            self.ff_on = np.zeros(n, dtype=np.bool_)

    def _index(self, t):
        k = int(round(t / self.dt))
        if 0 <= k < self.q.shape[0] and abs(t - k * self.dt) <= 1e-9 * max(1.0, abs(t)):
            return k
        return None

    def __call__(self, t):
        k = self._index(t)
        if k is not None:
            return self.q[k], self.qd[k], self.qdd[k]
        q, qd, qdd = self.trajectory.sample(float(t))
        return np.ascontiguousarray(q), np.ascontiguousarray(qd), np.ascontiguousarray(qdd)

    def feedforward(self, t):
        """(τ_ff(t), on): on while feed-forward is enabled and 0 ≤ t ≤ duration."""
        return self._feedforward(t, self._index(t))

    def _feedforward(self, t, k):
        if k is not None:
            return self.ff[k], bool(self.ff_on[k])
        if not self.has_ff:
            return self.ff[0], False
        on = 0.0 <= t <= self.trajectory.duration
        return np.ascontiguousarray(self.trajectory.feedforward(float(t)), dtype=float), on

    def with_feedforward(self, t):
        """(q, q̇, q̈, τ_ff, on) at t: ``self(t)`` and :meth:`feedforward` with one grid lookup."""
        k = self._index(t)
        if k is not None:
            return self.q[k], self.qd[k], self.qdd[k], self.ff[k], bool(self.ff_on[k])
        return (*self(t), *self._feedforward(t, None))


class _NominalModel:
    """The controller's own FlexibleArm with a payload value or a payload range."""

    def __init__(self, arm: FlexibleArm, payload=None):
        self.arm = arm
        if payload is None:
            payload = arm.payload_mass
        if np.ndim(payload) == 0:
            self.m_lo = self.m_hi = float(payload)
            self.use_range = False
        else:
            lo, hi = (float(v) for v in payload)
            if not 0.0 <= lo <= hi:
                raise ValueError(f"payload range must satisfy 0 <= m_min <= m_max, got {payload!r}")
            self.m_lo, self.m_hi, self.use_range = lo, hi, lo != hi
        self.i_p = float(arm.payload_inertia)
        self.km = arm.kernel_model
        self.nj, self.nf = arm.n_joints, arm.n_modes

    @property
    def mid_mass(self):
        return 0.5 * (self.m_lo + self.m_hi)

    def evaluate(self, q, qd):
        """(M̂, N̂, M, N) at the full controller state (M, N at the mid payload)."""
        n = self.nj + self.nf
        M, h = np.empty((n, n)), np.empty(n)
        Mhat, Nhat = np.empty((self.nj, self.nj)), np.empty(self.nj)
        _model_eval(self.km, self.m_lo, self.m_hi, self.i_p, self.use_range,
                    np.ascontiguousarray(q, float), np.ascontiguousarray(qd, float),
                    self.nj, M, h, Mhat, Nhat, np.empty(3))
        return Mhat, Nhat, M, h


class SlidingModeController:
    """MLCC eq. 8 + 27: u = M̂[q̈_ref − λ(ė_r + Λ'ė_f) − K sat(s/Φ)] + N̂ (see module doc);
    with feed-forward torques, u = τ_ff + M̂[−λ(ė_r + Λ'ė_f) − K sat(s/Φ)] (:meth:`control`).

    ``arm``: the nominal model (e.g. 1 mode per link); ``payload``: a mass, or
    ``(m_min, m_max)`` for the geometric-mean M̂ of eq. 23 (None: the arm's own).
    ``switching='sat'`` (boundary layer) or ``'sign'`` (pure sign, chattering).
    ``varying_phi=True``: Φ̇ = −λ(Φ − Φ_0) + k_Φ |q̈_ref| per joint (widens the
    layer while the reference accelerates — where eq. 21's (I − M̂⁻¹M) q̈_ref
    uncertainty is largest — and relaxes to Φ_0 at the sliding rate λ).
    """

    def __init__(self, arm: FlexibleArm, *, lam=DEFAULT_LAMBDA, K=DEFAULT_K, phi=DEFAULT_PHI,
                 lambda_prime=DEFAULT_LAMBDA_P, payload=None, switching="sat",
                 varying_phi=False, k_phi=0.01):
        if switching not in _SWITCHING:
            raise ValueError(f"switching must be one of {sorted(_SWITCHING)}, got {switching!r}")
        self.model = _NominalModel(arm, payload)
        self.arm = arm
        nj = arm.n_joints
        self.lam = _per_joint(lam, nj, "lam")
        self.K = _per_joint(K, nj, "K")
        self.phi0 = _per_joint(phi, nj, "phi")
        if np.any(self.phi0 <= 0.0):
            raise ValueError("phi must be > 0")
        self.lambda_prime = lambda_prime_matrix(lambda_prime, arm.modes_per_link)
        self.switching = switching
        self.varying_phi = bool(varying_phi)
        self.k_phi = _per_joint(k_phi, nj, "k_phi")
        self.phi = self.phi0.copy()

    def reset(self):
        self.phi = self.phi0.copy()

    def control(self, q_r, qd_r, q_f, qd_f, q_ref, qd_ref, qdd_ref, tau_ff=None):
        """(u, s) at one instant (no clamp, no observer; Φ not advanced).

        ``tau_ff``: feed-forward torques; then u = τ_ff + M̂[−λ(ė_r + Λ'ė_f) − K sat(s/Φ)]
        (τ_ff in place of eq. 27's M̂ q̈_ref + N̂).
        """
        m = self.model
        q = np.concatenate([q_r, q_f])
        qd = np.concatenate([qd_r, qd_f])
        Mhat, Nhat, _, _ = m.evaluate(q, qd)
        s, u = np.empty(m.nj), np.empty(m.nj)
        use_ff = tau_ff is not None
        ff = np.ascontiguousarray(tau_ff if use_ff else np.zeros(m.nj), dtype=float)
        _smc_law(Mhat, Nhat, np.asarray(q_r, float) - q_ref, np.asarray(qd_r, float) - qd_ref,
                 np.ascontiguousarray(q_f, float), np.ascontiguousarray(qd_f, float),
                 np.ascontiguousarray(qdd_ref, float), ff, use_ff, self.lam, self.lambda_prime,
                 self.K, self.phi, _SWITCHING[self.switching], s, u)
        return u, s


class SlidingModeObserver:
    """MLCC eq. 35 with the implicit discretisation of sign (see module doc)."""

    def __init__(self, arm: FlexibleArm, control_period, *, k11=100.0, k12=1e3, k21=100.0,
                 k22=1e5, payload=None):
        self.model = _NominalModel(arm, payload)
        self.dt = float(control_period)
        self.gains = np.array([k11, k12, k21, k22], dtype=float)
        if np.any(self.gains < 0.0):
            raise ValueError("observer gains must be >= 0")
        self.reset()

    def reset(self, q_f=None, qd_f=None):
        nf = self.model.nf
        self.x1 = np.zeros(nf) if q_f is None else np.array(q_f, float)
        self.x2 = np.zeros(nf) if qd_f is None else np.array(qd_f, float)
        self.fhat = np.zeros(nf)

    def f_hat(self, q_r, qd_r, q_f, u):
        """f̂(x_r, x_1, x̂_2) of eq. 35 at the current estimate x̂_2."""
        m = self.model
        _, _, M, h = m.evaluate(np.concatenate([q_r, q_f]), np.concatenate([qd_r, self.x2]))
        out = np.empty(m.nf)
        _flex_accel(M, h, np.ascontiguousarray(u, float), m.nj, out)
        return out

    def update(self, q_f_meas):
        """Advance one period with the new measurement y⁺ and the stored f̂."""
        _observer_update(np.ascontiguousarray(q_f_meas, float), self.x1, self.x2, self.fhat,
                         self.dt, *self.gains)
        return self.x1, self.x2

    def set_input(self, q_r, qd_r, q_f_meas, u):
        """Store f̂ at the current state for the applied torque u held over the next period."""
        self.fhat = self.f_hat(q_r, qd_r, q_f_meas, u)


class ClosedLoopController:
    """SMC + observer + motor clamp, one call per control sample.

    ``step(t, q_r, qd_r, q_f_meas)``: q_f_meas has the controller's modes, or
    the ``measured_modes_per_link`` layout (then the first modes of each link
    are selected, :func:`mode_selection`). The observer is driven by the
    clamped torque this object commanded at the previous sample.

    ``feedforward=True`` (needs a trajectory with feed-forward torques, e.g. a
    waypoints table with tau columns; ValueError otherwise): while
    0 ≤ t ≤ trajectory.duration the law is u = τ_ff(t) + M̂[−λ(ė_r + Λ'ė_f) − K sat(s/Φ)]
    (the planned torque replaces eq. 27's M̂ q̈_ref + N̂); after the motion, where
    the table defines no torque, eq. 27 as usual.
    """

    def __init__(self, arm_ctrl: FlexibleArm, trajectory, *, control_period=1e-3,
                 lam=DEFAULT_LAMBDA, K=DEFAULT_K, phi=DEFAULT_PHI, lambda_prime=DEFAULT_LAMBDA_P,
                 payload=None, switching="sat", varying_phi=False, k_phi=0.01,
                 observer_gains=None, observer=True, measured_modes_per_link=None,
                 duration=None, feedforward=False):
        self.arm = arm_ctrl
        self.dt = float(control_period)
        self.smc = SlidingModeController(arm_ctrl, lam=lam, K=K, phi=phi,
                                         lambda_prime=lambda_prime, payload=payload,
                                         switching=switching, varying_phi=varying_phi, k_phi=k_phi)
        gains = dict(DEFAULT_OBSERVER_GAINS, **(observer_gains or {}))
        self.observer = SlidingModeObserver(arm_ctrl, self.dt, payload=payload, **gains)
        self.observer_on = bool(observer)
        self.trajectory = trajectory
        self.feedforward = bool(feedforward)
        self.reference = _Reference(trajectory, self.dt, duration, feedforward=self.feedforward)
        self._stall = np.array(arm_ctrl.params.stall_torques(), float)
        self._no_load = np.array(arm_ctrl.params.no_load_speeds(), float)
        self._sel = (None if measured_modes_per_link is None else
                     mode_selection(measured_modes_per_link, arm_ctrl.modes_per_link))
        self._swi = _SWITCHING[switching]
        self.reset()

    def reset(self, qd_f_hat=None):
        """Back to t = 0; x̂1 starts at the first measurement, x̂2 at ``qd_f_hat`` (0)."""
        self.smc.reset()
        self.observer.reset(None, qd_f_hat)
        self._first = True
        nj = self.arm.n_joints
        self.last_tau = np.zeros(nj)

    def step(self, t, q_r, qd_r, q_f_meas) -> StepResult:
        q_f = np.asarray(q_f_meas, dtype=float)
        if self._sel is not None and q_f.shape[0] != self.arm.n_modes:
            q_f = q_f[self._sel]
        q_r = np.ascontiguousarray(q_r, dtype=float)
        qd_r = np.ascontiguousarray(qd_r, dtype=float)
        q_f = np.ascontiguousarray(q_f)
        qref, qdref, qddref, tau_ff, use_ff = self.reference.with_feedforward(t)
        nj = q_r.shape[0]
        u_raw, u, sat, s = np.empty(nj), np.empty(nj), np.empty(nj, np.bool_), np.empty(nj)
        m, o, c = self.smc.model, self.observer, self.smc
        _closed_loop_step(m.km, m.m_lo, m.m_hi, m.i_p, m.use_range, q_r, qd_r, q_f,
                          qref, qdref, qddref, tau_ff, use_ff, c.lam, c.lambda_prime, c.K, c.phi,
                          self._swi,
                          c.varying_phi, c.phi0, c.k_phi, self.dt, self.observer_on, self._first,
                          o.x1, o.x2, o.fhat, o.gains, self._stall, self._no_load, u_raw, u, sat, s)
        self._first = False
        self.last_tau = u
        return StepResult(u, u_raw, s, sat, o.x2.copy(), o.x1.copy(), qref, qdref)


class ComputedTorqueController:
    """Baseline: PD + computed torque on the rigid part of the nominal model.

    u = M_rr(q_r, 0)[q̈_ref − K_d ė − K_p e] + N_r(q_r, 0, q̇_r, 0) (modes ignored).
    """

    def __init__(self, arm_ctrl: FlexibleArm, trajectory, *, control_period=1e-3, kp=100.0,
                 kd=20.0, payload=None, duration=None):
        self.arm = arm_ctrl
        self.model = _NominalModel(arm_ctrl, payload if payload is None or np.ndim(payload) == 0
                                   else 0.5 * (payload[0] + payload[1]))
        self.dt = float(control_period)
        self.kp = _per_joint(kp, arm_ctrl.n_joints, "kp")
        self.kd = _per_joint(kd, arm_ctrl.n_joints, "kd")
        self.reference = _Reference(trajectory, self.dt, duration)
        self.trajectory = trajectory

    def reset(self):
        pass

    def step(self, t, q_r, qd_r, q_f_meas=None) -> StepResult:
        m, nj = self.model, self.arm.n_joints
        qref, qdref, qddref = self.reference(t)
        n = m.nj + m.nf
        q, qd = np.zeros(n), np.zeros(n)
        q[:nj], qd[:nj] = q_r, qd_r
        M, h = np.empty((n, n)), np.empty(n)
        kernels.mass_bias(q, qd, m.km, m.mid_mass, m.i_p, M, h, np.empty(3))
        v = qddref - self.kd * (qd[:nj] - qdref) - self.kp * (q[:nj] - qref)
        u_raw = M[:nj, :nj] @ v + h[:nj]
        u, sat = motor_clamp(self.arm, u_raw, qd[:nj])
        z = np.zeros(m.nf)
        return StepResult(u, u_raw, np.zeros(nj), sat, z, z, qref, qdref)


def prescribed_motion(arm: FlexibleArm, traj, dt, duration=None, q_f0=None, qd_f0=None):
    """Open-loop inverse dynamics along a prescribed joint motion (MLCC open-loop steps 2–4).

    q_r, q̇_r, q̈_r = the reference; q_f from eq. 2-II, q̈_f = −M_ff⁻¹(M_fr q̈_r + N_f),
    integrated with RK4 at ``dt`` from rest (or q_f0, qd_f0); τ = M_rr q̈_r + M_rf q̈_f + N_r
    (eq. 2-I). Returns a dict: t (N+1,), q, qd, qdd (N+1, n_dof), tau (N+1, n_joints).
    """
    T = traj.duration if duration is None else float(duration)
    nsteps = int(round(T / dt))
    th = np.arange(2 * nsteps + 3) * (0.5 * dt)
    qr, qdr, qddr = (np.ascontiguousarray(a) for a in traj.sample(th))
    n, nj, nf = arm.n_dof, arm.n_joints, arm.n_modes
    out = {k: np.empty((nsteps + 1, n)) for k in ("q", "qd", "qdd")}
    tau = np.empty((nsteps + 1, nj))
    f0 = np.zeros(nf) if q_f0 is None else np.asarray(q_f0, float)
    fd0 = np.zeros(nf) if qd_f0 is None else np.asarray(qd_f0, float)
    _prescribed(arm.kernel_model, float(arm.payload_mass), float(arm.payload_inertia), qr, qdr,
                qddr, float(dt), nsteps, f0, fd0, out["q"], out["qd"], out["qdd"], tau)
    out["t"] = np.arange(nsteps + 1) * dt
    out["tau"] = tau
    return out


class OpenLoopController:
    """The MLCC paper's open-loop case: the inverse-dynamics torque of the desired motion.

    ``torque(t)`` (zero-order hold on the grid; the final value after the end),
    ``torque_at(k)``; ``step(...)`` has the ClosedLoopController signature (ignores
    measurements) and clamps to the motor envelope at the measured q̇_r.
    """

    def __init__(self, arm_ctrl: FlexibleArm, trajectory, *, control_period=1e-3, duration=None):
        self.arm = arm_ctrl
        self.dt = float(control_period)
        self.trajectory = trajectory
        self.motion = prescribed_motion(arm_ctrl, trajectory, self.dt, duration)
        self.tau = self.motion["tau"]
        self.reference = _Reference(trajectory, self.dt, duration)

    def reset(self):
        pass

    def torque_at(self, k: int) -> np.ndarray:
        return self.tau[min(max(int(k), 0), self.tau.shape[0] - 1)]

    def torque(self, t) -> np.ndarray:
        return self.torque_at(int(math.floor(t / self.dt + 1e-9)))

    def step(self, t, q_r, qd_r, q_f_meas=None) -> StepResult:
        nj = self.arm.n_joints
        u_raw = self.torque(t).copy()
        u, sat = motor_clamp(self.arm, u_raw, np.asarray(qd_r, float))
        qref, qdref, _ = self.reference(t)
        z = np.zeros(self.arm.n_modes)
        return StepResult(u, u_raw, np.zeros(nj), sat, z, z, qref, qdref)


def simulate_closed_loop(plant_arm: FlexibleArm, controller, duration, control_period=1e-3,
                         substeps=DEFAULT_SUBSTEPS, q0=None) -> dict:
    """In-process loop: sample the plant → controller.step → plant.step(τ) (deterministic).

    ``controller.dt`` must equal ``control_period``. q_f is passed in the plant's
    layout; controllers select their modes. Arrays (one row per sample k, t_k = k dt):
    t, q, qd (plant state at t_k), tau (applied over [t_k, t_k+1)), tau_raw, s,
    qd_f_hat, q_f_hat, tip, tip_ref, saturated.
    """
    dt = float(control_period)
    if hasattr(controller, "dt") and abs(controller.dt - dt) > 1e-15:
        raise ValueError(f"controller period {controller.dt} != control_period {dt}")
    sim = Simulator(plant_arm, dt, substeps=substeps)
    traj = controller.trajectory
    if q0 is None:
        q0 = np.asarray(traj.sample(0.0)[0], float)
    sim.reset(q0)
    sel = None  # plant modes → controller modes, unless the controller selects them itself
    if isinstance(controller, ClosedLoopController) and controller._sel is None \
            and plant_arm.modes_per_link != controller.arm.modes_per_link:
        sel = mode_selection(plant_arm.modes_per_link, controller.arm.modes_per_link)
    controller.reset()
    nsteps = int(round(duration / dt))
    nj, n = plant_arm.n_joints, plant_arm.n_dof
    rec = {"t": np.arange(nsteps + 1) * dt, "q": np.empty((nsteps + 1, n)),
           "qd": np.empty((nsteps + 1, n)), "tau": np.empty((nsteps + 1, nj)),
           "tau_raw": np.empty((nsteps + 1, nj)), "s": np.empty((nsteps + 1, nj)),
           "saturated": np.empty((nsteps + 1, nj), bool)}
    qfh = []
    qffh = []
    for k in range(nsteps + 1):
        q, qd = sim.q, sim.qd
        rec["q"][k], rec["qd"][k] = q, qd
        q_f = q[nj:] if sel is None else q[nj:][sel]
        r = controller.step(k * dt, q[:nj], qd[:nj], q_f)
        rec["tau_raw"][k], rec["s"][k], rec["saturated"][k] = r.tau_raw, r.s, r.saturated
        qfh.append(r.qd_f_hat)
        qffh.append(r.q_f_hat)
        if k < nsteps:
            rec["tau"][k] = sim.step(r.tau)
        else:
            rec["tau"][k] = r.tau
    rec["qd_f_hat"] = np.array(qfh)
    rec["q_f_hat"] = np.array(qffh)
    out3 = np.empty(3)
    M, h = np.empty((n, n)), np.empty(n)
    tip = np.empty((nsteps + 1, 2))
    for k in range(nsteps + 1):
        kernels.mass_bias(rec["q"][k], rec["qd"][k], plant_arm.kernel_model,
                           plant_arm.payload_mass, plant_arm.payload_inertia, M, h, out3)
        tip[k] = out3[:2]
    rec["tip"] = tip
    lengths = [lp.length for lp in plant_arm.params.links]
    qref = traj.sample(rec["t"])[0]
    th = np.cumsum(qref, axis=1)
    rec["tip_ref"] = np.stack([np.cos(th) @ lengths, np.sin(th) @ lengths], axis=1)
    rec["tip_error"] = np.linalg.norm(rec["tip"] - rec["tip_ref"], axis=1)
    return rec
