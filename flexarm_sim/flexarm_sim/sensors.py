"""What the arm's sensors measure: hub encoders and surface strain gauges (plain modules, no rclpy).

An arm file's optional ``sensors:`` section (schema in the README, *Arm files*)::

    sensors:
      encoders:      [{joint: 1, resolution: 1.534e-5}, ...]          # one per joint
      strain_gauges: [{link: 1, position: 0.0, gain: 1.0, bias: 0.0}, ...]

* **encoder** of joint i: the hub (motor) angle, the joint coordinate plus the link's root
  slope, θ_hub,i = q_i + w_i'(0) = q_i + Σ_j φ_ij'(0) q_ij. With clamped–free shapes
  φ'(0) = 0 (the link frame is tangent at the hub); with pinned–pinned shapes the joint
  coordinate is the chord angle and φ_j'(0) = jπ/L (README, *Encoder angle*). The reading is
  rounded to the nearest multiple of ``resolution`` (0: not quantised). The velocity is the
  true hub rate q̇_i + Σ_j φ_ij'(0) q̇_ij, not quantised (a tachometer, or the rig's filtered
  encoder difference, which belongs to the controller).
* **strain gauge** k on link i at x (m from the link root): surface strain of an
  Euler–Bernoulli beam of thickness T, ε = −(T/2) w_i''(x) = −(T/2) Σ_j φ_ij''(x) q_ij; the
  reading is ``gain`` ε + ``bias``. Named ``link<i>_gauge<k>`` (k counts the link's gauges in
  file order, 1-based).

Without a ``sensors:`` section the arm has the *ideal* sensors of the seeds: ``joint_states``
carries the joint coordinates and ``strain_gauges`` the modal amplitudes
(``link<i>_mode<j>``). Readings are linear in q (plus the rounding), so a
:class:`SensorMap` is a few matrices; :func:`read_sensors` is compiled and shared by the plant
node and the in-process closed loop (same arithmetic, bit for bit).
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit

from . import jit_cache
from .modes import mode_shapes


class SensorError(ValueError):
    """A ``sensors:`` section that does not describe sensors of the arm (params.py turns it into a
    ParameterError with the file's name)."""


@dataclass(frozen=True)
class EncoderSpec:
    """A hub encoder on ``joint`` (1-based), quantised to ``resolution`` rad (0: not quantised)."""

    joint: int
    resolution: float = 0.0


@dataclass(frozen=True)
class GaugeSpec:
    """A surface strain gauge on ``link`` (1-based) at ``position`` m from its root."""

    link: int
    position: float
    gain: float = 1.0
    bias: float = 0.0


@dataclass(frozen=True)
class SensorSpec:
    """The ``sensors:`` section: one encoder per joint, any number of strain gauges."""

    encoders: tuple = ()
    strain_gauges: tuple = ()


def _index(where: str, value, count: int, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or not 1 <= value <= count:
        raise SensorError(f"{where}: unknown {what} {value!r} (the arm has {what}s 1..{count})")
    return int(value)


def _finite(where: str, value, lo=None) -> float:
    if isinstance(value, dict) and "value" in value:
        value = value["value"]
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise SensorError(f"{where} must be a finite number, got {value!r}")
    if lo is not None and value < lo:
        raise SensorError(f"{where} must be >= {lo}, got {value!r}")
    return float(value)


def _entries(data: dict, key: str) -> list:
    entries = data.get(key, [])
    if entries is None:
        return []
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries):
        raise SensorError(f"sensors.{key} must be a list of mappings, got {entries!r}")
    return entries


def _fields(where: str, entry: dict, known: set, required: set) -> None:
    unknown, missing = set(entry) - known, required - set(entry)
    if unknown:
        raise SensorError(f"{where}: unknown key(s) {sorted(unknown)}; known: {sorted(known)}")
    if missing:
        raise SensorError(f"{where} lacks {sorted(missing)}")


def parse_sensors(data, links) -> SensorSpec:
    """The :class:`SensorSpec` of a ``sensors:`` mapping for an arm with ``links`` (LinkParams);
    SensorError naming the field: unknown keys or indices, an encoder missing or repeated, a
    gauge outside its link, on a link without ``thickness``, or with a zero gain."""
    if not isinstance(data, dict):
        raise SensorError(f"sensors must be a mapping, got {data!r}")
    if set(data) - {"encoders", "strain_gauges"}:
        raise SensorError(f"sensors: unknown key(s) {sorted(set(data) - {'encoders', 'strain_gauges'})}; "
                          "known: ['encoders', 'strain_gauges']")
    n = len(links)
    encoders = []
    for k, entry in enumerate(_entries(data, "encoders")):
        where = f"sensors.encoders[{k}]"
        _fields(where, entry, {"joint", "resolution"}, {"joint"})
        encoders.append(EncoderSpec(_index(f"{where}.joint", entry["joint"], n, "joint"),
                                    _finite(f"{where}.resolution", entry.get("resolution", 0.0), 0.0)))
    joints = [e.joint for e in encoders]
    for j in range(1, n + 1):
        if joints.count(j) != 1:
            raise SensorError(f"sensors.encoders: joint {j} has {joints.count(j)} encoders; "
                              "every joint needs exactly one (the controller needs every joint angle)")
    gauges = []
    for k, entry in enumerate(_entries(data, "strain_gauges")):
        where = f"sensors.strain_gauges[{k}]"
        _fields(where, entry, {"link", "position", "gain", "bias"}, {"link", "position"})
        i = _index(f"{where}.link", entry["link"], n, "link")
        link = links[i - 1]
        x = _finite(f"{where}.position", entry["position"])
        if not 0.0 <= x <= link.length:
            raise SensorError(f"{where}.position {x} m is outside link {i} (0 .. {link.length} m)")
        if link.thickness <= 0.0:
            raise SensorError(f"{where}: link {i} has no thickness (links[{i - 1}].thickness), "
                              "needed for surface strain")
        gain = _finite(f"{where}.gain", entry.get("gain", 1.0))
        if gain == 0.0:
            raise SensorError(f"{where}.gain must not be 0")
        gauges.append(GaugeSpec(i, x, gain, _finite(f"{where}.bias", entry.get("bias", 0.0))))
    return SensorSpec(tuple(encoders), tuple(gauges))


def gauge_names(spec: SensorSpec) -> list[str]:
    """``link<i>_gauge<k>`` of every gauge, in file order (k counts the link's gauges)."""
    seen: dict = {}
    names = []
    for g in spec.strain_gauges:
        seen[g.link] = seen.get(g.link, 0) + 1
        names.append(f"link{g.link}_gauge{seen[g.link]}")
    return names


#: shape families clamped at the hub: φ'(0) = 0 by the boundary condition (exactly, not to rounding)
CLAMPED_SHAPES = ("clamped_free", "clamped_loaded")


def root_slopes(arm) -> np.ndarray:
    """(n_joints, n_modes): w_i'(0) per unit modal amplitude, i.e. φ_ij'(0) in link i's block."""
    out = np.zeros((arm.n_joints, arm.n_modes))
    start = 0
    for i, (lp, m) in enumerate(zip(arm.params.links, arm.modes_per_link)):
        if lp.mode_shape not in CLAMPED_SHAPES:
            _, dphi, _ = mode_shapes(lp.mode_shape, m, lp.length, [0.0])
            out[i, start:start + m] = dphi[:, 0]
        start += m
    return out


def gauge_curvatures(arm, spec: SensorSpec) -> np.ndarray:
    """(n_gauges, n_modes): surface strain −(T/2) φ_ij''(x_g) per unit modal amplitude."""
    out = np.zeros((len(spec.strain_gauges), arm.n_modes))
    starts = np.cumsum((0,) + arm.modes_per_link[:-1])
    for g, gauge in enumerate(spec.strain_gauges):
        i = gauge.link - 1
        lp, m = arm.params.links[i], arm.modes_per_link[i]
        _, _, ddphi = arm.links[i].shapes([gauge.position])  # the model's shapes (clamped_loaded: with its tip load)
        out[g, starts[i]:starts[i] + m] = -0.5 * lp.thickness * ddphi[:, 0]
    return out


class SensorData(NamedTuple):
    """A sensor map as the compiled reader sees it (q = [joints, modes])."""
    hub: np.ndarray          # (nj, n_dof): hub angle per unit q (identity on the joints + root slopes)
    resolution: np.ndarray   # (nj,) encoder steps (rad), 0 = not quantised
    strain: np.ndarray       # (ng, n_dof): gain × surface strain per unit q
    bias: np.ndarray         # (ng,)


class SensorMap:
    """The readings of an arm's sensors (module doc); ``ideal`` without a ``sensors:`` section."""

    def __init__(self, arm):
        spec = arm.params.sensors
        self.ideal = spec is None
        nj, n = arm.n_joints, arm.n_dof
        self.joint_names = arm.joint_names()
        self.strain_names = arm.mode_names() if self.ideal else gauge_names(spec)
        if self.ideal:
            hub, res, strain, bias = np.eye(nj, n), np.zeros(nj), np.eye(n)[nj:], np.zeros(arm.n_modes)
        else:
            hub = np.hstack([np.eye(nj), root_slopes(arm)])
            res = np.array([e.resolution for e in sorted(spec.encoders, key=lambda e: e.joint)], float)
            gain = np.array([g.gain for g in spec.strain_gauges], float)
            strain = np.hstack([np.zeros((len(gain), nj)), gain[:, None] * gauge_curvatures(arm, spec)])
            bias = np.array([g.bias for g in spec.strain_gauges], float)
        self.data = SensorData(*(np.ascontiguousarray(a, dtype=float).reshape(a.shape)
                                 for a in (hub, res, strain, bias)))
        self.n_strain = len(self.strain_names)

    def read(self, q, qd):
        """(encoder angles, hub rates, strain readings) of the state (q, q̇); ideal: q_r, q̇_r, q_f."""
        pos, vel, strain = np.empty(len(self.joint_names)), np.empty(len(self.joint_names)), np.empty(self.n_strain)
        read_sensors(self.data, np.ascontiguousarray(q, dtype=float), np.ascontiguousarray(qd, dtype=float),
                     pos, vel, strain)
        return pos, vel, strain


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def read_sensors(sd, q, qd, pos, vel, strain):
    """pos, vel, strain ← the readings of state (q, q̇) (SensorData ``sd``): plain loops in index
    order, so the plant node and the in-process loop get the same bits."""
    nj, n = sd.hub.shape
    for i in range(nj):
        a, r = 0.0, 0.0
        for k in range(n):
            c = sd.hub[i, k]
            if c != 0.0:
                a += c * q[k]
                r += c * qd[k]
        step = sd.resolution[i]
        pos[i] = np.floor(a / step + 0.5) * step if step > 0.0 else a
        vel[i] = r
    for g in range(sd.strain.shape[0]):
        e = 0.0
        for k in range(n):
            c = sd.strain[g, k]
            if c != 0.0:
                e += c * q[k]
        strain[g] = e + sd.bias[g]
