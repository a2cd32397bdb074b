"""Joint motor models and their torque envelope (MLCC paper eq. 42–43; Yao 1993 eq. 11).

Every motor model reduces to one envelope with a torque cap::

    τ_U = min(τ_max,  K1 − K2 q̇),   τ_L = max(−τ_max, −K1 − K2 q̇)

* ``torque_speed`` (the papers' DC motor line): K1 = T_s, K2 = T_s/ω_nl, τ_max = ∞.
* ``current`` (a DC motor behind a current amplifier, as the Quanser 2DSFL,
  ``config_2dslf.m``: Ktg = 0.75·Kt·Kg, V_MAX = 28 V, W_MAX = V_MAX/Km/Kg): the output
  torque is τ = Ktg I with Ktg = η Kt Kg. The amplifier holds the current only while
  its voltage suffices, V_max ≥ R I + Kb Kg q̇, so |I| ≤ I_max and
  I ≤ (V_max − Kb Kg q̇)/R, I ≥ (−V_max − Kb Kg q̇)/R; multiplied by Ktg:
  K1 = Ktg V_max/R, K2 = Ktg Kb Kg/R, τ_max = Ktg I_max.

:func:`torque_bounds` is the one formula; plain arithmetic with ``np.minimum`` /
``np.maximum``, so it serves floats, numpy arrays, CasADi MX/SX matrices (numpy
dispatches to fmin/fmax) and (compiled with ``numba.njit``) the kernels.
:class:`MotorLimits` holds the per-joint constants (built by
:meth:`flexarm_sim.params.ArmParams.motor_limits`).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class MotorLimits(NamedTuple):
    """Per-joint constants of the envelope (float arrays of shape (nj,))."""

    k1: np.ndarray             # N m: torque at rest allowed by the line
    k2: np.ndarray             # N m s/rad: slope of the line
    torque_limit: np.ndarray   # N m: cap τ_max (inf: none)
    no_load_speed: np.ndarray  # rad/s: K1/K2, where the line crosses zero (inf if K2 = 0)
    command_gain: np.ndarray   # torque per command unit: 1 (torque command) or Ktg (current, N m/A)


def limits(k1, k2, torque_limit=None, command_gain=None) -> MotorLimits:
    """A :class:`MotorLimits` from K1, K2 (and τ_max, command gain; default ∞ and 1)."""
    k1 = np.array(k1, dtype=float).ravel()
    k2 = np.broadcast_to(np.asarray(k2, dtype=float), k1.shape).copy()
    cap = np.full(k1.shape, np.inf) if torque_limit is None else \
        np.broadcast_to(np.asarray(torque_limit, dtype=float), k1.shape).copy()
    gain = np.ones(k1.shape) if command_gain is None else \
        np.broadcast_to(np.asarray(command_gain, dtype=float), k1.shape).copy()
    with np.errstate(divide="ignore"):
        speed = np.where(k2 > 0.0, k1 / np.where(k2 > 0.0, k2, 1.0), np.inf)
    return MotorLimits(k1, k2, cap, speed, gain)


def torque_speed_limits(stall_torque, no_load_speed) -> MotorLimits:
    """The papers' line: K1 = T_s, K2 = T_s/ω_nl, no cap, torque command."""
    k1 = np.asarray(stall_torque, dtype=float)
    return limits(k1, k1 / np.asarray(no_load_speed, dtype=float))


def torque_bounds(qd, k1, k2, cap):
    """Bounds (τ_L, τ_U) = (max(−τ_max, −K1 − K2 q̇), min(τ_max, K1 − K2 q̇)) at joint speed q̇."""
    return np.maximum(-cap, -k1 - k2 * qd), np.minimum(cap, k1 - k2 * qd)


def torque_envelope(qd, lim: MotorLimits):
    """Bounds (τ_L, τ_U) per joint at speed q̇ (rows of q̇: samples, columns: joints)."""
    return torque_bounds(np.asarray(qd, dtype=float), lim.k1, lim.k2, lim.torque_limit)


def clamp_torque(tau, qd, lim: MotorLimits):
    """The torque the motors can deliver: τ clipped into the envelope at speed q̇."""
    lower, upper = torque_envelope(qd, lim)
    return np.minimum(np.maximum(tau, lower), upper)


def envelope_ratio(tau, qd, lim: MotorLimits):
    """How much of the envelope τ uses: τ/τ_U for τ ≥ 0, τ/τ_L for τ < 0 (≤ 1 inside)."""
    lower, upper = torque_envelope(qd, lim)
    tau = np.asarray(tau, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(tau >= 0.0, tau / upper, tau / lower)
    # a bound that crossed zero (|q̇| > ω_nl) makes any torque of that sign infeasible
    return np.where(((tau >= 0.0) & (upper <= 0.0)) | ((tau < 0.0) & (lower >= 0.0)),
                    np.inf, ratio)


def coulomb_friction(qd, tau_c, v_c):
    """Smooth Coulomb friction torque τ_c tanh(q̇/v_c) (→ τ_c sign(q̇) as v_c → 0; v_c > 0)."""
    return tau_c * np.tanh(qd / v_c)
