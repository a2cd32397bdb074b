"""Inverse and differential kinematics of the rigid planar 2-link arm (forward kinematics:
:func:`flexarm_sim.kinematics.planar_fk`).

Elbow branch: ``elbow='down'`` -> ``q2 >= 0``, ``elbow='up'`` -> ``q2 <= 0``; ``q2`` lies in
``[-pi, pi]`` and the returned ``q1`` in ``(-pi, pi]``.
"""

from __future__ import annotations

import math
from typing import Tuple

import numpy as np


#: |sin q2| below this is treated as a kinematic singularity of the 2-link arm.
SINGULARITY_TOL = 1e-9
#: Relative slack on the reach test (points on the workspace boundary).
_REACH_RTOL = 1e-12

_ELBOW_SIGN = {'down': 1.0, 'up': -1.0}


def wrap_angle(a):
    """Wrap angle(s) to (-pi, pi]."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    # map -pi to +pi so the range is (-pi, pi]
    return np.where(w <= -math.pi, w + 2.0 * math.pi, w)


def elbow_sign(elbow) -> float:
    """+1 for elbow 'down' (q2 >= 0), -1 for 'up' (q2 <= 0); ValueError otherwise."""
    try:
        return _ELBOW_SIGN[elbow]
    except (KeyError, TypeError):
        raise ValueError(
            f"elbow must be 'up' (q2 <= 0) or 'down' (q2 >= 0), got {elbow!r}"
        ) from None


def check_lengths(L1, L2) -> Tuple[float, float]:
    """The two link lengths as floats; ValueError unless both are finite and > 0."""
    L1 = float(L1)
    L2 = float(L2)
    if not (math.isfinite(L1) and math.isfinite(L2) and L1 > 0 and L2 > 0):
        raise ValueError(f'link lengths must be finite and > 0, got L1={L1}, L2={L2}')
    return L1, L2


def ik_core(x, y, L1, L2, sign, phi_ref=None):
    """IK without wrapping q1; optional continuous unwrapping of atan2(y, x).

    Returns arrays ``(q1, q2)``.  Raises ValueError if any point is out of reach.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if not (np.all(np.isfinite(x)) and np.all(np.isfinite(y))):
        raise ValueError('tip position must be finite')
    r2 = x * x + y * y
    r_max = L1 + L2
    r_min = abs(L1 - L2)
    tol = _REACH_RTOL * r_max
    r = np.sqrt(r2)
    far = r > r_max + tol
    near = r < r_min - tol
    if np.any(far) or np.any(near):
        idx = np.flatnonzero(np.ravel(far | near))[0]
        xi = float(np.ravel(np.broadcast_to(x, r.shape))[idx])
        yi = float(np.ravel(np.broadcast_to(y, r.shape))[idx])
        ri = float(np.ravel(r)[idx])
        if np.ravel(far)[idx]:
            why = f'distance {ri:.6g} from the base exceeds L1 + L2 = {r_max:.6g}'
        else:
            why = f'distance {ri:.6g} from the base is below |L1 - L2| = {r_min:.6g}'
        raise ValueError(f'point ({xi:.6g}, {yi:.6g}) is out of reach: {why}')
    D = np.clip((r2 - L1 * L1 - L2 * L2) / (2.0 * L1 * L2), -1.0, 1.0)
    q2 = np.arctan2(sign * np.sqrt(1.0 - D * D), D)
    phi = np.arctan2(y, x)
    if phi_ref is not None:
        phi = phi_ref + wrap_angle(phi - phi_ref)
    q1 = phi - np.arctan2(L2 * np.sin(q2), L1 + L2 * np.cos(q2))
    return q1, q2


def planar_2link_ik(x, y, L1, L2, elbow: str = 'down'):
    """Inverse kinematics of the rigid 2-link arm: returns ``(q1, q2)``.

    ``cos q2 = (x^2 + y^2 - L1^2 - L2^2) / (2 L1 L2)``,
    ``q2 = atan2(s sqrt(1 - cos^2 q2), cos q2)`` with ``s = +1`` for
    ``elbow='down'`` (q2 >= 0) and ``s = -1`` for ``elbow='up'`` (q2 <= 0);
    ``q1 = atan2(y, x) - atan2(L2 sin q2, L1 + L2 cos q2)`` wrapped to (-pi, pi].

    Raises ValueError when the point is outside the annulus
    ``|L1 - L2| <= r <= L1 + L2``.  Works elementwise on arrays.
    """
    L1, L2 = check_lengths(L1, L2)
    q1, q2 = ik_core(x, y, L1, L2, elbow_sign(elbow))
    q1 = wrap_angle(q1)
    if q1.ndim == 0:
        return float(q1), float(q2)
    return q1, q2


