"""Tip-tracking two-degree-of-freedom control: slow-model feed-forward + compliant joint loop.

Siciliano & Book's composite control, slow part (MLCC paper eq. 2 partitioned as in
:mod:`flexarm_control.nominal`): offline, :func:`flexarm_control.quasi_static.slow_reference`
gives the deflection-compensated joint reference q_d(t) (the deflected tip of the
quasi-static model on the rigid reference's tip path) and the slow torque τ_ff(t). Online,
per control sample, a collocated joint loop well below the first flexible mode::

    v   = −ω² (q_r − q_d) − 2 ζ ω (q̇_r − q̇_d)
    y  ← y + a (M_rr(q_d, f̄) v − y),   a = 1 − exp(−2π f_c Δt)        (first-order roll-off)
    u   = clamp(τ_ff + y)                                          (motor envelope, eq. 42–43)

M_rr scales the PD so each joint loop has the bandwidth ω about the reference; the
roll-off at f_c keeps the loop's output away from the higher modes. The loop is
collocated (joint angles and rates only), so it is passive with respect to the
flexible modes; ω is chosen below the first locked-joint mode of the nominal model
(:func:`loop_bandwidth`). :func:`tip_tracking_step` is the one per-sample law: the
controller node's ``step`` and the compiled trial runner both call it.

With payload identification (:func:`identified_step`, issue 12 item 2) the slow reference is
computed on a payload grid m_0 < … < m_{G-1}; each sample the measured modal amplitudes enter
the least-squares fit of :mod:`flexarm_control.payload_identification` against f̄(t_k; m_g), the
payload in use m_u blends the prior and the estimate by their variances, and the row of
(q_d, q̇_d, τ_ff, M_rr) is interpolated linearly in m between the two grid payloads around m_u
(M and h are affine in the payload mass, f̄ nearly so) before :func:`tip_tracking_step`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

from flexarm_sim import FlexibleArm, jit_cache, kernels
from flexarm_sim.motor import MotorLimits

from . import payload_identification, quasi_static
from .controllers import SampledReference, StepResult, motor_limits
from .payload_identification import PayloadTemplates, identifier_sums, templates_on_grid


class TipTrackingLaw(NamedTuple):
    """Constants of the online law."""
    omega: float             # joint-loop bandwidth ω (rad/s)
    zeta: float              # joint-loop damping ratio ζ
    alpha: float             # roll-off filter coefficient a = 1 − exp(−2π f_c Δt)
    motor: MotorLimits       # the motors' envelopes (the clamp)


class TipReference(NamedTuple):
    """The slow reference on the control grid; rows past the last repeat it (at rest)."""
    q: np.ndarray            # (k, nj) q_d
    qd: np.ndarray           # (k, nj) q̇_d
    tau_ff: np.ndarray       # (k, nj) τ_ff
    Mrr: np.ndarray          # (k, nj, nj) M_rr(q_d, f̄)


class TipTrackingState(NamedTuple):
    """What the law carries from sample to sample, and the outputs of the last sample."""
    y: np.ndarray            # (nj,) roll-off filter state (feedback torque)
    v: np.ndarray            # (nj,) scratch: the PD acceleration
    u_raw: np.ndarray        # (nj,) law output
    u: np.ndarray            # (nj,) clamped torque
    saturated: np.ndarray    # (nj,) bool


def tip_tracking_state(nj) -> TipTrackingState:
    """A zeroed :class:`TipTrackingState` for nj joints."""
    return TipTrackingState(np.zeros(nj), np.zeros(nj), np.zeros(nj), np.zeros(nj), np.zeros(nj, np.bool_))


@njit(cache=True, nogil=True, inline='always')
def tip_tracking_step(law, state, q_r, qd_r, ref, k):
    """One control sample at grid row k (clipped to the table): PD about (q_d, q̇_d) scaled by
    M_rr, roll-off, τ_ff added, motor clamp. Results in state.u, state.u_raw, state.saturated."""
    nj = q_r.shape[0]
    kk = min(k, ref.q.shape[0] - 1)
    w2 = law.omega * law.omega
    c = 2.0 * law.zeta * law.omega
    v, y, u_raw, a = state.v, state.y, state.u_raw, law.alpha
    q_d, qd_d, Mrr, tau_ff = ref.q, ref.qd, ref.Mrr, ref.tau_ff
    for i in range(nj):
        v[i] = -(w2 * (q_r[i] - q_d[kk, i]) + c * (qd_r[i] - qd_d[kk, i]))
    for i in range(nj):
        fb = 0.0
        for j in range(nj):
            fb += Mrr[kk, i, j] * v[j]
        y[i] += a * (fb - y[i])
        u_raw[i] = tau_ff[kk, i] + y[i]
    kernels.clamp_torques(u_raw, qd_r, law.motor, state.u, state.saturated)


@njit(cache=True, nogil=True)
def tip_tracking_sample(law, state, q_r, qd_r, ref, k):
    """:func:`tip_tracking_step` as a call from Python (the controller node's path)."""
    tip_tracking_step(law, state, q_r, qd_r, ref, k)


class PayloadTables(NamedTuple):
    """The slow reference on a payload grid: row g is :class:`TipReference` for payload m_g."""
    q: np.ndarray            # (G, k, nj)
    qd: np.ndarray           # (G, k, nj)
    tau_ff: np.ndarray       # (G, k, nj)
    Mrr: np.ndarray          # (G, k, nj, nj)


class IdentificationLaw(NamedTuple):
    """Constants of the identification: templates, measured modes, prior, switch-over."""
    templates: PayloadTemplates
    sel: np.ndarray          # (nm,) int64: the controller's modes in the fit (the templates' columns)
    prior: float             # payload_estimate (kg)
    prior_std: float         # its standard deviation σ_0 (kg)
    start_row: int           # samples before this one use the prior alone


class IdentificationState(NamedTuple):
    """The identifier's running sums, scratch, the interpolated row, and its last output."""
    sums: payload_identification.IdentifierSums
    y: np.ndarray            # (nm,) scratch: the measured amplitudes in the fit
    row: TipReference        # (1, ...) the feed-forward row at the payload in use
    out: np.ndarray          # (4,) m̂, σ_m, payload in use m_u, samples in the fit


def identification_state(n_grid, nm, nj) -> IdentificationState:
    """A zeroed :class:`IdentificationState`."""
    row = TipReference(np.zeros((1, nj)), np.zeros((1, nj)), np.zeros((1, nj)), np.zeros((1, nj, nj)))
    return IdentificationState(identifier_sums(n_grid), np.zeros(nm), row, np.zeros(4))


@njit(cache=True, nogil=True, inline='always')
def payload_in_use(ident, m_hat, std, k):
    """m_u: the prior until ``start_row``, then the precision-weighted blend of the prior and m̂,
    m_u = m_0 + σ_0² / (σ_0² + σ_m²) (m̂ − m_0), clipped to the payload grid."""
    masses = ident.templates.masses
    m_u = ident.prior
    if k >= ident.start_row and np.isfinite(m_hat) and np.isfinite(std):
        v0 = ident.prior_std * ident.prior_std
        m_u = ident.prior + v0 / (v0 + std * std) * (m_hat - ident.prior)
    return min(max(m_u, masses[0]), masses[masses.shape[0] - 1])


@njit(cache=True, nogil=True, inline='always')
def interpolate_row(masses, tables, m, k, row):
    """row ← the tables at grid row k (clipped), linear in m between the two grid payloads around m."""
    G = masses.shape[0]
    kk = min(k, tables.q.shape[1] - 1)
    g = 0
    while g < G - 2 and m > masses[g + 1]:
        g += 1
    s = (m - masses[g]) / (masses[g + 1] - masses[g])
    nj = tables.q.shape[2]
    for i in range(nj):
        row.q[0, i] = (1.0 - s) * tables.q[g, kk, i] + s * tables.q[g + 1, kk, i]
        row.qd[0, i] = (1.0 - s) * tables.qd[g, kk, i] + s * tables.qd[g + 1, kk, i]
        row.tau_ff[0, i] = (1.0 - s) * tables.tau_ff[g, kk, i] + s * tables.tau_ff[g + 1, kk, i]
        for j in range(nj):
            row.Mrr[0, i, j] = (1.0 - s) * tables.Mrr[g, kk, i, j] + s * tables.Mrr[g + 1, kk, i, j]


@njit(cache=True, nogil=True, inline='always')
def identified_step(law, ident, istate, state, q_r, qd_r, q_f, tables, k):
    """One control sample with identification: q_f's fitted modes into the least-squares sums
    (:func:`payload_identification.accumulate`), the estimate, the payload in use
    (:func:`payload_in_use`), the feed-forward interpolated there, :func:`tip_tracking_step`."""
    y, sel = istate.y, ident.sel
    for j in range(sel.shape[0]):
        y[j] = q_f[sel[j]]
    payload_identification.accumulate(ident.templates, istate.sums, k, y)
    m_hat, std, _, n = payload_identification.estimate(ident.templates, istate.sums)
    m_u = payload_in_use(ident, m_hat, std, k)
    interpolate_row(ident.templates.masses, tables, m_u, k, istate.row)
    tip_tracking_step(law, state, q_r, qd_r, istate.row, 0)
    out = istate.out
    out[0], out[1], out[2], out[3] = m_hat, std, m_u, n


@njit(cache=True, nogil=True)
def identified_sample(law, ident, istate, state, q_r, qd_r, q_f, tables, k):
    """:func:`identified_step` as a call from Python (the controller node's path)."""
    identified_step(law, ident, istate, state, q_r, qd_r, q_f, tables, k)


jit_cache.refresh_on_change(__name__, depends_on=(kernels, payload_identification))


def loop_bandwidth(arm: FlexibleArm, q_r, ratio: float) -> float:
    """ω = ratio × the first locked-joint natural frequency (rad/s) of ``arm`` at joint angles q_r."""
    q = np.zeros(arm.n_dof)
    q[:arm.n_joints] = q_r
    if arm.n_modes == 0:
        raise ValueError("tip_tracking needs a nominal model with modes (modes_per_link >= 1) "
                         "to place its joint loop below the first mode, or an explicit omega")
    return float(ratio * arm.natural_frequencies(q)[0])


class Identification(NamedTuple):
    """What a controller with payload identification carries (see :func:`build_identification`)."""
    law: IdentificationLaw
    tables: PayloadTables
    state: IdentificationState


def build_identification(arm_ctrl: FlexibleArm, trajectory, dt, rows, iterations, *, prior, grid,
                         prior_std, start, modes="all") -> Identification:
    """The offline part on the payload grid ``grid`` (kg; cached per payload by
    :func:`quasi_static.slow_reference`): feed-forward tables and the identifier's templates
    f̄(t_k; m_g) over the motion's samples, of the modes ``modes`` (all, or link1: the first
    link's modes only)."""
    grid = np.asarray(grid, dtype=float)
    # the payload mass comes from ``payload``: one arm for every prior, so that the cache serves
    # the grid to every controller of a search (results equal those of any arm carrying another mass)
    grid_arm = arm_ctrl.with_payload(0.0, arm_ctrl.payload_inertia)
    slow = [quasi_static.slow_reference(grid_arm, trajectory, dt, rows, iterations, payload=float(m))
            for m in grid]
    tables = PayloadTables(*(np.ascontiguousarray(np.stack([getattr(s, a) for s in slow]))
                             for a in ("q", "qd", "tau_ff", "Mrr")))
    n_fit = min(rows, int(round(trajectory.duration / dt)) + 1)  # at rest after the motion f̄ = 0
    sel = np.arange(arm_ctrl.n_modes if modes == "all" else arm_ctrl.links[0].n_modes, dtype=np.int64)
    by_mass = {float(m): s.f for m, s in zip(grid, slow)}
    templates = templates_on_grid(lambda m: by_mass[m][:n_fit][:, sel], grid)
    law = IdentificationLaw(templates, sel, float(prior), float(prior_std), int(round(float(start) / dt)))
    return Identification(law, tables, identification_state(grid.size, sel.size, arm_ctrl.n_joints))


class TipTrackingController:
    """Slow-model feed-forward on the deflection-compensated reference + compliant joint loop.

    ``arm_ctrl``: the nominal model (its payload: ``payload``, default the arm's own);
    ``omega`` (rad/s; 0: ``bandwidth_ratio`` × the nominal model's first locked-joint mode
    at the start of the reference), ``zeta``, ``rolloff_hz`` (f_c), ``iterations`` (f̄ ↔ q_d
    alternations). The offline part is computed here (cached per payload and reference, see
    :func:`flexarm_control.quasi_static.slow_reference`); ``reset`` and ``step`` allocate
    nothing in the law. ``step(t, q_r, qd_r, q_f_meas)``: an off-grid t takes the nearest
    control sample's row; q_f_meas (the measured modal amplitudes, the controller's modes) is
    used only by the payload identification: ``identification`` = the keyword arguments of
    :func:`build_identification` (grid, prior_std, start, modes; the prior is ``payload``),
    or None. With it the feed-forward follows the payload in use (:func:`identified_step`),
    and :attr:`payload_estimate` is the last (m̂, σ_m, m_u, samples).
    """

    measured_selection = None

    def __init__(self, arm_ctrl: FlexibleArm, trajectory, *, control_period=1e-3, payload=None,
                 duration=None, omega=0.0, bandwidth_ratio=1.0 / 3.0, zeta=1.0, rolloff_hz=20.0,
                 iterations=3, identification=None):
        self.arm = arm_ctrl
        self.dt = float(control_period)
        self.trajectory = trajectory
        self.payload = float(arm_ctrl.payload_mass if payload is None else payload)
        nominal = arm_ctrl.with_payload(self.payload, arm_ctrl.payload_inertia)
        self.omega = float(omega) if omega > 0.0 else loop_bandwidth(nominal, trajectory.q_start,
                                                                     bandwidth_ratio)
        T = trajectory.duration if duration is None else float(duration)
        rows = min(int(round(T / self.dt)) + 2, int(round(trajectory.duration / self.dt)) + 3)
        self.slow = quasi_static.slow_reference(nominal, trajectory, self.dt, rows, iterations)
        s = self.slow
        self.grid = TipReference(s.q, s.qd, s.tau_ff, s.Mrr)
        self.reference = SampledReference(trajectory, self.dt, duration)  # the rigid reference
        alpha = 1.0 - math.exp(-2.0 * math.pi * float(rolloff_hz) * self.dt)
        self.law = TipTrackingLaw(self.omega, float(zeta), alpha, motor_limits(arm_ctrl))
        self.state = tip_tracking_state(arm_ctrl.n_joints)
        self.identification = None
        if identification is not None:
            self.identification = build_identification(nominal, trajectory, self.dt, rows, iterations,
                                                       prior=self.payload, **identification)
        self._zeros = np.zeros(arm_ctrl.n_modes)
        self.reset()

    def reset(self):
        """Back to t = 0: the roll-off filter and the last torque at zero."""
        for a in (self.state.y, self.state.u, self.state.u_raw):
            a[:] = 0.0
        if self.identification is not None:
            for a in (*self.identification.state.sums, self.identification.state.out):
                a[:] = 0.0

    @property
    def payload_estimate(self):
        """(m̂, σ_m, payload in use, samples) after the last sample; None without identification."""
        if self.identification is None:
            return None
        return tuple(float(v) for v in self.identification.state.out)

    @property
    def last_tau(self) -> np.ndarray:
        """The clamped torque of the last sample (zeros after a reset)."""
        return self.state.u.copy()

    def row_index(self, t) -> int:
        """The grid row of time t (nearest control sample, 0 before the start)."""
        return max(0, int(round(float(t) / self.dt)))

    def step(self, t, q_r, qd_r, q_f_meas=None) -> StepResult:
        """One control sample at time t (:func:`tip_tracking_step`)."""
        st, idn = self.state, self.identification
        q_r, qd_r = np.ascontiguousarray(q_r, dtype=float), np.ascontiguousarray(qd_r, dtype=float)
        if idn is None:
            tip_tracking_sample(self.law, st, q_r, qd_r, self.grid, self.row_index(t))
        else:
            q_f = np.ascontiguousarray(q_f_meas, dtype=float)
            if q_f.shape != (self.arm.n_modes,):
                raise ValueError(f"measured modal amplitudes: {self.arm.n_modes} values expected, "
                                 f"got shape {q_f.shape}")
            identified_sample(self.law, idn.law, idn.state, st, q_r, qd_r, q_f, idn.tables, self.row_index(t))
        q_ref, qd_ref, _ = self.reference(t)
        nj = self.arm.n_joints
        return StepResult(st.u.copy(), st.u_raw.copy(), np.zeros(nj), st.saturated.copy(),
                          self._zeros.copy(), self._zeros.copy(), q_ref, qd_ref)
