"""The joint-trajectory interface, the rest-to-rest quintic time scaling and argument checks."""

from __future__ import annotations

import math
from typing import Optional

import numpy as np

from flexarm_sim.kinematics import planar_fk


def check_duration(duration) -> float:
    """A motion duration as a float; ValueError unless it is finite and > 0."""
    try:
        d = float(duration)
    except (TypeError, ValueError):
        raise ValueError(f'duration must be a number, got {duration!r}') from None
    if not (math.isfinite(d) and d > 0):
        raise ValueError(f'duration must be finite and > 0, got {duration!r}')
    return d


def finite_vector(v, name: str, n: Optional[int] = None) -> np.ndarray:
    """``v`` as a finite 1-D float array (of ``n`` entries if given); ValueError otherwise."""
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


def readonly(a: np.ndarray) -> np.ndarray:
    """A read-only float copy of ``a`` (trajectory parameters cannot be changed in place)."""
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
        self._q_start = readonly(q0)
        self._q_end = readonly(qf)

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

