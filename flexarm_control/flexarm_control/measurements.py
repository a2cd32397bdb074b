"""Which plant samples the controller uses: names, sizes and plausibility (plain Python, no ROS).

A ``joint_states`` sample must name exactly the arm's joints and a ``strain_gauges`` sample
its modes (the nominal model's ``link<i>_mode<j>``; further modes of the same links, which
a plant with more modes per link measures, are not used), in any order, without unknown
or repeated names, with one position (and, for the joints, one velocity) per name.

A sample is plausible when every value is finite, every joint rate is within
:data:`RATE_LIMIT` times its motor's no-load speed (a motor drives its joint no faster
than that, MLCC paper eq. 42–43; the margin leaves room for the links' coupling) and every
modal amplitude within its link's length (a deflection as long as the link is no small
vibration of it). Anything else is a sensor fault, refused, so that one bad sample cannot
make the controller's state non-finite (the observer integrates what it is given).
"""

from __future__ import annotations

import functools
import math
import re
from typing import NamedTuple

import numpy as np
from numba import njit

from flexarm_sim import jit_cache
from flexarm_sim.refusals import Refused

#: joint rates up to this multiple of the motor's no-load speed are plausible
RATE_LIMIT = 10.0


_MODE = re.compile(r"link([1-9][0-9]*)_mode[1-9][0-9]*")


def further_modes(n_links: int):
    """The names a strain sample may hold besides the model's modes: modes of its ``n_links`` links."""
    return lambda name: (m := _MODE.fullmatch(name)) is not None and int(m.group(1)) <= n_links


def select(msg_names, position, velocity, names, with_velocity: bool, extra=lambda name: False):
    """(positions, velocities or None) of ``names`` from a JointState's arrays; Refused
    if the message's names repeat one, lack one of ``names`` or hold one that is neither a name
    nor ``extra`` (a predicate), or an array does not match the names."""
    idx = _index(tuple(msg_names), tuple(names), extra)
    pos = np.asarray(position, dtype=float)
    vel = np.asarray(velocity, dtype=float)
    if pos.size != len(msg_names) or (with_velocity and vel.size != len(msg_names)):
        raise Refused("samples with wrong sizes", "position/velocity arrays do not match the names")
    if idx is None:
        return pos, (vel if with_velocity else None)
    return pos[idx], (vel[idx] if with_velocity else None)


@functools.lru_cache(maxsize=32)  # a publisher sends one list of names: checked once
def _index(msg_names: tuple, names: tuple, extra) -> list | None:
    """Where each of ``names`` is in ``msg_names``, None when they are ``msg_names`` in order;
    Refused as :func:`select` says."""
    faults = {"missing": [n for n in names if n not in msg_names],
              "unknown": [n for n in msg_names if n not in names and not extra(n)],
              "repeated": sorted({n for n in msg_names if msg_names.count(n) > 1})}
    found = {what: names_found for what, names_found in faults.items() if names_found}
    if found:
        said = ", ".join(f"{what} {names_found}" for what, names_found in found.items())
        raise Refused(f"samples with {next(iter(found))} names", f"{said} in {list(msg_names)}")
    return None if msg_names == names else [msg_names.index(n) for n in names]


class Plausibility:
    """The plausibility bounds of an arm's samples (module doc)."""

    def __init__(self, arm):
        # the bounds as floats: a sample's few values are checked in Python, cheaper than numpy calls
        self.rate_max = np.broadcast_to(RATE_LIMIT * arm.params.motor_limits().no_load_speed,
                                        (arm.n_joints,)).tolist()
        self.amplitude_max = np.repeat([link.length for link in arm.params.links], arm.modes_per_link).tolist()

    def check(self, q_r, qd_r, q_f) -> None:
        """Refused unless the sample (joint angles, rates, modal amplitudes) is plausible."""
        angles, rates, amplitudes = (np.asarray(v, dtype=float).tolist() for v in (q_r, qd_r, q_f))
        if not all(map(math.isfinite, (*angles, *rates, *amplitudes))):
            raise Refused("non-finite samples", "NaN or inf in the measurement")
        if any(abs(v) > bound for v, bound in zip(rates, self.rate_max)):
            raise Refused("implausible samples", f"joint rates {rates} rad/s beyond "
                                   f"{RATE_LIMIT:g} x the no-load speeds")
        if any(abs(v) > bound for v, bound in zip(amplitudes, self.amplitude_max)):
            raise Refused("implausible samples", f"modal amplitudes {amplitudes} beyond the "
                                   "link lengths")


