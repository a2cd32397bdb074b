"""The rest-to-rest quintic in joint space."""

from __future__ import annotations

import numpy as np

from .base import JointTrajectory, finite_vector, check_duration, readonly, quintic_time_scaling
from .planar_ik import planar_2link_ik


class QuinticTrajectory(JointTrajectory):
    """Rest-to-rest quintic in joint space:
    ``q(t) = q0 + (qf - q0) s(t/T)``, ``s = 10 tau^3 - 15 tau^4 + 6 tau^5``
    (zero velocity and acceleration at both ends)."""

    def __init__(self, q0, qf, duration):
        self.q0 = readonly(finite_vector(q0, 'q0'))
        self.qf = readonly(finite_vector(qf, 'qf', self.q0.size))
        self._n = self.q0.size
        self._duration = check_duration(duration)
        self._finish()

    @classmethod
    def from_tip_points(cls, p0, pf, duration, L1, L2, elbow='down'):
        """Quintic in joint space between the IK solutions of tip points p0
        and pf (same elbow branch; q1 values as returned by
        :func:`planar_2link_ik`, i.e. in (-pi, pi], no shortest-way
        unwrapping).  The tip does *not* move on a straight line."""
        p0 = finite_vector(p0, 'p0', 2)
        pf = finite_vector(pf, 'pf', 2)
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

