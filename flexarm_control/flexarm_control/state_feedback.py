"""The Quanser 2DSFL rig's controller software as a library: its signal chain and LQR law.

From the rig's Simulink model (``../shared/realarm/quanser_2dsfl/README.md``), fixed step
``dt`` = 2 ms, forward Euler, per stage i:

* deflection signal θ_i2 = F[K_defl,i ε_i − b_i]: ε_i the base gauge's surface strain,
  K_defl = (2/3) L/T (rad per strain, the static cantilever relation between base strain and
  tip slope; ``config_2dslf_sensors.m``), F the low-pass ω_c²/(s² + 2ζω_c s + ω_c²) at
  2 Hz, ζ = 0.9, whose derivative output is the deflection rate. Bias removal: while
  t < T_bias,i (1.0 s / 0.2 s) the filter input is 0 and b_i is the mean of K_defl,i ε_i
  over those samples; from then on the input is K_defl,i ε_i − b_i;
* hub rate θ̇_i1 = s ω_c²/(s² + 2ζω_c s + ω_c²) θ_i1 (ω_c = 2π·40 rad/s, ζ = 0.9): the
  derivative output of the same second-order filter driven by the encoder angle;
* current command I_i = sat(K_i,1 r_i − K_i · x_i), x_i = [θ_i1, θ_i2, θ̇_i1, θ̇_i2]
  (``psf``: the deflection entries of K_i zeroed), limited to ±I_max,i.

Euler as Simulink does it: a sample's outputs come from the filter state before the
sample's input updates it (no direct feed-through). Plain numpy, no ROS.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

#: the rig's LQR gains per stage (README of quanser_2dsfl: K1, K2), on x = [θ, θ_defl, θ̇, θ̇_defl]
QUANSER_GAINS = ((15.8113883008, -42.9312660346, 2.182528322, -0.7065413522),
                 (15.8113883008, -40.334902222, 0.4238846568, -0.7109026028))
#: current limits of the supplied controller (A), shoulder / elbow
QUANSER_CURRENT_LIMITS = (0.94, 1.2)
#: bias-averaging times (s) of the two gauges
QUANSER_BIAS_TIMES = (1.0, 0.2)
FEEDBACKS = ("fsf", "psf")
#: the rig's fixed step (s)
RIG_STEP = 0.002


def k_defl(length: float, thickness: float) -> float:
    """Base strain to tip deflection angle (rad per strain), (2/3) L/T (config_2dslf_sensors.m)."""
    if not (length > 0.0 and thickness > 0.0):
        raise ValueError(f"K_defl needs a length and thickness > 0, got {length!r}, {thickness!r}")
    return 2.0 / 3.0 * length / thickness


class ChainConfig(NamedTuple):
    """The chain's constants, one entry per stage where a tuple is given."""

    gains: np.ndarray            # (n, 4) LQR gains on [θ, θ_defl, θ̇, θ̇_defl]
    current_limit: np.ndarray    # (n,) A
    k_defl: np.ndarray           # (n,) rad per strain
    bias_time: np.ndarray        # (n,) s
    feedback: str = "fsf"        # fsf | psf (deflection terms zeroed)
    dt: float = RIG_STEP
    deflection_hz: float = 2.0
    deflection_zeta: float = 0.9
    rate_hz: float = 40.0
    rate_zeta: float = 0.9

    @property
    def effective_gains(self) -> np.ndarray:
        """The gains the law uses: ``psf`` zeroes the deflection columns."""
        g = np.array(self.gains, dtype=float)
        if self.feedback == "psf":
            g[:, 1] = 0.0
            g[:, 3] = 0.0
        return g