# ------------------------------------------------------------ sensor readings -> model coordinates
class ConversionData(NamedTuple):
    """How the controller turns sensor readings into its model's coordinates (:func:`convert`)."""
    active: bool             # False: ideal sensors, readings are the coordinates
    inverse: np.ndarray      # (n_modes, n_gauges): least-squares inverse of the gauges' strain matrix
    bias: np.ndarray         # (n_gauges,)
    gain: np.ndarray         # (n_gauges,)
    slope: np.ndarray        # (n_joints, n_modes): root slopes φ'(0) of the model's modes
    dt: float                # control period (the modal-rate difference)
    previous: np.ndarray     # (n_modes,) state: the last converted modal amplitudes
    started: np.ndarray      # (1,) bool state: ``previous`` holds a sample of this trial


#: a curvature matrix with a larger condition number is refused as singular
CONDITION_LIMIT = 1e8


def conversion(arm, dt: float) -> ConversionData:
    """The conversion for the controller's nominal model ``arm`` (a FlexibleArm whose params carry
    the arm file's ``sensors``); Refused (kind ``sensor map``) when a link has fewer gauges than
    the model's modes there, or its curvature matrix at the gauges is singular (a gauge at a
    node of a mode's curvature, two gauges at one place)."""
    from flexarm_sim.sensors import gauge_curvatures, root_slopes
    spec, nf, nj = arm.params.sensors, arm.n_modes, arm.n_joints
    state = (np.zeros(nf), np.zeros(1, np.bool_))
    if spec is None:
        return ConversionData(False, np.zeros((nf, 0)), np.zeros(0), np.zeros(0), np.zeros((nj, nf)),
                              float(dt), *state)
    curv = gauge_curvatures(arm, spec)
    inverse = np.zeros((nf, curv.shape[0]))
    links = np.array([g.link for g in spec.strain_gauges], dtype=int)
    start = 0
    for i, m in enumerate(arm.modes_per_link):
        rows = np.flatnonzero(links == i + 1)
        if m == 0:
            continue
        if rows.size < m:
            raise Refused("sensor map", f"link {i + 1} has {rows.size} strain gauge(s), fewer than the "
                          f"controller model's {m} mode(s) there: its modal amplitudes cannot be recovered")
        block = curv[np.ix_(rows, range(start, start + m))]
        sv = np.linalg.svd(block, compute_uv=False)
        if sv[-1] <= sv[0] / CONDITION_LIMIT:
            where = [spec.strain_gauges[r].position for r in rows]
            raise Refused("sensor map", f"link {i + 1}: the modes' curvatures at the gauges {where} m are "
                          f"linearly dependent (condition number {sv[0] / max(sv[-1], 1e-300):.3g}): a gauge "
                          "at a node of a mode's curvature, or gauges at one place")
        inverse[np.ix_(range(start, start + m), rows)] = np.linalg.pinv(block)
        start += m
    gain = np.array([g.gain for g in spec.strain_gauges], float)
    bias = np.array([g.bias for g in spec.strain_gauges], float)
    return ConversionData(True, np.ascontiguousarray(inverse), bias, gain,
                          np.ascontiguousarray(root_slopes(arm)), float(dt), *state)


def restart(conv: ConversionData) -> None:
    """Forget the previous sample (a new trial)."""
    conv.started[0] = False


@njit(cache=True, nogil=True, **jit_cache.NO_RUNTIME)
def convert(conv, pos, vel, strain, q_r, qd_r, q_f):
    """q_r, q̇_r, q_f ← the model's coordinates from encoder angles, hub rates and gauge readings.

    Modal amplitudes: least squares over the model's mode curvatures at the gauges,
    q_f = A⁺ (reading − bias)/gain (link by link). Joint angle: the hub angle less the root slope,
    q_r = θ_hub − Φ'(0) q_f. Joint rate: q̇_r = θ̇_hub − Φ'(0) q̇_f with q̇_f the backward
    difference of the converted q_f over one control period (0 at a trial's first sample): the
    modal rates are not measured. With clamped–free modes Φ'(0) = 0 and both are the readings.
    Ideal sensors (``conv.active`` False): the readings are the coordinates, copied.
    """
    nj, nf = conv.slope.shape
    if not conv.active:
        for i in range(nj):
            q_r[i] = pos[i]
            qd_r[i] = vel[i]
        for j in range(nf):
            q_f[j] = strain[j]
        return
    for j in range(nf):
        a = 0.0
        for g in range(strain.shape[0]):
            c = conv.inverse[j, g]
            if c != 0.0:
                a += c * ((strain[g] - conv.bias[g]) / conv.gain[g])
        q_f[j] = a
    started = conv.started[0]
    for i in range(nj):
        angle, rate = pos[i], vel[i]
        for j in range(nf):
            c = conv.slope[i, j]
            if c != 0.0:
                angle -= c * q_f[j]
                if started:
                    rate -= c * ((q_f[j] - conv.previous[j]) / conv.dt)
        q_r[i] = angle
        qd_r[i] = rate
    for j in range(nf):
        conv.previous[j] = q_f[j]
    conv.started[0] = True
