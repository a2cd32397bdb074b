"""Controller settings: every parameter in one table, and the controller they build.

The controller node declares exactly these ROS parameters (with their
descriptions and ranges); the in-process search builds the same controller
from the same names, so both paths agree.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.parameter_table import Setting, validate
from flexarm_sim.plant_settings import CONTROL_PERIOD, DEFAULT_ARM

from .controllers import ClosedLoopController, ComputedTorqueController, OpenLoopController
from .measurements import conversion
from .defaults import DEFAULT_DURATION, DEFAULT_OBSERVER_GAINS, DEFAULT_TRAJECTORY
from .state_feedback import (QUANSER_BIAS_TIMES, QUANSER_CURRENT_LIMITS, QUANSER_GAINS, FEEDBACKS,
                             StateFeedbackController, chain_config, k_defl)
from .tip_tracking import TipTrackingController
from .trajectories import TRAJECTORY_SCHEMA, make_trajectory

CONTROL_MODES = ("smc", "open_loop", "computed_torque", "tip_tracking", "state_feedback")
_YAO1993 = TRAJECTORY_SCHEMA["yao1993"].optional

SETTINGS = (
    Setting("arm", DEFAULT_ARM, "Nominal-model arm file (YAML) or built-in arm name.", read_only=True),
    Setting("modes_per_link", 1, "Modes per link of the nominal model (MLCC paper: 1).", 0, 20, read_only=True),
    Setting("control_mode", "smc", "Controller.", choices=CONTROL_MODES),
    dataclasses.replace(CONTROL_PERIOD, read_only=False),  # applied at the next reset
    Setting("run_duration", DEFAULT_DURATION, "A trial ends at this time (s): no command for later samples.", 0.0, 1e12),
    Setting("time_reference", "stamp", "stamp: trial time = sample stamp (lockstep plant, trials start at "
            "stamp 0); first_sample: trial time counts from the first sample after a reset (realtime plant).",
            choices=("stamp", "first_sample")),
    Setting("payload_estimate", 0.0, "Nominal payload (kg) of the controller's model.", 0.0, 1e4),
    Setting("payload_max", 0.0, "If > payload_estimate: model payload range [payload_estimate, payload_max] "
            "and M̂ = geometric mean of the bounds (MLCC eq. 22–25).", 0.0, 1e4),
    Setting("lam", 10.0, "Sliding-surface slope λ (1/s), MLCC eq. 8.", 0.0, 1e4),
    Setting("K", 25.0, "Switching gain K (rad/s^2), MLCC eq. 27.", 0.0, 1e6),
    Setting("phi", 0.1, "Boundary-layer width Φ (rad/s), MLCC eq. 27.", 1e-9, 1e4),
    Setting("lambda_prime", 0.0, "Modal coupling λ' in the sliding surface (link i's modes on joint i).", -1e3, 1e3),
    Setting("switching", "sat", "sat: boundary layer (eq. 27); sign: pure sign() (eq. 15).", choices=("sat", "sign")),
    Setting("varying_phi", False, "Time-varying boundary layer (eq. 31)."),
    Setting("k_phi", 0.01, "Gain of the time-varying boundary layer.", 0.0, 1e3),
    Setting("feedforward", False, "smc: u = tau_ff(t) + M̂[-λ ė - K sat(s/Φ)], the trajectory's feed-forward "
            "torques (waypoints tau columns) in place of eq. 27's M̂ q̈_ref + N̂ while 0 <= t <= duration; "
            "eq. 27 after it. Refused for a trajectory without torques."),
    Setting("observer.enabled", True, "Estimate q̇_f with the sliding-mode observer (else q̇_f = 0)."),
    *(Setting(f"observer.{k}", v, f"Observer gain {k} (MLCC eq. 35).", 0.0, 1e12)
      for k, v in DEFAULT_OBSERVER_GAINS.items()),
    Setting("kp", 100.0, "computed_torque: position gain (1/s^2).", 0.0, 1e6),
    Setting("kd", 20.0, "computed_torque: rate gain (1/s).", 0.0, 1e6),
    Setting("tip_tracking.omega", 0.0, "tip_tracking: joint-loop bandwidth ω (rad/s) of the M_rr-scaled PD "
            "about the deflection-compensated reference; 0: tip_tracking.bandwidth_ratio × the nominal "
            "model's first locked-joint mode at the reference's start (payload_estimate).", 0.0, 1e4),
    Setting("tip_tracking.bandwidth_ratio", 1.0 / 3.0, "tip_tracking: ω / first locked-joint mode of the "
            "nominal model when tip_tracking.omega is 0 (keeps the collocated loop below the first mode).",
            1e-3, 1.0),
    Setting("tip_tracking.zeta", 1.0, "tip_tracking: damping ratio ζ of the joint loop.", 0.0, 10.0),
    Setting("tip_tracking.rolloff_hz", 20.0, "tip_tracking: corner frequency (Hz) of the first-order "
            "roll-off of the feedback torque.", 1e-3, 1e5),
    Setting("tip_tracking.iterations", 3, "tip_tracking: alternations of the quasi-static modes f̄ and the "
            "deflection-compensated reference q_d (offline, at build).", 1, 50),
    Setting("identification.enabled", False, "tip_tracking: identify the payload online from the measured "
            "modal amplitudes (strain_gauges) and interpolate the feed-forward at the payload in use "
            "(prior: payload_estimate)."),
    Setting("identification.payload_min", 0.0, "identification: smallest payload of the grid (kg) on which "
            "the slow reference and the identifier's templates are computed.", 0.0, 1e4),
    Setting("identification.payload_max", 12.0, "identification: largest payload of the grid (kg); the "
            "payload in use is clipped to [payload_min, payload_max].", 0.0, 1e4),
    Setting("identification.points", 25, "identification: payloads of the grid (equally spaced); the "
            "feed-forward is linear between them.", 2, 1000),
    Setting("identification.prior_std", 1.0, "identification: standard deviation σ_0 (kg) of "
            "payload_estimate; the payload in use is m_0 + σ_0²/(σ_0² + σ_m²) (m̂ − m_0).", 1e-9, 1e4),
    Setting("identification.start", 0.0, "identification: time (s) before which the payload in use is "
            "payload_estimate (the identifier accumulates from t = 0).", 0.0, 1e6),
    Setting("identification.modes", "all", "identification: the measured modes in the fit: all of the "
            "nominal model's, or link1 (the first link's only).", choices=("all", "link1")),
    Setting("state_feedback.gains", [g for row in QUANSER_GAINS for g in row], "state_feedback: LQR gains, "
            "4 per joint on [θ, θ_defl, θ̇, θ̇_defl] (I = sat(K_1 r − K x)); default: the Quanser 2DSFL's K1, K2."),
    Setting("state_feedback.feedback", "fsf", "state_feedback: fsf (full state) or psf (the deflection "
            "terms zeroed).", choices=FEEDBACKS),
    Setting("state_feedback.current_limit", list(QUANSER_CURRENT_LIMITS), "state_feedback: current limit "
            "per joint (A)."),
    Setting("state_feedback.bias_time", list(QUANSER_BIAS_TIMES), "state_feedback: gauge-bias averaging "
            "time per joint (s); the deflection filter's input is 0 until then."),
    Setting("state_feedback.k_defl", [0.0], "state_feedback: base strain to tip deflection angle per joint "
            "(rad/strain); all zero: (2/3) L/T of each link of the arm file."),
    Setting("state_feedback.deflection_hz", 2.0, "state_feedback: corner of the deflection low-pass (Hz).",
            1e-3, 1e4),
    Setting("state_feedback.deflection_zeta", 0.9, "state_feedback: damping ratio of the deflection low-pass.",
            1e-3, 10.0),
    Setting("state_feedback.rate_hz", 40.0, "state_feedback: corner of the hub-rate filter (Hz).", 1e-3, 1e4),
    Setting("state_feedback.rate_zeta", 0.9, "state_feedback: damping ratio of the hub-rate filter.", 1e-3, 10.0),
    Setting("trajectory.type", DEFAULT_TRAJECTORY["type"], "Reference trajectory.",
            choices=tuple(TRAJECTORY_SCHEMA)),
    Setting("trajectory.q0", list(DEFAULT_TRAJECTORY["q0"]), "quintic: start joint angles (rad)."),
    Setting("trajectory.qf", list(DEFAULT_TRAJECTORY["qf"]), "quintic: goal joint angles (rad)."),
    Setting("trajectory.p0", [1.0, 1.0], "quintic_tip/cartesian_quintic: start tip point (m)."),
    Setting("trajectory.pf", [0.5, 1.5], "quintic_tip/cartesian_quintic: goal tip point (m)."),
    Setting("trajectory.duration", DEFAULT_TRAJECTORY["duration"], "Motion time (s).", 1e-3, 1e6),
    Setting("trajectory.elbow", _YAO1993["elbow"], "IK branch: down (q2 >= 0) or up (q2 <= 0).", choices=("down", "up")),
    Setting("trajectory.a", _YAO1993["a"], "yao1993: x = L - a t^2 (m/s^2), Yao 1993 eq. 28.", -1e3, 1e3),
    Setting("trajectory.b", _YAO1993["b"], "yao1993: y = L + b t^2 (m/s^2).", -1e3, 1e3),
    Setting("trajectory.file", "", "waypoints: CSV/YAML table (t, q..., optional qd... rates, tau... "
            "feed-forward torques)."),
)


def with_defaults(values: dict | None = None) -> dict:
    """The full settings dict; unknown names or refused values raise ValueError."""
    return validate(SETTINGS, values, "controller")


def trajectory_spec(values: dict) -> dict:
    """The :func:`make_trajectory` spec of the ``trajectory.*`` settings (its type's keys)."""
    kind = values["trajectory.type"]
    required, optional = TRAJECTORY_SCHEMA[kind]
    spec = {"type": kind}
    for key in (*required, *optional):
        spec[key] = values[f"trajectory.{key}"]
    if kind == "waypoints" and not spec["file"]:
        raise ValueError("trajectory.type waypoints needs trajectory.file")
    return spec


def build_trajectory(values: dict, arm_params: ArmParams):
    """The reference trajectory of these settings for the arm ``arm_params``."""
    lengths = [link.length for link in arm_params.links]
    return make_trajectory(trajectory_spec(values), lengths=lengths)  # a relative file: from the cwd


def nominal_arm(values: dict) -> FlexibleArm:
    """The controller's nominal model: its arm file, modes per link and payload estimate."""
    params = ArmParams.from_yaml(values["arm"]).with_modes(int(values["modes_per_link"]))
    return FlexibleArm(params.with_payload(values["payload_estimate"]))


def identification_options(values: dict):
    """The ``identification`` argument of TipTrackingController (None when disabled)."""
    if not values["identification.enabled"]:
        return None
    lo, hi = values["identification.payload_min"], values["identification.payload_max"]
    if not hi > lo:
        raise ValueError(f"identification: empty payload grid [{lo}, {hi}]")
    return {"grid": np.linspace(lo, hi, int(values["identification.points"])),
            "prior_std": values["identification.prior_std"], "start": values["identification.start"],
            "modes": values["identification.modes"]}


def state_feedback_controller(values: dict, arm: FlexibleArm, traj, duration) -> StateFeedbackController:
    """The ``state_feedback`` controller of these (validated) settings."""
    n = arm.n_joints
    gains = np.asarray(values["state_feedback.gains"], dtype=float)
    if gains.size != 4 * n:
        raise ValueError(f"state_feedback.gains needs 4 values per joint ({4 * n}), got {gains.size}")
    kd = values["state_feedback.k_defl"]
    if not any(kd):
        kd = [k_defl(link.length, link.thickness) for link in arm.params.links]
    config = chain_config(
        k_defl_values=kd, gains=gains.reshape(n, 4), current_limit=values["state_feedback.current_limit"],
        bias_time=values["state_feedback.bias_time"], feedback=values["state_feedback.feedback"],
        dt=values["control_period"],
        **{k: values[f"state_feedback.{k}"] for k in ("deflection_hz", "deflection_zeta", "rate_hz", "rate_zeta")})
    return StateFeedbackController(arm, traj, config, duration=duration)


def build_controller(values: dict, plant_modes_per_link=None):
    """The controller object for these settings (all settings validated)."""
    values = with_defaults(values)
    arm = nominal_arm(values)
    traj = build_trajectory(values, arm.params)
    dt, duration = values["control_period"], max(values["run_duration"], traj.duration)
    conversion(arm, dt)  # refuses a sensor map that cannot give the model's coordinates
    payload = values["payload_estimate"]
    if values["payload_max"] > payload:
        payload = (payload, values["payload_max"])
    mode = values["control_mode"]
    if values["feedforward"] and mode != "smc":
        raise ValueError(f"feedforward applies to control_mode smc, not {mode!r}")
    if values["identification.enabled"] and mode != "tip_tracking":
        raise ValueError(f"identification.enabled applies to control_mode tip_tracking, not {mode!r}")
    if mode == "state_feedback":
        return state_feedback_controller(values, arm, traj, duration)
    if mode == "open_loop":
        return OpenLoopController(arm, traj, control_period=dt, duration=duration)
    if mode == "tip_tracking":
        if values["payload_max"] > values["payload_estimate"]:
            raise ValueError("tip_tracking models one payload (payload_estimate); payload_max applies to smc")
        return TipTrackingController(
            arm, traj, control_period=dt, payload=values["payload_estimate"], duration=duration,
            identification=identification_options(values),
            **{k: values[f"tip_tracking.{k}"] for k in ("omega", "bandwidth_ratio", "zeta", "rolloff_hz",
                                                        "iterations")})
    if mode == "computed_torque":
        return ComputedTorqueController(arm, traj, control_period=dt, kp=values["kp"], kd=values["kd"],
                                        payload=payload, duration=duration)
    gains = {k: values[f"observer.{k}"] for k in DEFAULT_OBSERVER_GAINS}
    return ClosedLoopController(
        arm, traj, control_period=dt, lam=values["lam"], K=values["K"], phi=values["phi"],
        lambda_prime=values["lambda_prime"], payload=payload, switching=values["switching"],
        varying_phi=values["varying_phi"], k_phi=values["k_phi"], observer_gains=gains,
        observer=values["observer.enabled"], measured_modes_per_link=plant_modes_per_link,
        duration=duration, feedforward=values["feedforward"])
