"""Arm parameters: links, joints/actuators, payload, gravity.

A parameter set is plain data with SI units. It is read from YAML files
(``flexarm_sim/config/*.yaml``, one per arm of the seed papers) or built in
code, and is validated on construction: a bad value raises
:class:`ParameterError` naming the field and the reason.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from dataclasses import dataclass, field
from pathlib import Path

import yaml

from .sensors import SensorError, SensorSpec, parse_sensors

MODE_SHAPES = ("pinned_pinned", "clamped_free", "clamped_loaded")


class ParameterError(ValueError):
    """A parameter value or file that cannot describe a physical arm."""


#: more assumed modes per link than any model of the seeds uses by far (their cost grows as n^2 per step)
MAX_MODES_PER_LINK = 20


def _number(name: str, value) -> float:
    """``value`` as a float: a real number (not a bool, not a string)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ParameterError(f"{name} must be a number, got {value!r}")
    return float(value)


def _positive(name: str, value) -> float:
    value = _number(name, value)
    if not math.isfinite(value) or value <= 0.0:
        raise ParameterError(f"{name} must be a finite number > 0, got {value!r}")
    return value


def _non_negative(name: str, value) -> float:
    value = _number(name, value)
    if not math.isfinite(value) or value < 0.0:
        raise ParameterError(f"{name} must be a finite number >= 0, got {value!r}")
    return value


def _check_fields(record, checks: dict) -> None:
    """Replace each field of a frozen dataclass by its checked value (``checks``: name -> check)."""
    for name, check in checks.items():
        object.__setattr__(record, name, check(name, getattr(record, name)))


def _finite(name: str, value) -> float:
    value = _number(name, value)
    if not math.isfinite(value):
        raise ParameterError(f"{name} must be a finite number, got {value!r}")
    return value


@dataclass(frozen=True)
class TipBody:
    """A rigid body fixed to a link's tip frame (the link frame rotated by the tip slope).

    ``mass`` (kg) with its centre of mass at ``offset`` (m) along the tip frame's x axis,
    ``inertia`` (kg m²) about that centre of mass.
    """

    mass: float = 0.0
    inertia: float = 0.0
    offset: float = 0.0

    def __post_init__(self):
        _check_fields(self, {"mass": _non_negative, "inertia": _non_negative, "offset": _finite})


@dataclass(frozen=True)
class LinkParams:
    """One Euler–Bernoulli link (MLCC paper eq. 1; Robotica 2009 eq. 1, 18–23).

    ``n_modes = 0`` makes the link rigid. ``modal_damping`` is the damping
    ratio ζ of each of the link's modes (0 = undamped, as in the seeds).
    ``thickness`` (optional) converts curvature to surface strain. ``tip_body``
    (optional, :class:`TipBody`) is a rigid body carried by the link's tip frame.
    ``mode_shape: clamped_loaded`` uses the clamped eigenfunctions of the link carrying
    its tip load (:func:`flexarm_sim.model.tip_loads`).
    """

    length: float
    linear_density: float
    flexural_rigidity: float
    n_modes: int = 2
    mode_shape: str = "pinned_pinned"
    modal_damping: float = 0.0
    thickness: float = 0.0
    tip_body: TipBody | None = None

    def __post_init__(self):
        if isinstance(self.tip_body, dict):
            object.__setattr__(self, "tip_body", _build(TipBody, self.tip_body, "tip_body"))
        elif self.tip_body is not None and not isinstance(self.tip_body, TipBody):
            raise ParameterError(f"tip_body must be a mapping (mass, inertia, offset), got {self.tip_body!r}")
        _check_fields(self, {"length": _positive, "linear_density": _positive, "flexural_rigidity": _positive,
                             "modal_damping": _non_negative, "thickness": _non_negative})
        if (isinstance(self.n_modes, bool) or not isinstance(self.n_modes, numbers.Integral)
                or not 0 <= self.n_modes <= MAX_MODES_PER_LINK):
            raise ParameterError(f"n_modes must be an integer in [0, {MAX_MODES_PER_LINK}], got {self.n_modes!r}")
        object.__setattr__(self, "n_modes", int(self.n_modes))
        if not isinstance(self.mode_shape, str) or self.mode_shape not in MODE_SHAPES:
            raise ParameterError(f"mode_shape must be one of {MODE_SHAPES}, got {self.mode_shape!r}")


MOTOR_TYPES = ("torque_speed", "current")
MOTOR_COMMANDS = ("torque", "current")


