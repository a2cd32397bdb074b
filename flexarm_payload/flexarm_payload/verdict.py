"""Verdict of one trial: accuracy bound and DC-motor envelope (MLCC paper, closed-loop text;
Yao 1993 eq. 8–11).

Pure library module (numpy), no ROS. The deviation is the Euclidean distance of the true
tip from the desired tip (the circular bound R_p of Yao 1993 Fig. 1, eq. 8); the torque
use is the envelope ratio of MLCC eq. 42–43. Open loop, the requested constraints decide;
closed loop (torques clamped by the motors) only the accuracy bound decides.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Dict, Optional, Sequence, Tuple

import numpy as np

from flexarm_sim.motor import MotorLimits, envelope_ratio

__all__ = ['CONSTRAINTS', 'TrialVerdict', 'check_accuracy_bound', 'check_constraints', 'evaluate_trial',
           'finite_float', 'positive_float']

CONSTRAINTS = ('actuator', 'accuracy')
#: a joint is saturated at an envelope ratio >= 1 - SATURATION_TOL
SATURATION_TOL = 1e-6
#: a torque violates the envelope at a ratio > 1 + TORQUE_TOL (rounding of the clamp)
TORQUE_TOL = 1e-9
_MODES = ('open_loop', 'closed_loop')


def finite_float(name: str, value) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a number, got {value!r}') from None
    if not math.isfinite(v):
        raise ValueError(f'{name} must be finite, got {value!r}')
    return v


def positive_float(name: str, value) -> float:
    """``value`` as a float; ValueError unless it is finite and > 0."""
    v = finite_float(name, value)
    if v <= 0:
        raise ValueError(f'{name} must be > 0, got {value!r}')
    return v


def check_accuracy_bound(accuracy_bound) -> float:
    """R_p as a float (> 0, finite)."""
    return positive_float('accuracy_bound (R_p)', accuracy_bound)


def check_constraints(constraints) -> Tuple[str, ...]:
    if isinstance(constraints, str):
        constraints = (constraints,)
    cons = tuple(constraints)
    if not cons:
        raise ValueError(f'need at least one constraint of {CONSTRAINTS}')
    bad = [c for c in cons if c not in CONSTRAINTS]
    if bad:
        raise ValueError(f'unknown constraint(s) {bad}; expected a subset of {CONSTRAINTS}')
    return tuple(c for c in CONSTRAINTS if c in cons)


def _array2(name: str, a, rows: int, cols: Optional[int] = None) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 1 and cols in (None, 1):
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != rows or (cols is not None and arr.shape[1] != cols):
        want = f'({rows}, {cols if cols is not None else "n"})'
        raise ValueError(f'{name} must have shape {want}, got {np.shape(a)}')
    if not np.all(np.isfinite(arr)):
        raise ValueError(f'{name} contains NaN or inf')
    return arr




@dataclass
class TrialVerdict:
    """Verdict of one trial.

    ``passed``: every *deciding* constraint held at every sample.  Deciding
    constraints: open loop -> the requested ``constraints`` (default both:
    envelope ratio ≤ 1 AND deviation ≤ R_p); closed loop -> accuracy only
    (the torque was clamped, saturation is information).
    ``binding_constraint``: for a failed trial the violated deciding
    constraint (if several: the one violated first; equal times -> the larger
    relative excess); for a passed trial the deciding constraint closest to
    its limit (highest utilisation); None only without deciding constraints.
    ``max_torque_ratio`` = max over joints and time of ``envelope_ratio``;
    ``saturation_time`` = time (zero-order hold over the sample intervals)
    with any joint at or over its envelope (ratio ≥ 1 − SATURATION_TOL).
    """

    passed: bool
    binding_constraint: Optional[str]
    mode: str
    max_deviation: float
    max_torque_ratio: float
    saturation_time: float
    first_violation_time: Optional[float]
    violated: Tuple[str, ...]
    accuracy_bound: float
    accuracy_utilisation: float          # max_deviation / R_p
    time_of_max_deviation: float
    first_accuracy_violation: Optional[float]
    first_actuator_violation: Optional[float]
    joint_max_torque_ratio: Tuple[float, ...]
    joint_saturation_time: Tuple[float, ...]
    joint_time_of_max_ratio: Tuple[float, ...]
    saturated: bool = False
    payload: Optional[float] = None
    extra: Dict[str, Any] = field(default_factory=dict)

    def summary(self) -> str:
        s = 'PASS' if self.passed else 'FAIL'
        return (f'{s} [{self.mode}] binding={self.binding_constraint} '
                f'max_dev={self.max_deviation * 1e3:.3f} mm (R_p={self.accuracy_bound * 1e3:.3f} mm) '
                f'max_ratio={self.max_torque_ratio:.4f} sat={self.saturation_time:.3f} s')


def _hold_weights(t: np.ndarray) -> np.ndarray:
    """Zero-order-hold duration of each sample: t[k+1] − t[k], 0 for the last."""
    w = np.zeros_like(t)
    if t.size > 1:
        w[:-1] = np.diff(t)
    return w


def evaluate_trial(t, tip, tip_ref, tau, qd_joints, motor_limits,
                   accuracy_bound, mode: str = 'open_loop',
                   constraints: Sequence[str] = CONSTRAINTS,
                   payload: Optional[float] = None) -> TrialVerdict:
    """Judge one trial from its sampled signals.

    ``t`` (k,), ``tip``/``tip_ref`` (k, 2) actual and desired tip positions,
    ``tau`` (k, n) joint torques (applied, for a closed loop the clamped
    ones), ``qd_joints`` (k, n) joint rates (the envelope depends on them),
    ``motor_limits`` the motors' :class:`flexarm_sim.motor.MotorLimits` (the envelope).  Deviation is the
    Euclidean tip distance (the circular bound of Yao 1993 Fig. 1, eq. 8).
    ``mode='open_loop'``: the requested ``constraints`` decide;
    ``mode='closed_loop'``: only the accuracy bound decides, saturation is
    reported.  A torque violates the envelope when its ratio exceeds
    ``1 + TORQUE_TOL``; a joint is saturated when its ratio is ≥ ``1 − SATURATION_TOL``.
    """
    if mode not in _MODES:
        raise ValueError(f'mode must be one of {_MODES}, got {mode!r}')
    cons = check_constraints(constraints)
    r_p = check_accuracy_bound(accuracy_bound)
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.size == 0:
        raise ValueError('need at least one sample')
    if not np.all(np.isfinite(t)):
        raise ValueError('t contains NaN or inf')
    if t.size > 1 and np.any(np.diff(t) <= 0):
        raise ValueError('t must be strictly increasing')
    k = t.size
    tip = _array2('tip', tip, k, 2)
    tip_ref = _array2('tip_ref', tip_ref, k, 2)
    tau = _array2('tau', tau, k)
    n = tau.shape[1]
    qd = _array2('qd_joints', qd_joints, k, n)
    if not isinstance(motor_limits, MotorLimits):
        raise ValueError(f'motor_limits must be a flexarm_sim.motor.MotorLimits, got {motor_limits!r}')
    try:
        lim = MotorLimits(*(np.broadcast_to(np.asarray(a, dtype=float), (n,)) for a in motor_limits))
    except ValueError:
        raise ValueError(f'motor_limits must be per joint ({n}), got {motor_limits!r}') from None
    if not (np.all(np.isfinite(lim.k1)) and np.all(lim.k1 > 0) and np.all(np.isfinite(lim.k2))
            and np.all(lim.k2 >= 0) and np.all(lim.torque_limit > 0)):
        raise ValueError('motor_limits: K1 must be finite and > 0, K2 finite and >= 0, the torque limit > 0')

    dev = np.linalg.norm(tip - tip_ref, axis=1)
    ratio = envelope_ratio(tau, qd, lim)             # (k, n)
    w = _hold_weights(t)
    sat = ratio >= 1.0 - SATURATION_TOL
    over = ratio > 1.0 + TORQUE_TOL
    acc_bad = dev > r_p

    i_dev = int(np.argmax(dev))
    max_dev = float(dev[i_dev])
    max_ratio = float(np.max(ratio))
    first_acc = float(t[np.argmax(acc_bad)]) if acc_bad.any() else None
    any_over = over.any(axis=1)
    first_act = float(t[np.argmax(any_over)]) if any_over.any() else None

    deciding = cons if mode == 'open_loop' else ('accuracy',)
    util = {'actuator': max_ratio, 'accuracy': max_dev / r_p}
    first = {'actuator': first_act, 'accuracy': first_acc}
    violated = tuple(c for c in deciding if first[c] is not None)
    if violated:
        binding = min(violated, key=lambda c: (first[c], -util[c]))
        first_violation = first[binding]
    else:
        binding = max(deciding, key=lambda c: util[c]) if deciding else None
        first_violation = None

    return TrialVerdict(
        passed=not violated,
        binding_constraint=binding,
        mode=mode,
        max_deviation=max_dev,
        max_torque_ratio=max_ratio,
        saturation_time=float(np.sum(w[sat.any(axis=1)])),
        first_violation_time=first_violation,
        violated=violated,
        accuracy_bound=r_p,
        accuracy_utilisation=max_dev / r_p,
        time_of_max_deviation=float(t[i_dev]),
        first_accuracy_violation=first_acc,
        first_actuator_violation=first_act,
        joint_max_torque_ratio=tuple(float(v) for v in ratio.max(axis=0)),
        joint_saturation_time=tuple(float(np.sum(w[sat[:, j]])) for j in range(n)),
        joint_time_of_max_ratio=tuple(float(t[i]) for i in np.argmax(ratio, axis=0)),
        saturated=bool(sat.any()),
        payload=payload,
    )