def planar_2link_jacobian(q1, q2, L1, L2) -> np.ndarray:
    """Tip Jacobian ``d(x, y)/d(q1, q2)``, shape (..., 2, 2).

    ``J = [[-L1 s1 - L2 s12, -L2 s12], [L1 c1 + L2 c12, L2 c12]]``,
    ``det J = L1 L2 sin q2``.
    """
    q1 = np.asarray(q1, dtype=float)
    q2 = np.asarray(q2, dtype=float)
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    J = np.empty(np.broadcast(q1, q2).shape + (2, 2))
    J[..., 0, 0] = -L1 * s1 - L2 * s12
    J[..., 0, 1] = -L2 * s12
    J[..., 1, 0] = L1 * c1 + L2 * c12
    J[..., 1, 1] = L2 * c12
    return J


def planar_2link_jacobian_dot(q1, q2, qd1, qd2, L1, L2) -> np.ndarray:
    """Time derivative of :func:`planar_2link_jacobian`, shape (..., 2, 2)."""
    q1, q2, qd1, qd2 = (np.asarray(v, dtype=float) for v in (q1, q2, qd1, qd2))
    s1, c1 = np.sin(q1), np.cos(q1)
    s12, c12 = np.sin(q1 + q2), np.cos(q1 + q2)
    w12 = qd1 + qd2
    Jd = np.empty(np.broadcast(q1, q2, qd1, qd2).shape + (2, 2))
    Jd[..., 0, 0] = -L1 * c1 * qd1 - L2 * c12 * w12
    Jd[..., 0, 1] = -L2 * c12 * w12
    Jd[..., 1, 0] = -L1 * s1 * qd1 - L2 * s12 * w12
    Jd[..., 1, 1] = -L2 * s12 * w12
    return Jd


def solve_jacobian(q, rhs, L1, L2) -> np.ndarray:
    """Solve ``J(q) v = rhs`` in closed form; raise at singularities."""
    q = np.asarray(q, dtype=float)
    rhs = np.asarray(rhs, dtype=float)
    if q.shape[-1:] != (2,) or rhs.shape[-1:] != (2,):
        raise ValueError('q and the tip vector must have last dimension 2')
    s2 = np.sin(q[..., 1])
    if np.any(np.abs(s2) < SINGULARITY_TOL):
        bad = float(np.ravel(q[..., 1])[np.argmin(np.ravel(np.abs(s2)))])
        raise ValueError(
            f'2-link arm is singular (|sin q2| < {SINGULARITY_TOL:g}, q2 = {bad:.6g}): '
            'tip velocity/acceleration cannot be mapped to joint rates')
    J = planar_2link_jacobian(q[..., 0], q[..., 1], L1, L2)
    det = L1 * L2 * s2
    a, b = J[..., 0, 0], J[..., 0, 1]
    c, d = J[..., 1, 0], J[..., 1, 1]
    u, v = rhs[..., 0], rhs[..., 1]
    return np.stack([(d * u - b * v) / det, (-c * u + a * v) / det], axis=-1)


def planar_2link_ik_velocity(q, pd, L1, L2) -> np.ndarray:
    """Joint rates from tip velocity: ``qd = J(q)^-1 pd``.

    ``q`` and ``pd`` have shape (..., 2).  Raises ValueError if
    ``|sin q2| < 1e-9`` (singular configuration).
    """
    L1, L2 = check_lengths(L1, L2)
    return solve_jacobian(q, pd, L1, L2)


def planar_2link_ik_acceleration(q, qd, pdd, L1, L2) -> np.ndarray:
    """Joint accelerations from tip acceleration:
    ``qdd = J(q)^-1 (pdd - Jdot(q, qd) qd)``.  Raises at singularities.
    """
    L1, L2 = check_lengths(L1, L2)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    Jd = planar_2link_jacobian_dot(q[..., 0], q[..., 1], qd[..., 0], qd[..., 1], L1, L2)
    rhs = np.asarray(pdd, dtype=float) - np.einsum('...ij,...j->...i', Jd, qd)
    return solve_jacobian(q, rhs, L1, L2)

