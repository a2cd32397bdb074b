"""The controllers: sliding-mode control with observer (MLCC paper eq. 8–41), the paper's
open-loop case (the inverse-dynamics torque of the desired motion) and a computed-torque
baseline. Each has ``reset()`` and ``step(t, q_r, qd_r, q_f_meas) -> StepResult`` (one
control sample, the controller node's path); :mod:`flexarm_control.closed_loop` runs
whole trials.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from flexarm_sim import FlexibleArm, kernels
from flexarm_sim.prescribed import prescribed_motion

from .defaults import (DEFAULT_K, DEFAULT_LAMBDA, DEFAULT_LAMBDA_P, DEFAULT_OBSERVER_GAINS,
                       DEFAULT_PHI, SWITCHING)
from .law import (ControlLaw, Reference, SmcGains, control_sample, control_samples, controller_state,
                  lambda_prime_matrix, mode_selection, smc_law)
from .nominal import NominalModel
from .observer import SlidingModeObserver


class StepResult(NamedTuple):
    """One control sample's output (what the controller node publishes)."""
    tau: np.ndarray         # clamped torque (what the motors can deliver)
    tau_raw: np.ndarray     # controller output before the clamp
    s: np.ndarray           # sliding variable per joint (zeros for non-SMC controllers)
    saturated: np.ndarray   # bool per joint: tau_raw left the envelope
    qd_f_hat: np.ndarray    # observer estimate of q̇_f (controller modes)
    q_f_hat: np.ndarray     # observer estimate of q_f
    q_ref: np.ndarray
    qd_ref: np.ndarray


#: the longest torque table (control periods) an OpenLoopController computes
MAX_TABLE_SAMPLES = 10**6


def _per_joint(value, nj, name):
    arr = np.broadcast_to(np.asarray(value, dtype=float), (nj,)).copy()
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def motor_limits(arm: FlexibleArm):
    """The envelopes of the arm's motors, one per joint (:class:`flexarm_sim.motor.MotorLimits`)."""
    return arm.params.motor_limits()


class SampledReference:
    """A trajectory sampled once on the control grid t_k = k dt, 0 <= t_k <= duration + dt,
    with an off-grid fallback.

    ``grid`` is the :class:`~flexarm_control.law.Reference` of the rows up to the first one
    after the motion (t > trajectory.duration): from there on every row is that one (the end
    state at rest, feed-forward off), so the memory does not grow with ``duration``.
    ``feedforward=True``: the trajectory's feed-forward torques τ_ff(t)
    (``trajectory.feedforward``) are sampled too; they apply while the table
    defines them, 0 ≤ t ≤ duration (:meth:`feedforward`).
    """

    def __init__(self, trajectory, control_period, duration=None, feedforward=False):
        self.trajectory = trajectory
        self.dt = float(control_period)
        T = trajectory.duration if duration is None else float(duration)
        #: rows of the grid, and the ones kept (the last kept row repeats to the end)
        self.rows = int(round(T / self.dt)) + 2
        n = min(self.rows, int(round(trajectory.duration / self.dt)) + 2)
        t = np.arange(n) * self.dt
        q, qd, qdd = (np.ascontiguousarray(a) for a in trajectory.sample(t))
        self.has_ff = bool(feedforward)
        if self.has_ff:
            tau = trajectory.feedforward(t)
            if tau is None:
                raise ValueError("feedforward needs a trajectory with feed-forward torques "
                                 "(a waypoints table with tau columns)")
            ff, ff_on = np.ascontiguousarray(tau, dtype=float), np.ascontiguousarray(t <= trajectory.duration)
        else:
            ff, ff_on = np.zeros_like(q), np.zeros(n, dtype=np.bool_)
        self.grid = Reference(q, qd, qdd, ff, ff_on)

    def index(self, t):
        """The grid row of time t, or None off the grid."""
        k = int(round(t / self.dt))
        if 0 <= k < self.rows and abs(t - k * self.dt) <= 1e-9 * max(1.0, abs(t)):
            return min(k, self.grid.q.shape[0] - 1)
        return None

    def __call__(self, t):
        """(q, q̇, q̈) of the reference at t."""
        ref, k = self.row(t)
        return ref.q[k], ref.qd[k], ref.qdd[k]

    def feedforward(self, t):
        """(τ_ff(t), on): on while feed-forward is enabled and 0 ≤ t ≤ duration."""
        ref, k = self.row(t)
        return ref.ff[k], bool(ref.ff_on[k])

    def row(self, t):
        """(reference, k): the grid and the row of t, or a one-row Reference sampled at t."""
        k = self.index(t)
        if k is not None:
            return self.grid, k
        q, qd, qdd = (np.ascontiguousarray(a, dtype=float).reshape(1, -1)
                      for a in self.trajectory.sample(float(t)))
        if self.has_ff:
            ff = np.ascontiguousarray(self.trajectory.feedforward(float(t)), dtype=float).reshape(1, -1)
            on = 0.0 <= t <= self.trajectory.duration
        else:
            ff, on = self.grid.ff[:1], False
        return Reference(q, qd, qdd, ff, np.array([on])), 0