@dataclass(frozen=True)
class MotorParams:
    """A joint's motor (see :mod:`flexarm_sim.motor` for the envelope of each type).

    ``torque_speed``: ``stall_torque`` (N m), ``no_load_speed`` (rad/s) (MLCC eq. 42–43).
    ``current``: current amplifier and DC motor, τ = efficiency·torque_constant·gear_ratio·I,
    |I| ≤ current_limit, voltage_limit ≥ resistance·I + back_emf_constant·gear_ratio·q̇
    (Quanser ``config_2dslf.m``); ``rotor_inertia`` J_m (kg m², at the motor shaft, optional): the
    rotor spins at gear_ratio·q̇ relative to the stator, which rides on the frame the joint is
    mounted on (the previous link's tip), so it is not a hub inertia of the driven link: its
    kinetic energy is ½ J_m (gear_ratio·q̇_j + ω_stator)² (:class:`flexarm_sim.model.FlexibleArm`).
    ``command``: what the effort command carries (torque or current).
    """

    type: str = "torque_speed"
    stall_torque: float = None
    no_load_speed: float = None
    gear_ratio: float = None
    torque_constant: float = None
    back_emf_constant: float = None
    efficiency: float = 1.0
    current_limit: float = None
    voltage_limit: float = None
    resistance: float = None
    rotor_inertia: float = 0.0
    command: str = "torque"

    def __post_init__(self):
        if self.type not in MOTOR_TYPES:
            raise ParameterError(f"type must be one of {MOTOR_TYPES}, got {self.type!r}")
        if self.command not in MOTOR_COMMANDS:
            raise ParameterError(f"command must be one of {MOTOR_COMMANDS}, got {self.command!r}")
        needed = (("stall_torque", "no_load_speed") if self.type == "torque_speed" else
                  ("gear_ratio", "torque_constant", "back_emf_constant", "current_limit", "voltage_limit",
                   "resistance"))
        missing = [name for name in needed if getattr(self, name) is None]
        if missing:
            raise ParameterError(f"a {self.type} motor needs {missing}")
        _check_fields(self, {"rotor_inertia": _non_negative})
        optional = ("type", "command", "efficiency", "rotor_inertia")
        extra = [f.name for f in dataclasses.fields(self) if f.name not in needed + optional
                 and getattr(self, f.name) is not None]
        if self.type != "current" and self.rotor_inertia != 0.0:
            extra.append("rotor_inertia")  # it needs the gear ratio: a line motor's goes in hub_inertia
        if extra:
            raise ParameterError(f"a {self.type} motor takes no {extra}")
        _check_fields(self, {name: _positive for name in needed})
        object.__setattr__(self, "efficiency", _positive("efficiency", self.efficiency))
        if self.efficiency > 1.0:
            raise ParameterError(f"efficiency must be in (0, 1], got {self.efficiency!r}")
        if self.command == "current" and self.type != "current":
            raise ParameterError("command: current needs a motor of type current")

    @property
    def output_torque_constant(self) -> float:
        """Ktg = efficiency·Kt·Kg (N m/A at the joint); 1 for a torque_speed motor."""
        if self.type != "current":
            return 1.0
        return self.efficiency * self.torque_constant * self.gear_ratio

    def envelope(self) -> tuple[float, float, float]:
        """(K1, K2, τ_max) of :func:`flexarm_sim.motor.torque_bounds`."""
        if self.type == "torque_speed":
            return self.stall_torque, self.stall_torque / self.no_load_speed, math.inf
        ktg = self.output_torque_constant
        return (ktg * self.voltage_limit / self.resistance,
                ktg * self.back_emf_constant * self.gear_ratio / self.resistance, ktg * self.current_limit)


