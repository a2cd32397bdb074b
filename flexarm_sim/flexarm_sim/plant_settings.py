"""Plant settings: every parameter of the plant node in one table, validated with or without ROS."""

from __future__ import annotations

import numpy as np

from .params import ArmParams, ParameterError
from .parameter_table import Setting, validate
from .simulator import DEFAULT_SUBSTEPS, INTEGRATORS

MODES = ("lockstep", "realtime")
#: the arm of the plant and of the controller's nominal model unless one is given (MLCC paper Table 1)
DEFAULT_ARM = "mlcc_table1"

#: the plant's arm: read before the other parameters, whose defaults depend on it
ARM = Setting("arm", DEFAULT_ARM, "Arm parameter file (YAML) or built-in arm name.", read_only=True)
#: the control period, shared by the plant's and the controller's tables
CONTROL_PERIOD = Setting("control_period", 0.001, "Control period (s); plant and controller must agree.",
                         1e-5, 1.0, read_only=True)
#: lockstep: the plant republishes an unanswered sample after this long (the heartbeat)
HEARTBEAT_PERIOD = Setting("heartbeat_period", 0.5,
                           "Lockstep: republish an unanswered sample after this long (s).",
                           0.01, 60.0, read_only=True)
#: parameters a reset applies (the others are read-only or read when used)
APPLIED_AT_RESET = ("payload_mass", "payload_inertia", "initial_joint_positions", "initial_joint_velocities")
_INITIAL_STATE = ("initial_joint_positions", "initial_joint_velocities")


def _arm_zeros(params: ArmParams) -> list:
    return [0.0] * params.n_joints


PLANT_SETTINGS = (
    ARM,
    Setting("mode", "lockstep", "lockstep: one control period per command, simulated time on /clock; "
            "realtime: wall-clock stepping with a command watchdog.", choices=MODES, read_only=True),
    Setting("payload_mass", lambda params: params.payload.mass,
            "Payload mass at the tip (kg); applied at reset.", 0.0, 1e4),
    Setting("payload_inertia", lambda params: params.payload.inertia,
            "Payload rotary inertia (kg m^2); applied at reset.", 0.0, 1e4),
    CONTROL_PERIOD,
    Setting("integrator", "rk4", "Integrator.", choices=INTEGRATORS, read_only=True),
    Setting("substeps", DEFAULT_SUBSTEPS, "RK4 steps per control period; 0: auto, from the fastest "
            "eigenvalue of the linearised arm (simulator.auto_substeps).", 0, 10000, read_only=True),
    Setting("initial_joint_positions", _arm_zeros, "Joint angles at reset (rad); applied at reset."),
    Setting("initial_joint_velocities", _arm_zeros, "Joint rates at reset (rad/s); applied at reset."),
    Setting("position_noise_std", 0.0, "Encoder noise std (rad), added after the quantisation.", 0.0, 1.0),
    Setting("velocity_noise_std", 0.0, "Tachometer noise std (rad/s).", 0.0, 10.0),
    Setting("strain_noise_std", 0.0,
            "Strain-gauge noise std (modal amplitude, m; with a sensors: section surface strain).", 0.0, 1.0),
    Setting("ground_truth", lambda params: params.sensors is not None,
            "Publish the true state (q, q̇) on plant/ground_truth with every sample; default: "
            "when the arm file has a sensors: section.", read_only=True),
    Setting("noise_seed", 0, "Seed of the sensor noise; reseeded at reset.", 0, 2**31 - 1),
    Setting("watchdog_timeout", 0.1, "Realtime: zero torque after this long without a command (s).", 1e-3, 60.0),
    HEARTBEAT_PERIOD,
)


def validate_plant_settings(values: dict, params: ArmParams) -> dict:
    """The plant's full settings for the arm ``params`` (defaults completed); ParameterError
    (a ValueError) with the reason when a value is refused."""
    try:
        merged = validate(PLANT_SETTINGS, values, "plant", arm=params)
    except ValueError as exc:
        raise ParameterError(str(exc)) from None
    n = params.n_joints
    for name in _INITIAL_STATE:
        state = np.asarray(merged[name], dtype=float)
        if state.shape != (n,) or not np.all(np.isfinite(state)):
            raise ParameterError(f"{name} needs {n} finite values, got {list(state)}")
    return merged