def chain_config(*, k_defl_values, gains=QUANSER_GAINS, current_limit=QUANSER_CURRENT_LIMITS,
                 bias_time=QUANSER_BIAS_TIMES, feedback="fsf", dt=RIG_STEP, deflection_hz=2.0,
                 deflection_zeta=0.9, rate_hz=40.0, rate_zeta=0.9) -> ChainConfig:
    """A checked :class:`ChainConfig` (ValueError naming the field)."""
    g = np.asarray(gains, dtype=float)
    n = g.shape[0] if g.ndim == 2 else -1
    if g.ndim != 2 or g.shape[1] != 4 or not np.all(np.isfinite(g)):
        raise ValueError(f"gains must be finite rows of 4 (θ, θ_defl, θ̇, θ̇_defl), got shape {g.shape}")

    def per_stage(name, value, positive=True):
        a = np.broadcast_to(np.asarray(value, dtype=float), (n,)).copy() if np.ndim(value) == 0 \
            else np.asarray(value, dtype=float)
        if a.shape != (n,) or not np.all(np.isfinite(a)) or np.any(a <= 0.0 if positive else a < 0.0):
            raise ValueError(f"{name} needs {n} finite values {'> 0' if positive else '>= 0'}, got {value!r}")
        return a

    if feedback not in FEEDBACKS:
        raise ValueError(f"feedback must be one of {FEEDBACKS}, got {feedback!r}")
    for name, v in (("dt", dt), ("deflection_hz", deflection_hz), ("rate_hz", rate_hz),
                    ("deflection_zeta", deflection_zeta), ("rate_zeta", rate_zeta)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0.0):
            raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
    return ChainConfig(g, per_stage("current_limit", current_limit), per_stage("k_defl", k_defl_values),
                       per_stage("bias_time", bias_time, positive=False), feedback, float(dt),
                       float(deflection_hz), float(deflection_zeta), float(rate_hz), float(rate_zeta))


def filter_step(y, yd, u, omega, zeta, dt):
    """One forward-Euler step of y'' = ω²(u − y) − 2ζω y' (vectorised): the new (y, y')."""
    return y + dt * yd, yd + dt * (omega * omega * (u - y) - 2.0 * zeta * omega * yd)


def hub_rates(angles, config: ChainConfig) -> np.ndarray:
    """The chain's hub-rate output for a whole (N, n) series of encoder angles (rad/s)."""
    angles = np.asarray(angles, dtype=float)
    out = np.empty_like(angles)
    y = np.zeros(angles.shape[1])
    yd = np.zeros_like(y)
    w = 2.0 * math.pi * config.rate_hz
    for k in range(angles.shape[0]):
        out[k] = yd
        y, yd = filter_step(y, yd, angles[k], w, config.rate_zeta, config.dt)
    return out


def lqr_current(config: ChainConfig, reference, x):
    """I = sat(K_1 r − K x) per stage; ``x`` (..., n, 4), ``reference`` (..., n): (raw, limited)."""
    g = config.effective_gains
    raw = g[:, 0] * np.asarray(reference, dtype=float) - np.einsum("...ij,ij->...i", np.asarray(x, float), g)
    return raw, np.clip(raw, -config.current_limit, config.current_limit)


class ChainOutput(NamedTuple):
    """One sample of the chain: the state it feeds back and the current it commands."""

    x: np.ndarray          # (n, 4): θ, θ_defl, θ̇, θ̇_defl per stage
    current_raw: np.ndarray
    current: np.ndarray    # limited (A)


class StateFeedbackChain:
    """The rig's chain and law, one 2 ms sample at a time (the node's and the loop's path).

    :meth:`step` takes the sample's time since the start (s), encoder hub angles (rad),
    base-gauge surface strains and references (rad), and returns :class:`ChainOutput`.
    """

    def __init__(self, config: ChainConfig):
        self.config = config
        self.n = config.gains.shape[0]
        self._wd = 2.0 * math.pi * config.deflection_hz
        self._wr = 2.0 * math.pi * config.rate_hz
        self.reset()

    def reset(self) -> None:
        n = self.n
        self._defl = [np.zeros(n), np.zeros(n)]
        self._rate = [np.zeros(n), np.zeros(n)]
        self._bias_sum = np.zeros(n)
        self._bias_count = np.zeros(n)

    @property
    def bias(self) -> np.ndarray:
        """The gauge biases averaged so far (rad of K_defl ε)."""
        return self._bias_sum / np.maximum(self._bias_count, 1.0)

    def step(self, t, hub_angle, strain, reference) -> ChainOutput:
        c = self.config
        hub_angle = np.asarray(hub_angle, dtype=float)
        u_defl = c.k_defl * np.asarray(strain, dtype=float)
        x = np.stack([hub_angle, self._defl[0], self._rate[1], self._defl[1]], axis=1)
        raw, cur = lqr_current(c, reference, x)
        averaging = t < c.bias_time - 1e-9
        self._bias_sum += np.where(averaging, u_defl, 0.0)
        self._bias_count += averaging
        u = np.where(averaging, 0.0, u_defl - self.bias)
        self._defl = list(filter_step(*self._defl, u, self._wd, c.deflection_zeta, c.dt))
        self._rate = list(filter_step(*self._rate, hub_angle, self._wr, c.rate_zeta, c.dt))
        return ChainOutput(x, raw, cur)


