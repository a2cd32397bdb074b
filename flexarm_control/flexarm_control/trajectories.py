"""Reference trajectories for a planar serial arm with revolute joints.

Pure library module (numpy; scipy and PyYAML are imported lazily only by the
waypoint trajectory and its YAML loader).  No ROS dependency.

Conventions
-----------
* Joint angles are *relative* (each measured from the previous link), so the
  rigid-arm forward kinematics is ``x = sum_i L_i cos(q_1 + ... + q_i)``,
  ``y = sum_i L_i sin(q_1 + ... + q_i)``.
* Elbow branch of the 2-link inverse kinematics:
    - ``elbow='down'``  ->  ``q2 >= 0`` (``sin q2 >= 0``; counter-clockwise
      elbow; for a tip in the upper half plane the elbow lies *below* the
      base-tip line),
    - ``elbow='up'``    ->  ``q2 <= 0``.
  ``q2`` lies in ``[-pi, pi]`` and the returned ``q1`` in ``(-pi, pi]``.
  Example: tip (L, L) with L1 = L2 = L gives ``(0, +pi/2)`` for 'down' (the
  initial condition of Yao et al. 1993) and ``(pi/2, -pi/2)`` for 'up'.
* Every trajectory implements :class:`JointTrajectory`: ``sample(t)`` returns
  ``(q, qd, qdd)``; outside ``[0, duration]`` it holds the start state (t < 0)
  or the end state (t > duration) with zero velocity and acceleration.

References
----------
B. Yao, M. H. Korayem, A. Basu (1993), sliding-mode control of flexible-link
manipulators; eq. (28): tip reference ``x_d(t) = L - a t^2``,
``y_d(t) = L + b t^2`` for two links of length L, with q1(0) = 0,
q2(0) = 90 deg.
"""

from __future__ import annotations

import csv
import math
import os
from typing import Optional, Tuple

import numpy as np

from flexarm_sim.kinematics import planar_fk

__all__ = [
    'SINGULARITY_TOL',
    'JointTrajectory',
    'TipPathTrajectory',
    'Yao1993Trajectory',
    'QuinticTrajectory',
    'CartesianQuinticTrajectory',
    'WaypointTrajectory',
    'planar_2link_fk',
    'planar_2link_ik',
    'planar_2link_jacobian',
    'planar_2link_jacobian_dot',
    'planar_2link_ik_velocity',
    'planar_2link_ik_acceleration',
    'quintic_time_scaling',
    'yao1993_trajectory',
    'make_trajectory',
]

#: |sin q2| below this is treated as a kinematic singularity of the 2-link arm.
SINGULARITY_TOL = 1e-9
#: Relative slack on the reach test (points on the workspace boundary).
_REACH_RTOL = 1e-12

_ELBOW_SIGN = {'down': 1.0, 'up': -1.0}


# --------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------

def _wrap_angle(a):
    """Wrap angle(s) to (-pi, pi]."""
    w = np.mod(np.asarray(a, dtype=float) + math.pi, 2.0 * math.pi) - math.pi
    # map -pi to +pi so the range is (-pi, pi]
    return np.where(w <= -math.pi, w + 2.0 * math.pi, w)


def _elbow_sign(elbow) -> float:
    try:
        return _ELBOW_SIGN[elbow]
    except (KeyError, TypeError):
        raise ValueError(
            f"elbow must be 'up' (q2 <= 0) or 'down' (q2 >= 0), got {elbow!r}"
        ) from None


def _check_lengths(L1, L2) -> Tuple[float, float]:
    L1 = float(L1)
    L2 = float(L2)
    if not (math.isfinite(L1) and math.isfinite(L2) and L1 > 0 and L2 > 0):
        raise ValueError(f'link lengths must be finite and > 0, got L1={L1}, L2={L2}')
    return L1, L2


def _check_duration(duration) -> float:
    try:
        d = float(duration)
    except (TypeError, ValueError):
        raise ValueError(f'duration must be a number, got {duration!r}') from None
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f'duration must be finite and > 0, got {duration!r}')
    return d


