"""The compiled control law: sliding-mode control of the rigid part (MLCC paper eq. 8–31).

Sliding surface, eq. 8, with e = q − q_ref, q_f,ref = 0 and Λ' (n_joints × n_modes)::

    s = (ė_r + Λ' ė_f) + λ (e_r + Λ' e_f)
    ṡ = q̈_r − q̈_ref + λ (ė_r + Λ' ė_f) + Λ' q̈_f          (Λ' q̈_f: a disturbance, eq. 10)

Asking ``q̈_r = q̈_ref − λ (ė_r + Λ' ė_f) − K sat(s/Φ)`` (eq. 12, with the
boundary layer of eq. 27) and eliminating q̈_r with eq. 4
(:mod:`flexarm_control.nominal`) gives::

    u = M̂ [q̈_ref − λ (ė_r + Λ' ė_f) − K sat(s/Φ)] + N̂            (eq. 15/27; eq. 14's q̇_ref is q̈_ref)

(the extracted eq. 13–15 have sign typos; this is re-derived from eq. 2).
Feed-forward of planned torques: a reference that carries torques τ_ff(t) (a
waypoints table with tau columns, e.g. the Robotica 2009 optimal torques) can
supply the model terms::

    u = τ_ff + M̂ [−λ (ė_r + Λ' ė_f) − K sat(s/Φ)]                   (eq. 27 with τ_ff for M̂ q̈_ref + N̂)

If τ_ff is the inverse-dynamics torque of the reference, M̄(q_ref) q̈_ref + N̄(q_ref, q̇_ref),
and the model is exact, this is eq. 27 on the reference (e = 0): ṡ = −K sat(s/Φ);
off it the difference τ_ff − (M̂ q̈_ref + N̂) is O(e), a smooth disturbance. The motor
clamp and the observer are unchanged (the observer sees the applied torque).

With the exact model, ṡ = −K sat(s/Φ) + Λ' q̈_f: outside the layer |s| falls
at ≥ K − |Λ' q̈_f|; inside, ṡ + (K/Φ) s = Λ' q̈_f (eq. 30, a first-order
low-pass of bandwidth K/Φ). λ, K, Φ are per joint (diagonal). The time-varying
layer (``varying_phi``): Φ̇ = −λ(Φ − Φ_0) + k_Φ |q̈_ref| per joint (eq. 31).

:func:`control_step` is one control sample (observer → law → motor clamp → f̂):
the controller node's per-sample path and the compiled trial runner both call it.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Sequence

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, jit_cache, kernels
from flexarm_sim.motor import MotorLimits

from . import nominal, observer
from .nominal import NominalModelData
from .observer import ObserverGains


class SmcGains(NamedTuple):
    """Gains of the sliding-mode law, per joint."""
    lam: np.ndarray           # (nj,) λ of the sliding surface, eq. 8
    lambda_prime: np.ndarray  # (nj, nf) Λ'
    K: np.ndarray             # (nj,) switching gain, eq. 27
    phi_min: np.ndarray       # (nj,) Φ_0, the boundary layer (its floor with varying_phi)
    k_phi: np.ndarray         # (nj,) gain of the time-varying layer
    switching: int            # 0: sat(s/Φ) (eq. 27), 1: sign(s) (eq. 15)
    varying_phi: bool


class ControlLaw(NamedTuple):
    """Everything constant of a closed-loop controller (SMC + observer + motor clamp)."""
    model: NominalModelData
    gains: SmcGains
    observer: ObserverGains
    observer_on: bool
    motor: MotorLimits        # the motors' envelopes (the clamp)
    dt: float                 # control period


class ControllerState(NamedTuple):
    """What a controller carries from sample to sample, and the outputs of the last one."""
    x1: np.ndarray            # (nf,) observer estimate of q_f
    x2: np.ndarray            # (nf,) observer estimate of q̇_f
    fhat: np.ndarray          # (nf,) f̂ for the next observer step
    phi: np.ndarray           # (nj,) boundary-layer width Φ
    first: np.ndarray         # (1,) bool: the next sample is the first after a reset
    v: np.ndarray             # (nj,) scratch: the bracket of eq. 27
    u_raw: np.ndarray         # (nj,) law output
    u: np.ndarray             # (nj,) clamped torque
    s: np.ndarray             # (nj,) sliding variable
    saturated: np.ndarray     # (nj,) bool: u_raw left the envelope


class Reference(NamedTuple):
    """A reference sampled at the control samples (one row per sample)."""
    q: np.ndarray             # (k, nj)
    qd: np.ndarray            # (k, nj)
    qdd: np.ndarray           # (k, nj)
    ff: np.ndarray            # (k, nj) feed-forward torques
    ff_on: np.ndarray         # (k,) bool: the feed-forward law applies


def controller_state(phi, x1, x2, fhat) -> ControllerState:
    """A :class:`ControllerState` around the given Φ and observer arrays (shared, not copied)."""
    nj = phi.shape[0]
    return ControllerState(x1, x2, fhat, phi, np.ones(1, np.bool_), *(np.zeros(nj) for _ in range(4)),
                           np.zeros(nj, np.bool_))


# ----------------------------------------------------------------- Λ' and mode layouts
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
    """Λ' as an (n_joints × n_modes) matrix; a scalar or a per-joint vector couples link i's
    modes to joint i."""
    nj, nm = len(modes_per_link), int(sum(modes_per_link))
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 or arr.shape == (nj,):
        out = np.zeros((nj, nm))
        values = np.broadcast_to(arr, (nj,))
        off = 0
        for i, m in enumerate(modes_per_link):
            out[i, off:off + m] = values[i]
            off += m
        return out
    if arr.shape != (nj, nm):
        raise ValueError(f"lambda_prime must be a scalar, ({nj},) or ({nj}, {nm}), got {arr.shape}")
    return np.ascontiguousarray(arr)


def tip_slope_coupling(arm: FlexibleArm, gain: float = 1.0) -> np.ndarray:
    """Λ' that makes e_r + Λ' q_f the tip-direction error: Λ'[i+1, link i modes] = φ'_i(L).

    For pinned–pinned links, tip(q) = rigid_tip(q_1, q_2 + α_1, …) exactly with
    α_i = φ'_i(L)·q_f,i (the tip slope rotating link i+1). Non-collocated: see
    :mod:`flexarm_control.defaults`.
    """
    out = np.zeros((arm.n_joints, arm.n_modes))
    off = 0
    for i, link in enumerate(arm.links):
        if i + 1 < arm.n_joints:
            out[i + 1:, off:off + link.n_modes] = gain * np.asarray(link.tip_slope)
        off += link.n_modes
    return out


# ----------------------------------------------------------------- compiled law
@njit(cache=True, nogil=True, inline='always')
def smc_law(gains, state, Mhat, Nhat, q_r, qd_r, q_f, qd_f, ref, k):
    """Eq. 8 and 27: state.u_raw = M̂[q̈_ref − λ(ė_r + Λ'ė_f) − K sat(s/Φ)] + N̂, state.s = s.

    e = q − q_ref with the reference of row k of ``ref`` (also q̈_ref and τ_ff); Φ from
    state.phi. With ``ref.ff_on[k]`` the feed-forward form u = τ_ff + M̂[−λ(ė_r + Λ'ė_f) − K sat(s/Φ)]
    (the planned torque replaces the model terms M̂ q̈_ref + N̂ of eq. 27).
    """
    lam, lamp, K, phi, s, v = gains.lam, gains.lambda_prime, gains.K, state.phi, state.s, state.v
    u, q_ref, qd_ref, qdd_ref, ff = state.u_raw, ref.q, ref.qd, ref.qdd, ref.ff
    nj = q_r.shape[0]
    nf = q_f.shape[0]
    switching = gains.switching
    use_ff = ref.ff_on[k]
    for i in range(nj):
        yd = qd_r[i] - qd_ref[k, i]
        y = q_r[i] - q_ref[k, i]
        for j in range(nf):
            yd += lamp[i, j] * qd_f[j]
            y += lamp[i, j] * q_f[j]
        s[i] = yd + lam[i] * y
        if switching == 1:
            sw = 1.0 if s[i] > 0.0 else (-1.0 if s[i] < 0.0 else 0.0)
        else:
            sw = min(max(s[i] / phi[i], -1.0), 1.0)
        if use_ff:
            v[i] = -lam[i] * yd - K[i] * sw
        else:
            v[i] = qdd_ref[k, i] - lam[i] * yd - K[i] * sw
    for i in range(nj):
        acc = ff[k, i] if use_ff else Nhat[i]
        for j in range(nj):
            acc += Mhat[i, j] * v[j]
        u[i] = acc


@njit(cache=True, nogil=True, inline='always')
def control_step(law, state, ws, q_r, qd_r, q_f, ref, k):
    """One control sample at reference row k: observer update (eq. 35) → SMC law (eq. 27) →
    motor clamp (eq. 42–43) → f̂ for the next observer step → Φ (eq. 31). Results in
    state.u (clamped), state.u_raw, state.s, state.saturated; estimates in state.x1, state.x2;
    ws: a :class:`~flexarm_control.nominal.NominalWorkspace` of the law's model."""
    nj = q_r.shape[0]
    nf = q_f.shape[0]
    x1, x2, fhat, u = state.x1, state.x2, state.fhat, state.u
    observer_on = law.observer_on
    if state.first[0]:
        for i in range(nf):
            x1[i] = q_f[i]
    elif observer_on:
        observer.observer_update(q_f, x1, x2, fhat, law.observer)
    q, qd = ws.q, ws.qd
    for i in range(nj):
        q[i] = q_r[i]
        qd[i] = qd_r[i]
    for i in range(nf):
        q[nj + i] = q_f[i]
        qd[nj + i] = x2[i]
    nominal.model_eval(law.model, ws)
    smc_law(law.gains, state, ws.Mhat, ws.Nhat, q_r, qd_r, q_f, x2, ref, k)
    kernels.clamp_torques(state.u_raw, qd_r, law.motor, u, state.saturated)
    if nf > 0 and observer_on:
        observer.flex_accel(ws.M, ws.h, u, fhat, ws, law.model.km)
    g = law.gains
    if g.varying_phi:
        phi, lam, phi_min, k_phi, qdd_ref, dt = state.phi, g.lam, g.phi_min, g.k_phi, ref.qdd, law.dt
        for i in range(nj):
            a = math.exp(-dt * lam[i])
            phi[i] = phi_min[i] + (phi[i] - phi_min[i]) * a + dt * k_phi[i] * abs(qdd_ref[k, i])
    state.first[0] = False


@njit(cache=True, nogil=True)
def control_sample(law, state, ws, q_r, qd_r, q_f, ref, k):
    """:func:`control_step` as one call from Python, for any reference (ws: a
    :class:`~flexarm_control.nominal.NominalWorkspace` the caller keeps)."""
    control_step(law, state, ws, q_r, qd_r, q_f, ref, k)


@njit(cache=True, nogil=True)
def control_samples(law, state, ws, q_r, qd_r, q_f, ref, k):
    """:func:`control_step` once per ``next()``, a generator: before each ``next()`` the caller
    writes the sample into q_r, qd_r, q_f and its row of ``ref`` into k[0]. The arguments are
    typed and unboxed once, when the generator is made; :func:`control_sample` does that at every
    call, for the law's, state's and workspace's many arrays several times the law's own time."""
    while True:
        control_step(law, state, ws, q_r, qd_r, q_f, ref, k[0])
        yield True


jit_cache.refresh_on_change(__name__, depends_on=(kernels, nominal, observer))