def stage_gauges(params) -> list[int]:
    """Index (in the arm file's ``sensors.strain_gauges``) of each link's first gauge: the gauge
    the rig's chain reads for that stage. ValueError when a link has none."""
    spec = getattr(params, "sensors", None)
    gauges = list(spec.strain_gauges) if spec is not None else []
    out = []
    for i in range(params.n_joints):
        idx = [k for k, g in enumerate(gauges) if g.link == i + 1]
        if not idx:
            raise ValueError(f"state_feedback: link {i + 1} has no strain gauge in the arm file's sensors: "
                             "section (the rig's chain reads one per stage)")
        out.append(idx[0])
    return out


class StateFeedbackController:
    """``control_mode: state_feedback``: the rig's chain and LQR law as a controller.

    ``step(t, q_r, qd_r, q_f_meas, gauges=None)`` (the other controllers' signature) takes what
    the controller node takes: joint coordinates and modal amplitudes converted from the
    sensors (flexarm_control.measurements.convert). The chain reads back what the sensors
    read: hub angle θ = q_r + Φ'(0) q_f and each stage's gauge reading
    gain·(−T/2) Σ_j φ_ij''(x_g) q_ij on the nominal model ``arm`` (its arm file's sensor map;
    the rig's bias removal takes out the gauge bias), or the readings themselves given as
    ``gauges`` (one per stage, reading units). The law's current I per joint goes out as the
    torque τ = Ktg·I (``tau``, as every controller's; the node and the closed loop send
    τ/Ktg = I for the arm file's ``command: current``); ``last_output`` holds the chain's sample.
    ``config.dt`` must be the control period; every joint needs a current-driven motor.
    """

    def __init__(self, arm, trajectory, config: ChainConfig, *, duration=None):
        from flexarm_sim.sensors import gauge_curvatures, root_slopes
        n = arm.n_joints
        if config.gains.shape[0] != n:
            raise ValueError(f"state_feedback: {config.gains.shape[0]} stages of gains, the arm has {n} joints")
        drives = [j.drive for j in arm.params.joints]
        if any(d.type != "current" for d in drives):
            raise ValueError("state_feedback commands motor currents: every joint of the arm file needs "
                             "motor.type current")
        from .controllers import SampledReference
        self.arm, self.trajectory, self.config = arm, trajectory, config
        self.dt = config.dt
        self.duration = trajectory.duration if duration is None else float(duration)
        self.reference = SampledReference(trajectory, self.dt, self.duration)
        self.torque_per_amp = np.array([d.output_torque_constant for d in drives])
        spec = arm.params.sensors
        rows = stage_gauges(arm.params)
        gains = np.array([spec.strain_gauges[k].gain for k in rows])
        self._gauge_matrix = gains[:, None] * gauge_curvatures(arm, spec)[rows]
        self._slopes = root_slopes(arm)
        self.measured_selection = None
        self.chain = StateFeedbackChain(config)
        self.last_output = None

    def reset(self) -> None:
        self.chain.reset()
        self.last_output = None

    def step(self, t, q_r, qd_r, q_f_meas, gauges=None):
        from .controllers import StepResult
        q_ref, qd_ref, _ = self.reference(float(t))
        q_f = np.zeros(self.arm.n_modes) if q_f_meas is None else np.asarray(q_f_meas, dtype=float)
        hub = np.asarray(q_r, dtype=float) + self._slopes @ q_f
        if gauges is None:
            gauges = self._gauge_matrix @ q_f
        out = self.chain.step(float(t), hub, gauges, q_ref)
        self.last_output = out
        zeros = np.zeros(self.arm.n_modes)
        return StepResult(self.torque_per_amp * out.current, self.torque_per_amp * out.current_raw,
                          np.zeros(self.arm.n_joints), np.abs(out.current_raw) > self.config.current_limit,
                          zeros, zeros.copy(), q_ref, qd_ref)
