"""Joint references from analytic tip paths of the 2-link arm (IK on a fixed elbow branch):
Yao 1993 eq. (28) and a straight tip line with a quintic time scaling."""

from __future__ import annotations

import math

import numpy as np

from .base import JointTrajectory, finite_vector, check_duration, readonly, quintic_time_scaling
from .planar_ik import (check_lengths, elbow_sign, ik_core, solve_jacobian, wrap_angle,
                        planar_2link_ik_acceleration)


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
        self.L1, self.L2 = check_lengths(L1, L2)
        self._sign = elbow_sign(elbow)
        self.elbow = elbow
        self._duration = check_duration(duration)
        self._n = 2
        self.lengths = (self.L1, self.L2)
        p0 = self._tip(np.array([0.0]))[0][0]
        self._phi0 = math.atan2(p0[1], p0[0])
        q1_raw0, _ = ik_core(p0[0], p0[1], self.L1, self.L2, self._sign)
        self._q1_offset = float(wrap_angle(q1_raw0) - q1_raw0)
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
        q1, q2 = ik_core(p[:, 0], p[:, 1], self.L1, self.L2, self._sign,
                          phi_ref=self._phi0)
        q = np.stack([q1 + getattr(self, '_q1_offset', 0.0), q2], axis=-1)
        qd = solve_jacobian(q, pd, self.L1, self.L2)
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
        cands = [0.0, check_duration(duration)]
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
        self.p0 = readonly(finite_vector(p0, 'p0', 2))
        self.pf = readonly(finite_vector(pf, 'pf', 2))
        T = check_duration(duration)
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

