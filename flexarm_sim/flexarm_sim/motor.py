"""DC-motor torque–speed envelope (MLCC paper eq. 42–43; Yao 1993 eq. 11).

:func:`torque_bounds` is the one formula. It is plain arithmetic, so the same function
serves floats, numpy arrays, CasADi symbols and (compiled with ``numba.njit``) the
compiled kernels.
"""

from __future__ import annotations

import numpy as np


def envelope_constants(stall_torque, no_load_speed):
    """(K1, K2) of the envelope: K1 = T_s, K2 = T_s/ω_nl, per joint (float arrays)."""
    k1 = np.asarray(stall_torque, dtype=float)
    return k1, k1 / np.asarray(no_load_speed, dtype=float)


def torque_bounds(qd, k1, k2):
    """Bounds (τ_L, τ_U) = (−K1 − K2 q̇, K1 − K2 q̇) at joint speed q̇ (MLCC eq. 42–43)."""
    return -k1 - k2 * qd, k1 - k2 * qd


def torque_envelope(qd, stall_torque, no_load_speed):
    """Bounds (τ_L, τ_U) per joint at speed q̇ from the stall torques and no-load speeds."""
    k1, k2 = envelope_constants(stall_torque, no_load_speed)
    return torque_bounds(np.asarray(qd, dtype=float), k1, k2)


def clamp_torque(tau, qd, stall_torque, no_load_speed):
    """The torque a DC motor can deliver: τ clipped into its envelope at speed q̇."""
    lower, upper = torque_envelope(qd, stall_torque, no_load_speed)
    return np.minimum(np.maximum(tau, lower), upper)


def envelope_ratio(tau, qd, stall_torque, no_load_speed):
    """How much of the envelope τ uses: τ/τ_U for τ ≥ 0, τ/τ_L for τ < 0 (≤ 1 inside)."""
    lower, upper = torque_envelope(qd, stall_torque, no_load_speed)
    tau = np.asarray(tau, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(tau >= 0.0, tau / upper, tau / lower)
    # a bound that crossed zero (|q̇| > ω_nl) makes any torque of that sign infeasible
    return np.where(((tau >= 0.0) & (upper <= 0.0)) | ((tau < 0.0) & (lower >= 0.0)),
                    np.inf, ratio)