@dataclass(frozen=True)
class JointParams:
    """One revolute joint driven by a motor.

    The motor is either ``stall_torque`` / ``no_load_speed`` (the papers' torque–speed
    line, MLCC paper eq. 42–43) or ``motor`` (a :class:`MotorParams`, or its mapping).
    ``mass`` is lumped at the joint (for joint i > 1: at the tip of link
    i − 1, Yao 1993 M_i); ``hub_inertia`` rotates with the link the joint
    drives (a geared motor's rotor does not: its ``rotor_inertia``); ``viscous_friction``
    acts on the joint rate; ``coulomb_friction`` τ_c acts as τ_c tanh(q̇/``coulomb_velocity``)
    (a smooth regularisation of τ_c sign(q̇)).
    """

    stall_torque: float = None
    no_load_speed: float = None
    mass: float = 0.0
    hub_inertia: float = 0.0
    viscous_friction: float = 0.0
    motor: MotorParams = None
    coulomb_friction: float = 0.0
    coulomb_velocity: float = 0.01

    def __post_init__(self):
        _check_fields(self, {"mass": _non_negative, "hub_inertia": _non_negative,
                             "viscous_friction": _non_negative, "coulomb_friction": _non_negative,
                             "coulomb_velocity": _positive})
        line = (self.stall_torque, self.no_load_speed)
        if self.motor is None:
            if None in line:
                raise ParameterError("a joint needs stall_torque and no_load_speed, or motor")
            self._line_motor()  # checks the line's values
            return
        if line != (None, None):
            raise ParameterError("give either stall_torque/no_load_speed or motor, not both")
        if isinstance(self.motor, dict):
            object.__setattr__(self, "motor", _build(MotorParams, self.motor, "motor"))
        elif not isinstance(self.motor, MotorParams):
            raise ParameterError(f"motor must be a mapping, got {self.motor!r}")

    def _line_motor(self) -> MotorParams:
        try:
            return MotorParams("torque_speed", stall_torque=self.stall_torque, no_load_speed=self.no_load_speed)
        except ParameterError as exc:
            raise ParameterError(str(exc)) from None

    @property
    def drive(self) -> MotorParams:
        """The joint's motor: ``motor``, or the torque–speed line of stall_torque/no_load_speed."""
        return self.motor if self.motor is not None else self._line_motor()


@dataclass(frozen=True)
class PayloadParams:
    """Point mass and rotary inertia rigidly fixed to the tip of the last link."""

    mass: float = 0.0
    inertia: float = 0.0

    def __post_init__(self):
        _check_fields(self, {"mass": _non_negative, "inertia": _non_negative})


@dataclass(frozen=True)
class ArmParams:
    """A planar serial arm: ``links[i]`` is driven by ``joints[i]``."""

    links: tuple[LinkParams, ...]
    joints: tuple[JointParams, ...]
    payload: PayloadParams = field(default_factory=PayloadParams)
    gravity: tuple[float, float] = (0.0, 0.0)
    name: str = "arm"
    #: the ``sensors:`` section (flexarm_sim.sensors); None: the ideal sensors of the seeds
    sensors: SensorSpec | None = None

    def __post_init__(self):
        object.__setattr__(self, "links", tuple(self.links))
        object.__setattr__(self, "joints", tuple(self.joints))
        if not self.links:
            raise ParameterError("links: an arm needs at least one link")
        if len(self.joints) != len(self.links):
            raise ParameterError(
                f"joints: one joint per link, got {len(self.links)} links and {len(self.joints)} joints")
        if (not isinstance(self.gravity, (list, tuple)) or len(self.gravity) != 2
                or not all(math.isfinite(_number("gravity", g)) for g in self.gravity)):
            raise ParameterError(f"gravity must be two finite numbers (x, y), got {self.gravity!r}")
        object.__setattr__(self, "gravity", tuple(float(g) for g in self.gravity))
        if not isinstance(self.name, str):
            raise ParameterError(f"name must be a string, got {self.name!r}")
        if self.sensors is not None and not isinstance(self.sensors, SensorSpec):
            try:
                object.__setattr__(self, "sensors", parse_sensors(self.sensors, self.links))
            except SensorError as exc:
                raise ParameterError(str(exc)) from None

    @property
    def n_joints(self) -> int:
        return len(self.links)

    def with_payload(self, mass: float, inertia: float = 0.0) -> "ArmParams":
        return dataclasses.replace(self, payload=PayloadParams(mass, inertia))

    def with_modes(self, n_modes) -> "ArmParams":
        """Same arm with ``n_modes`` per link (an int, or one int per link)."""
        counts = [n_modes] * self.n_joints if isinstance(n_modes, int) else list(n_modes)
        if len(counts) != self.n_joints:
            raise ParameterError(f"need {self.n_joints} mode counts, got {counts!r}")
        links = [dataclasses.replace(link, n_modes=int(m)) for link, m in zip(self.links, counts)]
        return dataclasses.replace(self, links=tuple(links))

    def motor_limits(self):
        """The joints' motor envelopes as one :class:`flexarm_sim.motor.MotorLimits`."""
        from .motor import limits
        k1, k2, cap = zip(*(j.drive.envelope() for j in self.joints))
        gain = [j.drive.output_torque_constant if j.drive.command == "current" else 1.0 for j in self.joints]
        return limits(k1, k2, cap, gain)

    @property
    def command_unit(self) -> str:
        """'N m' if every joint is commanded in torque, 'A' if every joint in current (else 'mixed')."""
        kinds = {j.drive.command for j in self.joints}
        return "mixed" if len(kinds) > 1 else ("A" if kinds == {"current"} else "N m")

    # ----------------------------------------------------------------- YAML
    @classmethod
    def from_dict(cls, data: dict) -> "ArmParams":
        """An arm from its description (the arm-file layout); ParameterError names the field."""
        if not isinstance(data, dict):
            raise ParameterError(f"an arm description is a mapping, got {type(data).__name__}")
        known = {"name", "source", "notes", "links", "joints", "payload", "gravity", "sensors"}
        unknown = set(data) - known
        if unknown:
            raise ParameterError(f"unknown arm keys {sorted(unknown)}; known: {sorted(known)}")
        links = [_build(LinkParams, d, f"links[{i}]") for i, d in enumerate(_records(data, "links"))]
        joints = [_build(JointParams, d, f"joints[{i}]") for i, d in enumerate(_records(data, "joints"))]
        payload = _build(PayloadParams, data.get("payload") or {}, "payload")
        return cls(links=links, joints=joints, payload=payload, gravity=_value(data.get("gravity", (0.0, 0.0))),
                   name=_value(data.get("name", "arm")), sensors=data.get("sensors"))

    @classmethod
    def from_yaml(cls, path) -> "ArmParams":
        """Load an arm file, or a built-in arm by name (e.g. ``"mlcc_table1"``)."""
        path = resolve_arm_file(path)
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as exc:
            raise ParameterError(f"cannot read arm file {path}: {exc}") from None
        try:
            return cls.from_dict(data)
        except ParameterError as exc:
            raise ParameterError(f"{path}: {exc}") from None