def _as_vector(v, name: str, n: Optional[int] = None) -> np.ndarray:
    try:
        a = np.array(v, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise ValueError(f'{name} must be a sequence of numbers, got {v!r}') from None
    if a.size == 0:
        raise ValueError(f'{name} must not be empty')
    if n is not None and a.size != n:
        raise ValueError(f'{name} must have {n} entries, got {a.size}')
    if not np.all(np.isfinite(a)):
        raise ValueError(f'{name} must be finite, got {a.tolist()}')
    return a


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


def quintic_time_scaling(tau):
    """Rest-to-rest quintic ``s(tau) = 10 tau^3 - 15 tau^4 + 6 tau^5``.

    Returns ``(s, ds/dtau, d2s/dtau2)`` for ``tau`` in [0, 1]; s(0)=0, s(1)=1
    and both derivatives vanish at the ends.
    """
    tau = np.asarray(tau, dtype=float)
    t2 = tau * tau
    t3 = t2 * tau
    s = t3 * (10.0 - 15.0 * tau + 6.0 * t2)
    ds = 30.0 * t2 * (1.0 - tau) ** 2
    dds = 60.0 * tau * (1.0 - tau) * (1.0 - 2.0 * tau)
    return s, ds, dds


# --------------------------------------------------------------------------
# kinematics
# --------------------------------------------------------------------------

def planar_2link_fk(q1, q2, L1, L2):
    """Forward kinematics of the rigid 2-link arm: returns ``(x, y)``.

    ``x = L1 cos q1 + L2 cos(q1+q2)``, ``y = L1 sin q1 + L2 sin(q1+q2)``.
    Works elementwise on arrays.
    """
    q1 = np.asarray(q1, dtype=float)
    q2 = np.asarray(q2, dtype=float)
    q12 = q1 + q2
    x = L1 * np.cos(q1) + L2 * np.cos(q12)
    y = L1 * np.sin(q1) + L2 * np.sin(q12)
    if x.ndim == 0:
        return float(x), float(y)
    return x, y


def _ik_core(x, y, L1, L2, sign, phi_ref=None):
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
        phi = phi_ref + _wrap_angle(phi - phi_ref)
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
    L1, L2 = _check_lengths(L1, L2)
    q1, q2 = _ik_core(x, y, L1, L2, _elbow_sign(elbow))
    q1 = _wrap_angle(q1)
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


def _solve_jacobian(q, rhs, L1, L2) -> np.ndarray:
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
    L1, L2 = _check_lengths(L1, L2)
    return _solve_jacobian(q, pd, L1, L2)


def planar_2link_ik_acceleration(q, qd, pdd, L1, L2) -> np.ndarray:
    """Joint accelerations from tip acceleration:
    ``qdd = J(q)^-1 (pdd - Jdot(q, qd) qd)``.  Raises at singularities.
    """
    L1, L2 = _check_lengths(L1, L2)
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    Jd = planar_2link_jacobian_dot(q[..., 0], q[..., 1], qd[..., 0], qd[..., 1], L1, L2)
    rhs = np.asarray(pdd, dtype=float) - np.einsum('...ij,...j->...i', Jd, qd)
    return _solve_jacobian(q, rhs, L1, L2)


# --------------------------------------------------------------------------
# trajectory interface
# --------------------------------------------------------------------------

class JointTrajectory:
    """Common interface of all joint reference trajectories.

    Subclasses set ``self._duration``, ``self._n`` and implement
    ``_eval(t)`` for a 1-D array ``t`` inside [0, duration], returning
    ``(q, qd, qdd)`` arrays of shape (k, n), then call ``self._finish()``.
    Instances are treated as immutable (arrays are read-only).
    """

    _duration: float
    _n: int

    @property
    def duration(self) -> float:
        """Length of the trajectory in seconds."""
        return self._duration

    @property
    def n_joints(self) -> int:
        """Number of joints."""
        return self._n

    def _eval(self, t: np.ndarray):  # pragma: no cover - abstract
        raise NotImplementedError

    def _finish(self) -> None:
        q0 = self._eval(np.array([0.0]))[0][0]
        qf = self._eval(np.array([self._duration]))[0][0]
        self._q_start = _readonly(q0)
        self._q_end = _readonly(qf)

    @property
    def q_start(self) -> np.ndarray:
        """Joint positions at t = 0."""
        return self._q_start

    @property
    def q_end(self) -> np.ndarray:
        """Joint positions at t = duration."""
        return self._q_end

    @staticmethod
    def _times(t):
        ta = np.asarray(t, dtype=float)
        if not np.all(np.isfinite(ta)):
            raise ValueError('sample time(s) must be finite')
        return ta, ta.reshape(-1)

    def sample(self, t):
        """Reference ``(q, qd, qdd)`` at time(s) ``t``.

        Scalar ``t`` -> three arrays of shape (n,); array ``t`` of shape (k,)
        -> shape (k, n).  For ``t < 0`` the start state, for
        ``t > duration`` the end state, both with zero qd and qdd.
        """
        ta, tt = self._times(t)
        n = self._n
        q = np.empty((tt.size, n))
        qd = np.zeros((tt.size, n))
        qdd = np.zeros((tt.size, n))
        before = tt < 0.0
        after = tt > self._duration
        inside = ~(before | after)
        q[before] = self._q_start
        q[after] = self._q_end
        if np.any(inside):
            qi, qdi, qddi = self._eval(tt[inside])
            q[inside] = qi
            qd[inside] = qdi
            qdd[inside] = qddi
        shape = ta.shape + (n,)
        return q.reshape(shape), qd.reshape(shape), qdd.reshape(shape)

    def tip_path(self, t, lengths) -> np.ndarray:
        """Desired tip position(s) ``(x, y)`` of the rigid arm at time(s) t.

        Forward kinematics of ``q`` from :meth:`sample` with
        ``x = sum_i L_i cos(q_1+..+q_i)``; shape (2,) or (k, 2).
        """
        q, _, _ = self.sample(t)
        return planar_fk(q, lengths)

    def feedforward(self, t):
        """Feed-forward joint torques at ``t``, or None when not provided."""
        return None

    def __repr__(self) -> str:
        return (f'{type(self).__name__}(n_joints={self._n}, '
                f'duration={self._duration:g})')


# --------------------------------------------------------------------------
# tip-path (Cartesian) trajectories of the 2-link arm
# --------------------------------------------------------------------------

class TipPathTrajectory(JointTrajectory):
    """Joint trajectory obtained from an analytic tip path ``p(t)`` of the
    2-link arm through IK (fixed elbow branch) and differential kinematics:
    ``qd = J^-1 pd``, ``qdd = J^-1 (pdd - Jdot qd)``.

    Subclasses implement ``desired_tip(t)`` -> ``(p, pd, pdd)``, each of
    shape (k, 2), and call ``_setup(candidate_times)``, where the candidate
    times include the instants of extremal distance of the tip from the base
    (reach and singularity are worst there); a dense grid is checked too.
    ``q1`` is continuous along the path (``atan2(y, x)`` is unwrapped
    relative to its value at t = 0, valid while the path sweeps < pi around
    the base); q1(0) lies in (-pi, pi].
    """

    def _setup(self, L1, L2, elbow, duration, candidate_times=()):
        self.L1, self.L2 = _check_lengths(L1, L2)
        self._sign = _elbow_sign(elbow)
        self.elbow = elbow
        self._duration = _check_duration(duration)
        self._n = 2
        self.lengths = (self.L1, self.L2)
        p0 = self._tip(np.array([0.0]))[0][0]
        self._phi0 = math.atan2(p0[1], p0[0])
        q1_raw0, _ = _ik_core(p0[0], p0[1], self.L1, self.L2, self._sign)
        self._q1_offset = float(_wrap_angle(q1_raw0) - q1_raw0)
        times = np.concatenate([np.linspace(0.0, self._duration, 201),
                                np.asarray(candidate_times, dtype=float).reshape(-1)])
        times = times[(times >= 0.0) & (times <= self._duration)]
        try:
            self._eval(times)
        except ValueError as exc:
            raise ValueError(
                f'{type(self).__name__}: reference tip path is not feasible for '
                f'L1={self.L1:g}, L2={self.L2:g}, elbow={elbow!r}: {exc}') from None
        self._finish()

    def desired_tip(self, t):
        """Exact desired tip ``(p, pd, pdd)`` at time(s) t, clamped like sample()."""
        ta, tt = self._times(t)
        tc = np.clip(tt, 0.0, self._duration)
        p, pd, pdd = self._tip(tc)
        out = ~((tt >= 0.0) & (tt <= self._duration))
        pd[out] = 0.0
        pdd[out] = 0.0
        shape = ta.shape + (2,)
        return p.reshape(shape), pd.reshape(shape), pdd.reshape(shape)

    def _tip(self, t):  # pragma: no cover - abstract
        raise NotImplementedError

    def _eval(self, t):
        p, pd, pdd = self._tip(t)
        q1, q2 = _ik_core(p[:, 0], p[:, 1], self.L1, self.L2, self._sign,
                          phi_ref=self._phi0)
        q = np.stack([q1 + getattr(self, '_q1_offset', 0.0), q2], axis=-1)
        qd = _solve_jacobian(q, pd, self.L1, self.L2)
        qdd = planar_2link_ik_acceleration(q, qd, pdd, self.L1, self.L2)
        return q, qd, qdd

    def tip_path(self, t, lengths=None) -> np.ndarray:
        """Tip position from FK of the joint reference (lengths default to
        the arm the trajectory was built for)."""
        return super().tip_path(t, self.lengths if lengths is None else lengths)


class Yao1993Trajectory(TipPathTrajectory):
    """Yao, Korayem & Basu (1993), eq. (28): ``x_d(t) = L - a t^2``,
    ``y_d(t) = L + b t^2``; ``xd = -2 a t``, ``xdd = -2 a``, ``yd = 2 b t``,
    ``ydd = 2 b``.

    With both links of length L and ``elbow='down'`` the start is
    q1(0) = 0, q2(0) = +pi/2 as in the paper.  ``lengths`` (L1, L2) default
    to (L, L); other lengths keep the same tip path.
    """

    def __init__(self, L, a=0.1, b=0.01, duration=3.0, elbow='down', lengths=None):
        self.L = float(L)
        self.a = float(a)
        self.b = float(b)
        if not (math.isfinite(self.L) and self.L > 0):
            raise ValueError(f'L must be finite and > 0, got {L!r}')
        if not (math.isfinite(self.a) and math.isfinite(self.b)):
            raise ValueError(f'a and b must be finite, got a={a!r}, b={b!r}')
        L1, L2 = (self.L, self.L) if lengths is None else tuple(lengths)
        # r^2(u) = 2L^2 + 2L(b - a) u + (a^2 + b^2) u^2 with u = t^2: extremum
        # at u* = L (a - b) / (a^2 + b^2)
        cands = [0.0, _check_duration(duration)]
        den = self.a ** 2 + self.b ** 2
        if den > 0:
            u = self.L * (self.a - self.b) / den
            if u > 0:
                cands.append(math.sqrt(u))
        self._setup(L1, L2, elbow, duration, cands)

    def _tip(self, t):
        t = np.asarray(t, dtype=float).reshape(-1)
        k = t.size
        t2 = t * t
        p = np.stack([self.L - self.a * t2, self.L + self.b * t2], axis=-1)
        pd = np.stack([-2.0 * self.a * t, 2.0 * self.b * t], axis=-1)
        pdd = np.tile([-2.0 * self.a, 2.0 * self.b], (k, 1))
        return p, pd, pdd

    def __repr__(self) -> str:
        return (f'Yao1993Trajectory(L={self.L:g}, a={self.a:g}, b={self.b:g}, '
                f'duration={self._duration:g}, elbow={self.elbow!r}, '
                f'lengths={self.lengths})')


def yao1993_trajectory(L, a=0.1, b=0.01, duration=3.0, elbow='down',
                       lengths=None) -> Yao1993Trajectory:
    """Yao et al. 1993 eq. (28) reference (see :class:`Yao1993Trajectory`)."""
    return Yao1993Trajectory(L, a=a, b=b, duration=duration, elbow=elbow,
                             lengths=lengths)


class CartesianQuinticTrajectory(TipPathTrajectory):
    """Tip moves on the straight segment p0 -> pf with a rest-to-rest quintic
    time scaling ``p(t) = p0 + (pf - p0) s(t / T)``; joints from IK with a
    fixed elbow branch and differential kinematics."""

    def __init__(self, p0, pf, duration, L1, L2, elbow='down'):
        self.p0 = _readonly(_as_vector(p0, 'p0', 2))
        self.pf = _readonly(_as_vector(pf, 'pf', 2))
        T = _check_duration(duration)
        # distance from the base is extremal at the ends or at the foot of the
        # perpendicular from the base onto the segment
        d = self.pf - self.p0
        cands = [0.0, T]
        dd = float(d @ d)
        if dd > 0:
            lam = float(-(self.p0 @ d) / dd)
            if 0.0 < lam < 1.0:
                cands.append(T * self._tau_of_s(lam))
        self._setup(L1, L2, elbow, T, cands)

    @staticmethod
    def _tau_of_s(s_target: float) -> float:
        lo, hi = 0.0, 1.0
        for _ in range(80):  # s is monotonic on [0, 1]
            mid = 0.5 * (lo + hi)
            if quintic_time_scaling(mid)[0] < s_target:
                lo = mid
            else:
                hi = mid
        return 0.5 * (lo + hi)

    def _tip(self, t):
        t = np.asarray(t, dtype=float).reshape(-1)
        T = self._duration
        s, ds, dds = quintic_time_scaling(t / T)
        d = self.pf - self.p0
        p = self.p0 + s[:, None] * d
        pd = (ds / T)[:, None] * d
        pdd = (dds / (T * T))[:, None] * d
        return p, pd, pdd

    def __repr__(self) -> str:
        return (f'CartesianQuinticTrajectory(p0={self.p0.tolist()}, '
                f'pf={self.pf.tolist()}, duration={self._duration:g}, '
                f'lengths={self.lengths}, elbow={self.elbow!r})')


# --------------------------------------------------------------------------
# joint-space quintic
# --------------------------------------------------------------------------

class QuinticTrajectory(JointTrajectory):
    """Rest-to-rest quintic in joint space:
    ``q(t) = q0 + (qf - q0) s(t/T)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``
    (zero velocity and acceleration at both ends)."""

    def __init__(self, q0, qf, duration):
        self.q0 = _readonly(_as_vector(q0, 'q0'))
        self.qf = _readonly(_as_vector(qf, 'qf', self.q0.size))
        self._n = self.q0.size
        self._duration = _check_duration(duration)
        self._finish()

    @classmethod
    def from_tip_points(cls, p0, pf, duration, L1, L2, elbow='down'):
        """Quintic in joint space between the IK solutions of tip points p0
        and pf (same elbow branch; q1 values as returned by
        :func:`planar_2link_ik`, i.e. in (-pi, pi], no shortest-way
        unwrapping).  The tip does *not* move on a straight line."""
        p0 = _as_vector(p0, 'p0', 2)
        pf = _as_vector(pf, 'pf', 2)
        q0 = planar_2link_ik(p0[0], p0[1], L1, L2, elbow)
        qf = planar_2link_ik(pf[0], pf[1], L1, L2, elbow)
        return cls(q0, qf, duration)

    def _eval(self, t):
        T = self._duration
        s, ds, dds = quintic_time_scaling(np.asarray(t, dtype=float) / T)
        d = self.qf - self.q0
        return (self.q0 + s[:, None] * d, (ds / T)[:, None] * d,
                (dds / (T * T))[:, None] * d)

    def __repr__(self) -> str:
        return (f'QuinticTrajectory(q0={self.q0.tolist()}, qf={self.qf.tolist()}, '
                f'duration={self._duration:g})')


# --------------------------------------------------------------------------
# waypoint table
# --------------------------------------------------------------------------

class WaypointTrajectory(JointTrajectory):
    """Joint trajectory through a table of waypoints.

    Interpolation: per joint, a C2 cubic spline
    (``scipy.interpolate.CubicSpline``, ``bc_type='clamped'``): it passes
    through every waypoint, velocity and acceleration are continuous, and the
    velocity is zero at the first and last waypoint (the end accelerations
    are generally not zero; the spline may overshoot between waypoints).
    With joint rates (``velocities``, one per joint and row) it is the
    piecewise-cubic Hermite interpolant (``scipy.interpolate.CubicHermiteSpline``)
    through the positions and rates of every waypoint: C1, the acceleration
    is linear between waypoints and may jump at them.

    Time is measured from the first row: ``duration = t[-1] - t[0]`` and
    ``sample(t)`` evaluates the table at ``t + t[0]`` (``t0`` attribute).

    Optional feed-forward torques (one per joint and row) are interpolated
    linearly and held at the first/last value outside [0, duration];
    :meth:`feedforward` returns None when the table has none.
    """

    def __init__(self, times, positions, feedforward=None, joint_names=None, velocities=None):
        t = np.array(times, dtype=float).reshape(-1)
        Q = np.array(positions, dtype=float)
        if Q.ndim == 1:
            Q = Q[:, None]
        if Q.ndim != 2:
            raise ValueError(f'positions must be a (rows, joints) table, got shape {Q.shape}')
        if t.size < 2:
            raise ValueError(f'need at least 2 waypoints, got {t.size}')
        if Q.shape[0] != t.size:
            raise ValueError(f'{t.size} times but {Q.shape[0]} position rows')
        if Q.shape[1] < 1:
            raise ValueError('need at least one joint column')
        if not np.all(np.isfinite(t)):
            raise ValueError(f'time column contains NaN/inf at row {_first_bad(t)}')
        if not np.all(np.isfinite(Q)):
            raise ValueError(f'joint positions contain NaN/inf at row {_first_bad(Q)}')
        dt = np.diff(t)
        if np.any(dt <= 0):
            i = int(np.flatnonzero(dt <= 0)[0])
            raise ValueError(
                f'time must be strictly increasing: row {i + 1} has t={t[i + 1]:g} '
                f'after t={t[i]:g} in row {i}')
        n = Q.shape[1]
        tau = _joint_table(feedforward, Q.shape, 'feedforward', 'torque')
        QD = _joint_table(velocities, Q.shape, 'velocities', 'joint rate')
        if joint_names is not None:
            joint_names = tuple(str(s) for s in joint_names)
            if len(joint_names) != n:
                raise ValueError(f'{len(joint_names)} joint names for {n} joint columns')
        from scipy.interpolate import CubicHermiteSpline, CubicSpline  # lazy: keep import light

        self.t0 = float(t[0])
        self.times = _readonly(t - t[0])
        self.positions = _readonly(Q)
        self.feedforward_table = None if tau is None else _readonly(tau)
        self.velocities_table = None if QD is None else _readonly(QD)
        self.joint_names = joint_names
        self._n = n
        self._duration = float(self.times[-1])
        if QD is None:
            self._spline = CubicSpline(self.times, Q, axis=0, bc_type='clamped')
        else:
            self._spline = CubicHermiteSpline(self.times, Q, QD, axis=0)
        self._finish()

    def _eval(self, t):
        return self._spline(t), self._spline(t, 1), self._spline(t, 2)

    def feedforward(self, t):
        """Feed-forward torques at time(s) t (shape (n,) or (k, n)), or None."""
        if self.feedforward_table is None:
            return None
        ta, tt = self._times(t)
        tc = np.clip(tt, 0.0, self._duration)
        out = np.stack([np.interp(tc, self.times, self.feedforward_table[:, j])
                        for j in range(self._n)], axis=-1)
        return out.reshape(ta.shape + (self._n,))

    # ---------------- loaders / writers ----------------

    @classmethod
    def from_file(cls, path):
        """Load a waypoint table from ``.csv`` or ``.yaml``/``.yml``.

        CSV: optional header row; first column is time, then one column per
        joint; header columns whose name starts with ``qd`` (e.g. ``qd1, qd2``)
        are joint rates (rad/s), those starting with ``tau`` (e.g.
        ``tau1, tau2``) feed-forward torques (N m), one per joint each, both
        optional.  Without a header all columns after time are joints.  ``#``
        comment lines and blank lines are ignored.  Example::

            t,q1,q2,qd1,qd2,tau1,tau2
            0.0,0.0,1.5708,0.0,0.0,0.0,0.0
            1.0,0.2,1.2,0.0,0.0,0.1,-0.05

        YAML schema::

            joint_names: [q1, q2]        # optional; fixes the joint count
            points:                      # rows [t, q1, ..., qn]
              - [0.0, 0.0, 1.5708]
              - [1.0, 0.2, 1.2]
            qd:                          # optional; rows [qd1, ..., qdn]
              - [0.0, 0.0]
              - [0.0, 0.0]
            tau:                         # optional; rows [tau1, ..., taun]
              - [0.0, 0.0]
              - [0.1, -0.05]
            description: free text       # optional, ignored
        """
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        if ext == '.csv':
            return cls._from_csv(path)
        if ext in ('.yaml', '.yml'):
            return cls._from_yaml(path)
        raise ValueError(
            f'{path}: unknown waypoint file type {ext!r} (use .csv, .yaml or .yml)')

    @classmethod
    def _from_csv(cls, path):
        rows = []
        with open(path, newline='') as fh:
            for lineno, row in enumerate(csv.reader(fh), start=1):
                cells = [c.strip() for c in row]
                if not cells or all(c == '' for c in cells) or cells[0].startswith('#'):
                    continue
                rows.append((lineno, cells))
        if not rows:
            raise ValueError(f'{path}: no data rows')
        header = None
        lineno0, first = rows[0]
        if not all(_is_number(c) for c in first):
            header = first
            rows = rows[1:]
        ncol = len(header) if header is not None else len(rows[0][1]) if rows else 0
        if ncol < 2:
            raise ValueError(
                f'{path}: need a time column and at least one joint column, got {ncol} column(s)')
        data = []
        for lineno, cells in rows:
            if len(cells) != ncol:
                raise ValueError(
                    f'{path}: line {lineno}: expected {ncol} columns, got {len(cells)}')
            vals = []
            for c in cells:
                try:
                    v = float(c)
                except ValueError:
                    raise ValueError(f'{path}: line {lineno}: {c!r} is not a number') from None
                if not math.isfinite(v):
                    raise ValueError(f'{path}: line {lineno}: NaN/inf value {c!r}')
                vals.append(v)
            data.append(vals)
        if len(data) < 2:
            raise ValueError(f'{path}: need at least 2 waypoint rows, got {len(data)}')
        A = np.array(data)
        if header is None:
            q_idx, qd_idx, tau_idx, names = list(range(1, ncol)), [], [], None
        else:
            names_all = header[1:]
            if len(set(header)) != len(header):
                raise ValueError(f'{path}: duplicate column names in header {header}')
            kind = ['tau' if h.lower().startswith('tau') else 'qd' if h.lower().startswith('qd')
                    else 'q' for h in names_all]
            q_idx, qd_idx, tau_idx = ([i + 1 for i, k in enumerate(kind) if k == want]
                                      for want in ('q', 'qd', 'tau'))
            if not q_idx:
                raise ValueError(f'{path}: no joint columns in header {header}')
            for idx, what in ((tau_idx, 'torque (tau*)'), (qd_idx, 'joint-rate (qd*)')):
                if idx and len(idx) != len(q_idx):
                    raise ValueError(
                        f'{path}: {len(idx)} {what} columns for {len(q_idx)} joint columns')
            names = [header[i] for i in q_idx]
        try:
            return cls(A[:, 0], A[:, q_idx], A[:, tau_idx] if tau_idx else None, names,
                       velocities=A[:, qd_idx] if qd_idx else None)
        except ValueError as exc:
            raise ValueError(f'{path}: {exc}') from None

    _YAML_KEYS = ('joint_names', 'points', 'qd', 'tau', 'description')

    @classmethod
    def _from_yaml(cls, path):
        import yaml  # lazy

        with open(path) as fh:
            try:
                doc = yaml.safe_load(fh)
            except yaml.YAMLError as exc:
                raise ValueError(f'{path}: invalid YAML: {exc}') from None
        if not isinstance(doc, dict):
            raise ValueError(f'{path}: top level must be a mapping with a "points" key')
        unknown = sorted(set(map(str, doc)) - set(cls._YAML_KEYS))
        if unknown:
            raise ValueError(f'{path}: unknown key(s) {unknown}; allowed: {list(cls._YAML_KEYS)}')
        if 'points' not in doc:
            raise ValueError(f'{path}: missing "points" (list of [t, q1, ..., qn] rows)')
        points = doc['points']
        if not isinstance(points, list) or not points:
            raise ValueError(f'{path}: "points" must be a non-empty list of rows')
        names = doc.get('joint_names')
        if names is not None:
            if not isinstance(names, list) or not names:
                raise ValueError(f'{path}: "joint_names" must be a non-empty list')
            n = len(names)
        else:
            n = len(points[0]) - 1 if isinstance(points[0], list) else 0
            if n < 1:
                raise ValueError(f'{path}: points row 0 must be [t, q1, ..., qn]')
        P = _yaml_table(path, 'points', points, n + 1)
        tables = {}
        for key in ('qd', 'tau'):
            rows = doc.get(key)
            tables[key] = None
            if rows is not None:
                if not isinstance(rows, list) or len(rows) != len(points):
                    raise ValueError(
                        f'{path}: "{key}" must be a list with one row per point ({len(points)})')
                tables[key] = _yaml_table(path, key, rows, n)
        try:
            return cls(P[:, 0], P[:, 1:], tables['tau'], names, velocities=tables['qd'])
        except ValueError as exc:
            raise ValueError(f'{path}: {exc}') from None

    def to_file(self, path) -> None:
        """Write the table (original times, with t0) as CSV or YAML, by extension."""
        path = os.fspath(path)
        ext = os.path.splitext(path)[1].lower()
        t = self.times + self.t0
        names = list(self.joint_names) if self.joint_names else [
            f'q{i + 1}' for i in range(self._n)]
        if ext == '.csv':
            header = ['t'] + names
            cols = [t[:, None], self.positions]
            if self.velocities_table is not None:
                header += [f'qd{i + 1}' for i in range(self._n)]
                cols.append(self.velocities_table)
            if self.feedforward_table is not None:
                header += [f'tau{i + 1}' for i in range(self._n)]
                cols.append(self.feedforward_table)
            A = np.hstack(cols)
            with open(path, 'w', newline='') as fh:
                fh.write(','.join(header) + '\n')
                for row in A:
                    fh.write(','.join(repr(float(v)) for v in row) + '\n')
        elif ext in ('.yaml', '.yml'):
            import yaml

            doc = {'joint_names': names,
                   'points': np.hstack([t[:, None], self.positions]).tolist()}
            if self.velocities_table is not None:
                doc['qd'] = self.velocities_table.tolist()
            if self.feedforward_table is not None:
                doc['tau'] = self.feedforward_table.tolist()
            with open(path, 'w') as fh:
                yaml.safe_dump(doc, fh, default_flow_style=None, sort_keys=False)
        else:
            raise ValueError(f'{path}: unknown waypoint file type {ext!r} (use .csv, .yaml or .yml)')


def _joint_table(values, shape, name, what):
    """A (rows, joints) table of ``shape`` (a 1-joint table may be 1-D), finite; None stays None."""
    if values is None:
        return None
    A = np.array(values, dtype=float)
    if A.ndim == 1 and shape[1] == 1:
        A = A[:, None]
    if A.shape != shape:
        raise ValueError(f'{name} table must have shape {shape} (one {what} per joint and row), '
                         f'got {A.shape}')
    if not np.all(np.isfinite(A)):
        raise ValueError(f'{name} ({what}s) contain NaN/inf at row {_first_bad(A)}')
    return A


def _first_bad(a) -> int:
    a = np.asarray(a).reshape(len(a), -1)
    return int(np.flatnonzero(~np.all(np.isfinite(a), axis=1))[0])


def _is_number(s: str) -> bool:
    try:
        float(s)
    except ValueError:
        return False
    return True


def _yaml_table(path, key, rows, width) -> np.ndarray:
    out = []
    for i, row in enumerate(rows):
        if not isinstance(row, (list, tuple)) or len(row) != width:
            got = len(row) if isinstance(row, (list, tuple)) else type(row).__name__
            raise ValueError(f'{path}: {key} row {i}: expected {width} values, got {got}')
        vals = []
        for v in row:
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise ValueError(f'{path}: {key} row {i}: {v!r} is not a number')
            if not math.isfinite(float(v)):
                raise ValueError(f'{path}: {key} row {i}: NaN/inf value')
            vals.append(float(v))
        out.append(vals)
    return np.array(out)


# --------------------------------------------------------------------------
# factory
# --------------------------------------------------------------------------

_SPEC_KEYS = {
    # type: (required keys, optional keys)
    'yao1993': ((), ('L', 'a', 'b', 'duration', 'elbow')),
    'quintic': (('q0', 'qf', 'duration'), ()),
    'quintic_tip': (('p0', 'pf', 'duration'), ('elbow',)),
    'cartesian_quintic': (('p0', 'pf', 'duration'), ('elbow',)),
    'waypoints': (('file',), ()),
}


def make_trajectory(spec: dict, lengths=None, base_dir=None) -> JointTrajectory:
    """Build a trajectory from a parameter dict.

    ``spec['type']`` is one of:

    * ``'yao1993'``: optional ``L`` (default ``lengths[0]``), ``a`` (0.1),
      ``b`` (0.01), ``duration`` (3.0), ``elbow`` ('down') -- Yao 1993 eq. 28;
    * ``'quintic'``: ``q0``, ``qf``, ``duration`` (joint space);
    * ``'quintic_tip'``: ``p0``, ``pf``, ``duration``, optional ``elbow``
      (joint-space quintic between IK solutions);
    * ``'cartesian_quintic'``: ``p0``, ``pf``, ``duration``, optional
      ``elbow`` (straight tip line);
    * ``'waypoints'``: ``file`` (CSV/YAML; relative paths resolve against
      ``base_dir`` when given).

    ``lengths`` (L1, L2) are required by the IK-based types; when given, the
    joint count of the result must match ``len(lengths)``.  Unknown types,
    unknown or missing keys raise ValueError.
    """
    if not isinstance(spec, dict):
        raise ValueError(f'trajectory spec must be a dict, got {type(spec).__name__}')
    if 'type' not in spec:
        raise ValueError(f"trajectory spec is missing 'type' (one of {sorted(_SPEC_KEYS)})")
    typ = spec['type']
    if typ not in _SPEC_KEYS:
        raise ValueError(
            f'unknown trajectory type {typ!r}; expected one of {sorted(_SPEC_KEYS)}')
    required, optional = _SPEC_KEYS[typ]
    missing = [k for k in required if k not in spec]
    if missing:
        raise ValueError(f'trajectory type {typ!r} is missing key(s) {missing}')
    unknown = sorted(set(spec) - set(required) - set(optional) - {'type'})
    if unknown:
        raise ValueError(
            f'trajectory type {typ!r} got unknown key(s) {unknown}; allowed: '
            f'{list(required) + list(optional)}')

    L = None
    if lengths is not None:
        L = _as_vector(lengths, 'lengths')
    if typ in ('yao1993', 'quintic_tip', 'cartesian_quintic'):
        if L is None or L.size != 2:
            raise ValueError(
                f'trajectory type {typ!r} needs the two link lengths (L1, L2), got {lengths!r}')
    elbow = spec.get('elbow', 'down')

    if typ == 'yao1993':
        traj = Yao1993Trajectory(spec.get('L', L[0]), a=spec.get('a', 0.1),
                                 b=spec.get('b', 0.01),
                                 duration=spec.get('duration', 3.0), elbow=elbow,
                                 lengths=tuple(L))
    elif typ == 'quintic':
        traj = QuinticTrajectory(spec['q0'], spec['qf'], spec['duration'])
    elif typ == 'quintic_tip':
        traj = QuinticTrajectory.from_tip_points(spec['p0'], spec['pf'], spec['duration'],
                                                 L[0], L[1], elbow)
    elif typ == 'cartesian_quintic':
        traj = CartesianQuinticTrajectory(spec['p0'], spec['pf'], spec['duration'],
                                          L[0], L[1], elbow)
    else:  # waypoints
        f = spec['file']
        if not isinstance(f, (str, os.PathLike)) or not str(f):
            raise ValueError(f"waypoints 'file' must be a path, got {f!r}")
        f = os.fspath(f)
        if base_dir is not None and not os.path.isabs(f):
            f = os.path.join(os.fspath(base_dir), f)
        if not os.path.isfile(f):
            raise ValueError(f'waypoints file not found: {f}')
        traj = WaypointTrajectory.from_file(f)

    if L is not None and traj.n_joints != L.size:
        raise ValueError(
            f'trajectory type {typ!r} has {traj.n_joints} joints but the arm has '
            f'{L.size} links')
    return traj
