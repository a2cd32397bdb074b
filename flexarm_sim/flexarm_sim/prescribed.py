"""The flexible response to a prescribed joint motion (MLCC paper eq. 2, open-loop steps 2–4).

With q_r(t) prescribed, the modes follow eq. 2-II,
``q̈_f = −M_ff⁻¹ (M_fr q̈_r + N_f)``, and the joint torque that produces the motion
is eq. 2-I, ``τ = M_rr q̈_r + M_rf q̈_f + N_r``. This is the model of the open-loop
MLCC iteration (Yao 1993 eq. 18–24) and the torque table of the open-loop controller.
"""

from __future__ import annotations

import math

import numpy as np

from . import kernels
from .model import FlexibleArm


def prescribed_motion(arm: FlexibleArm, trajectory, dt: float = 1e-3, duration=None,
                      q_f0=None, qd_f0=None) -> dict:
    """Response of ``arm`` to the joint motion ``trajectory.sample`` over [0, T].

    T = ``duration`` (default ``trajectory.duration``). Classical RK4 of eq. 2-II with step
    ``h = T/ceil(T/dt)`` (the reference sampled at the nodes and half steps of that grid),
    from ``q_f0``, ``qd_f0`` (default: modes at rest). Returns a dict of arrays, one row
    per node t_k = k h: ``t``; ``q``, ``qd``, ``qdd`` (n_dof columns: the reference, then
    the modes); ``tau`` (eq. 2-I); ``tip`` (flexible tip position). FloatingPointError if
    the modes diverge.
    """
    dt = float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f'dt must be a finite number > 0, got {dt!r}')
    T = float(trajectory.duration if duration is None else duration)
    nj, nd = arm.n_joints, arm.n_dof
    if trajectory.n_joints != nj:
        raise ValueError(f'trajectory has {trajectory.n_joints} joints, the arm {nj}')
    steps = max(1, int(math.ceil(T / dt - 1e-9)))
    h = T / steps
    th = np.linspace(0.0, T, 2 * steps + 1)      # nodes and half steps
    qr, qdr, qddr = (np.ascontiguousarray(a) for a in trajectory.sample(th))
    km = arm.kernel_model
    m_p, i_p = float(arm.payload_mass), float(arm.payload_inertia)
    M, N, out3 = np.empty((nd, nd)), np.empty(nd), np.empty(3)
    r, fl = slice(0, nj), slice(nj, nd)
    nf = nd - nj
    q = np.empty(nd)
    qd = np.empty(nd)

    def acc(j, y):
        q[r] = qr[j]
        q[fl] = y[:nf]
        qd[r] = qdr[j]
        qd[fl] = y[nf:]
        kernels.mass_bias(q, qd, km, m_p, i_p, M, N, out3)
        return -np.linalg.solve(M[fl, fl], M[fl, r] @ qddr[j] + N[fl])

    y = np.zeros(2 * nf)
    if q_f0 is not None:
        y[:nf] = q_f0
    if qd_f0 is not None:
        y[nf:] = qd_f0
    k = steps + 1
    Q = np.empty((k, nd))
    QD = np.empty((k, nd))
    QDD = np.empty((k, nd))
    TAU = np.empty((k, nj))
    TIP = np.empty((k, 2))

    def record(i, y):
        a = acc(2 * i, y)
        Q[i, r], Q[i, fl] = qr[2 * i], y[:nf]
        QD[i, r], QD[i, fl] = qdr[2 * i], y[nf:]
        QDD[i, r], QDD[i, fl] = qddr[2 * i], a
        TAU[i] = M[r, r] @ qddr[2 * i] + M[r, fl] @ a + N[r]
        TIP[i] = out3[:2]
        return a

    if nf == 0:
        for i in range(k):
            record(i, y)
    else:
        k1a = record(0, y)
        for i in range(steps):
            j = 2 * i
            k1 = np.concatenate([y[nf:], k1a])
            y2 = y + 0.5 * h * k1
            k2 = np.concatenate([y2[nf:], acc(j + 1, y2)])
            y3 = y + 0.5 * h * k2
            k3 = np.concatenate([y3[nf:], acc(j + 1, y3)])
            y4 = y + h * k3
            k4 = np.concatenate([y4[nf:], acc(j + 2, y4)])
            y = y + (h / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
            if not np.all(np.isfinite(y)):
                raise FloatingPointError(f'open-loop response diverged at t = {(i + 1) * h:g} s')
            k1a = record(i + 1, y)
    return {"t": th[::2].copy(), "q": Q, "qd": QD, "qdd": QDD, "tau": TAU, "tip": TIP}