def _records(data: dict, key: str) -> list:
    """The list of mappings under ``key`` (links or joints)."""
    if key not in data:
        raise ParameterError(f"arm description lacks {key!r}")
    records = data[key]
    if not isinstance(records, list):
        raise ParameterError(f"{key} must be a list of mappings, got {records!r}")
    return records


def _build(kind, data, where):
    if not isinstance(data, dict):
        raise ParameterError(f"{where} must be a mapping, got {data!r}")
    names = {f.name for f in dataclasses.fields(kind)}
    required = [f.name for f in dataclasses.fields(kind) if f.default is dataclasses.MISSING]
    missing = [name for name in required if name not in data]
    if missing:
        raise ParameterError(f"{where} lacks {missing}")
    values = {}
    for key, value in data.items():
        if key not in names:
            raise ParameterError(f"{where}: unknown key {key!r}; known: {sorted(names)}")
        values[key] = _value(value)
    try:
        return kind(**values)
    except ParameterError as exc:
        raise ParameterError(f"{where}: {exc}") from None


def _value(entry):
    """A value given bare or as ``{value: x, unit: ..., source: ...}``."""
    return entry["value"] if isinstance(entry, dict) and "value" in entry else entry


def config_dir() -> Path:
    """The folder of built-in arm files: in the source tree (editable install), else
    share/flexarm_sim/config of the package in the ament index (colcon install)."""
    here = Path(__file__).resolve().parent.parent / "config"
    if here.is_dir():
        return here
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory
    try:
        return Path(get_package_share_directory("flexarm_sim")) / "config"
    except PackageNotFoundError:
        raise ParameterError("cannot find flexarm_sim's config folder (source tree or ament index: "
                             "is the install's setup script sourced?)") from None


def resolve_arm_file(name_or_path) -> Path:
    """A path to an arm file; a bare name (no suffix) means a built-in arm."""
    path = Path(name_or_path)
    if path.suffix in (".yaml", ".yml") or path.exists():
        if not path.exists():
            raise ParameterError(f"arm file {path} does not exist")
        return path
    candidate = config_dir() / f"{name_or_path}.yaml"
    if not candidate.exists():
        names = sorted(p.stem for p in config_dir().glob("*.yaml"))
        raise ParameterError(f"no built-in arm {name_or_path!r}; built-in arms: {names}")
    return candidate