class SlidingModeController:
    """MLCC eq. 8 + 27: u = M̂[q̈_ref − λ(ė_r + Λ'ė_f) − K sat(s/Φ)] + N̂ (see flexarm_control.law);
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
        if switching not in SWITCHING:
            raise ValueError(f"switching must be one of {sorted(SWITCHING)}, got {switching!r}")
        self.model = NominalModel(arm, payload)
        self.arm = arm
        nj = arm.n_joints
        phi0 = _per_joint(phi, nj, "phi")
        if np.any(phi0 <= 0.0):
            raise ValueError("phi must be > 0")
        self.gains = SmcGains(_per_joint(lam, nj, "lam"), lambda_prime_matrix(lambda_prime, arm.modes_per_link),
                              _per_joint(K, nj, "K"), phi0, _per_joint(k_phi, nj, "k_phi"),
                              SWITCHING[switching], bool(varying_phi))
        self.switching = switching
        self.phi = phi0.copy()
        nf = arm.n_modes
        self._scratch = controller_state(self.phi, np.zeros(nf), np.zeros(nf), np.zeros(nf))
        self._ws = self.model.workspace()

    def reset(self):
        """Φ back to Φ_0."""
        self.phi[:] = self.gains.phi_min

    def control(self, q_r, qd_r, q_f, qd_f, q_ref, qd_ref, qdd_ref, tau_ff=None):
        """(u, s) at one instant (no clamp, no observer; Φ not advanced).

        ``tau_ff``: feed-forward torques; then u = τ_ff + M̂[−λ(ė_r + Λ'ė_f) − K sat(s/Φ)]
        (τ_ff in place of eq. 27's M̂ q̈_ref + N̂).
        """
        st, nj = self._scratch, self.arm.n_joints
        Mhat, Nhat, _, _ = self.model.evaluate(np.concatenate([q_r, q_f]), np.concatenate([qd_r, qd_f]), self._ws)
        use_ff = tau_ff is not None
        row = lambda a: np.ascontiguousarray(a, dtype=float).reshape(1, nj)  # noqa: E731
        ref = Reference(row(q_ref), row(qd_ref), row(qdd_ref), row(tau_ff if use_ff else np.zeros(nj)),
                        np.array([use_ff]))
        c = lambda a: np.ascontiguousarray(a, dtype=float)  # noqa: E731
        smc_law(self.gains, st, Mhat, Nhat, c(q_r), c(qd_r), c(q_f), c(qd_f), ref, 0)
        return st.u_raw.copy(), st.s.copy()


class ClosedLoopController:
    """SMC + observer + motor clamp, one call per control sample.

    ``step(t, q_r, qd_r, q_f_meas)``: q_f_meas has the controller's modes, or
    the ``measured_modes_per_link`` layout (then the first modes of each link
    are selected, ``measured_selection``). The observer is driven by the
    clamped torque this object commanded at the previous sample.

    ``feedforward=True`` (needs a trajectory with feed-forward torques, e.g. a
    waypoints table with tau columns; ValueError otherwise): while
    0 ≤ t ≤ trajectory.duration the law is u = τ_ff(t) + M̂[−λ(ė_r + Λ'ė_f) − K sat(s/Φ)]
    (the planned torque replaces eq. 27's M̂ q̈_ref + N̂); after the motion, where
    the table defines no torque, eq. 27 as usual.

    ``smc_gains``: the keyword arguments of :class:`SlidingModeController` (lam, K, phi,
    lambda_prime, switching, varying_phi, k_phi). ``law`` (constants) and ``state``
    (estimates, Φ, scratch) are what the compiled :func:`flexarm_control.law.control_step`
    takes; the trial runner passes them too.
    """

    def __init__(self, arm_ctrl: FlexibleArm, trajectory, *, control_period=1e-3, payload=None,
                 observer_gains=None, observer=True, measured_modes_per_link=None,
                 duration=None, feedforward=False, **smc_gains):
        self.arm = arm_ctrl
        self.dt = float(control_period)
        self.smc = SlidingModeController(arm_ctrl, payload=payload, **smc_gains)
        gains = dict(DEFAULT_OBSERVER_GAINS, **(observer_gains or {}))
        self.observer = SlidingModeObserver(arm_ctrl, self.dt, payload=payload, **gains)
        self.observer_on = bool(observer)
        self.trajectory = trajectory
        self.feedforward = bool(feedforward)
        self.reference = SampledReference(trajectory, self.dt, duration, feedforward=self.feedforward)
        self.measured_selection = (None if measured_modes_per_link is None else
                                   mode_selection(measured_modes_per_link, arm_ctrl.modes_per_link))
        self.law = ControlLaw(self.smc.model.data, self.smc.gains, self.observer.gains, self.observer_on,
                              motor_limits(arm_ctrl), self.dt)
        o = self.observer
        self.state = controller_state(self.smc.phi, o.x1, o.x2, o.fhat)
        self._workspace = self.smc.model.workspace()
        # the samples on the reference grid go through one control_samples generator (made by
        # prepare()): its inputs
        nj, nf = arm_ctrl.n_joints, arm_ctrl.n_modes
        self._sample = (np.zeros(nj), np.zeros(nj), np.zeros(nf), np.zeros(1, dtype=np.int64))
        self._on_grid = None
        self.reset()

    def prepare(self) -> "ClosedLoopController":
        """Make the compiled per-sample law ready now (numba compiles it, or loads it from its
        cache, for this model's shape the first time): :meth:`step` does it at its first call
        otherwise. The controller node calls it before it answers a sample; the compiled trial
        runner (:func:`flexarm_control.closed_loop.run_closed_loop`) never needs it."""
        if self._on_grid is None:
            self._on_grid = control_samples(self.law, self.state, self._workspace, *self._sample[:3],
                                            self.reference.grid, self._sample[3])
        return self

    def reset(self, qd_f_hat=None):
        """Back to t = 0; x̂1 starts at the first measurement, x̂2 at ``qd_f_hat`` (0)."""
        self.smc.reset()
        self.observer.reset(None, qd_f_hat)
        self.state.first[0] = True
        self.state.u[:] = 0.0

    @property
    def last_tau(self) -> np.ndarray:
        """The clamped torque of the last sample (zeros after a reset)."""
        return self.state.u.copy()

    def step(self, t, q_r, qd_r, q_f_meas) -> StepResult:
        """One control sample at time t (:func:`flexarm_control.law.control_step`)."""
        q_f = np.asarray(q_f_meas, dtype=float)
        if self.measured_selection is not None and q_f.shape[0] != self.arm.n_modes:
            q_f = q_f[self.measured_selection]
        ref, k = self.reference.row(t)
        st = self.state
        if ref is self.reference.grid:
            sample_q_r, sample_qd_r, sample_q_f, row = self._sample
            sample_q_r[:], sample_qd_r[:], sample_q_f[:], row[0] = q_r, qd_r, q_f, k
            self.prepare()
            next(self._on_grid)
        else:  # off the grid: a reference row of its own
            control_sample(self.law, st, self._workspace, np.ascontiguousarray(q_r, dtype=float),
                           np.ascontiguousarray(qd_r, dtype=float), np.ascontiguousarray(q_f), ref, k)
        return StepResult(st.u.copy(), st.u_raw.copy(), st.s.copy(), st.saturated.copy(),
                          st.x2.copy(), st.x1.copy(), ref.q[k], ref.qd[k])


class ComputedTorqueController:
    """Baseline: PD + computed torque on the rigid part of the nominal model.

    u = M_rr(q_r, 0)[q̈_ref − K_d ė − K_p e] + N_r(q_r, 0, q̇_r, 0) (modes ignored).
    """

    def __init__(self, arm_ctrl: FlexibleArm, trajectory, *, control_period=1e-3, kp=100.0,
                 kd=20.0, payload=None, duration=None):
        self.arm = arm_ctrl
        self.model = NominalModel(arm_ctrl, payload if payload is None or np.ndim(payload) == 0
                                  else 0.5 * (payload[0] + payload[1]))
        self.dt = float(control_period)
        self.kp = _per_joint(kp, arm_ctrl.n_joints, "kp")
        self.kd = _per_joint(kd, arm_ctrl.n_joints, "kd")
        self.reference = SampledReference(trajectory, self.dt, duration)
        self.trajectory = trajectory
        self._limits = motor_limits(arm_ctrl)

    def reset(self):
        """Stateless: nothing to reset."""

    def step(self, t, q_r, qd_r, q_f_meas=None) -> StepResult:
        """The clamped computed torque at t (q_f_meas ignored)."""
        m, nj = self.model, self.arm.n_joints
        qref, qdref, qddref = self.reference(t)
        n = m.nj + m.nf
        q, qd = np.zeros(n), np.zeros(n)
        q[:nj], qd[:nj] = q_r, qd_r
        M, h = np.empty((n, n)), np.empty(n)
        kernels.mass_bias(q, qd, m.data.km, m.mid_mass, m.data.i_p, M, h, np.empty(3))
        v = qddref - self.kd * (qd[:nj] - qdref) - self.kp * (q[:nj] - qref)
        u_raw = M[:nj, :nj] @ v + h[:nj]
        u, sat = np.empty(nj), np.empty(nj, np.bool_)
        kernels.clamp_torques(u_raw, qd[:nj], self._limits, u, sat)
        z = np.zeros(m.nf)
        return StepResult(u, u_raw, np.zeros(nj), sat, z, z, qref, qdref)


class OpenLoopController:
    """The MLCC paper's open-loop case: the inverse-dynamics torque of the desired motion
    (:func:`flexarm_sim.prescribed.prescribed_motion`, eq. 2) on the control grid.

    ``torque(t)`` (zero-order hold on the grid; the final value after the end),
    ``torque_at(k)``; ``step(...)`` has the ClosedLoopController signature (ignores
    measurements) and clamps to the motor envelope at the measured q̇_r. The table covers
    the whole ``duration`` (the modes ring on after the motion), computed up front: a duration
    of more than :data:`MAX_TABLE_SAMPLES` control periods is refused (ValueError).
    """

    def __init__(self, arm_ctrl: FlexibleArm, trajectory, *, control_period=1e-3, duration=None):
        self.arm = arm_ctrl
        self.dt = float(control_period)
        self.trajectory = trajectory
        T = trajectory.duration if duration is None else float(duration)
        if T / self.dt > MAX_TABLE_SAMPLES:
            raise ValueError(f"open_loop computes its torque table over the whole duration up front: "
                             f"{T:g} s is more than {MAX_TABLE_SAMPLES} control periods of {self.dt:g} s")
        self.motion = prescribed_motion(arm_ctrl, trajectory, self.dt,
                                        duration=round(T / self.dt) * self.dt)
        self.tau = self.motion["tau"]
        self.reference = SampledReference(trajectory, self.dt, duration)
        self.limits = motor_limits(arm_ctrl)

    def reset(self):
        """Stateless: nothing to reset."""

    def torque_at(self, k: int) -> np.ndarray:
        """The table's torque of sample k (the first/last row outside the table)."""
        return self.tau[min(max(int(k), 0), self.tau.shape[0] - 1)]

    def torque(self, t) -> np.ndarray:
        """The torque held at time t (zero-order hold on the control grid)."""
        return self.torque_at(int(math.floor(t / self.dt + 1e-9)))

    def torque_table(self, t) -> np.ndarray:
        """:meth:`torque` at every time of ``t``, one row per time."""
        idx = np.clip(np.floor(t / self.dt + 1e-9).astype(np.int64), 0, self.tau.shape[0] - 1)
        return np.ascontiguousarray(self.tau[idx], dtype=float)

    def step(self, t, q_r, qd_r, q_f_meas=None) -> StepResult:
        """The table torque at t clamped at the measured q̇_r (q_r, q_f_meas ignored)."""
        nj = self.arm.n_joints
        u_raw = self.torque(t).copy()
        u, sat = np.empty(nj), np.empty(nj, np.bool_)
        kernels.clamp_torques(u_raw, np.ascontiguousarray(qd_r, float), self.limits, u, sat)
        qref, qdref, _ = self.reference(t)
        z = np.zeros(self.arm.n_modes)
        return StepResult(u, u_raw, np.zeros(nj), sat, z, z, qref, qdref)
