"""flexarm_sim: assumed-modes dynamics of planar flexible-link arms, and the plant node."""

from .model import FlexibleArm
from .motor import MotorLimits, clamp_torque, torque_envelope
from .params import ArmParams, JointParams, LinkParams, ParameterError, PayloadParams

__all__ = ["ArmParams", "FlexibleArm", "JointParams", "LinkParams", "ParameterError",
           "PayloadParams", "MotorLimits", "clamp_torque", "torque_envelope"]
