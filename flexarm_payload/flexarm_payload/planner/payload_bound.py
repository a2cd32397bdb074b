"""Upper bound on the payload of any envelope-feasible torque history (direct method, full preview).

The task is the search's (:class:`flexarm_payload.search.SearchConfig`): the plant arm, the
joint reference, the accuracy bound R_p, the control period and the run duration. A torque
history is the sequence τ_k held over [t_k, t_k+1) (what a controller at the control rate can
command); "carries m" is the project's open-loop verdict (:func:`flexarm_payload.verdict.evaluate_trial`
with both constraints): at every sample k = 0..N−1 the torque inside the DC-motor envelope at
the joint speed q̇(t_k) (MLCC eq. 42–43) and the flexible tip within R_p of the reference tip
(Yao 1993 eq. 8). The largest such m over all histories bounds every controller on that plant.

Method: sequential linear programming on the exact discrete plant, max m subject to
x_{k+1} = Φ(x_k, τ_k, m), where Φ is the plant's own integrator step
(:func:`flexarm_sim.kernels.rk4_step`, the map :class:`flexarm_sim.simulator.Simulator` applies),
x_0 at rest at the start of the reference. The history is parameterised as a block-wise
feed-forward U plus a fixed joint PD around the reference, τ_k = U_b(k) − K (x_k − x_ref,k):
any U gives a torque history (the recorded τ_k, replayed open loop they give the same motion),
and the PD keeps the sensitivities of a 3 s horizon of an undamped arm small. Each iterate is a
rollout of the plant, so the dynamics hold exactly; the LP linearises the rollout (Jacobians
of Φ by central differences, chained through the PD), with the envelope rows
±(τ_k + K2 q̇_k) ≤ K1 and the tip rows |p_k − r_k| + n_kᵀ C_k δq_k ≤ R_p (both normalised), an
ℓ∞ elastic slack, a box trust region on δU and δm and an ℓ1 proximal cost on δU (keeps the
LP's steps off the box's corners). A step that leaves the feasible set is corrected by up to
``corrections`` LPs at fixed m (minimum slack) and accepted only if the corrected rollout is
feasible with more payload. ``hold`` sets the torque mesh (samples per block), for the
mesh-convergence check. The result is a local optimum of a non-convex problem: "a history
that carries this much exists"; an upper bound for controllers as far as no better local
optimum exists.
"""

from __future__ import annotations

import dataclasses
import math
import time
from typing import Callable, Optional

import numpy as np
import scipy.sparse as sp
from scipy.optimize import linprog
from numba import njit

from flexarm_sim import FlexibleArm, jit_cache, kernels
from flexarm_sim.kinematics import planar_fk
from flexarm_sim.prescribed import prescribed_motion
from flexarm_sim.simulator import Simulator, resolve_substeps

from ..verdict import TrialVerdict, evaluate_trial

__all__ = ['BoundSettings', 'PayloadBound', 'payload_bound', 'bound_verdict', 'rollout']


@njit(cache=True, nogil=True)
def _linearise(states, taus, dt, substeps, km, m_p, i_p, eps, out):
    """Central-difference Jacobians of the plant step along a rollout into out = (A, B, S, P, C):
    A_k = ∂Φ/∂x, B_k = ∂Φ/∂τ, S_k = ∂Φ/∂m at (x_k, τ_k, m_p); P_k the flexible tip at x_k,
    C_k = ∂tip/∂q there."""
    A, B, S, P, C = out
    nx = states.shape[1]
    n = nx // 2
    nj = taus.shape[1]
    yp = np.empty(nx)
    ym = np.empty(nx)
    tp = np.empty(nj)
    qp = np.empty(n)
    out = np.empty(2)
    outm = np.empty(2)
    for k in range(taus.shape[0]):
        x = states[k]
        for j in range(nx):
            yp[:] = x
            ym[:] = x
            yp[j] += eps
            ym[j] -= eps
            kernels.rk4_step(yp, taus[k], dt, substeps, km, m_p, i_p)
            kernels.rk4_step(ym, taus[k], dt, substeps, km, m_p, i_p)
            A[k, :, j] = (yp - ym) / (2.0 * eps)
        for j in range(nj):
            tp[:] = taus[k]
            tp[j] += eps
            yp[:] = x
            kernels.rk4_step(yp, tp, dt, substeps, km, m_p, i_p)
            tp[j] -= 2.0 * eps
            ym[:] = x
            kernels.rk4_step(ym, tp, dt, substeps, km, m_p, i_p)
            B[k, :, j] = (yp - ym) / (2.0 * eps)
        yp[:] = x
        ym[:] = x
        kernels.rk4_step(yp, taus[k], dt, substeps, km, m_p + eps, i_p)
        kernels.rk4_step(ym, taus[k], dt, substeps, km, m_p - eps, i_p)
        S[k] = (yp - ym) / (2.0 * eps)
        kernels.tip_position(x[:n], km, P[k])
        for j in range(n):
            qp[:] = x[:n]
            qp[j] += eps
            kernels.tip_position(qp, km, out)
            qp[j] -= 2.0 * eps
            kernels.tip_position(qp, km, outm)
            C[k, 0, j] = (out[0] - outm[0]) / (2.0 * eps)
            C[k, 1, j] = (out[1] - outm[1]) / (2.0 * eps)


@njit(cache=True, nogil=True)
def _rollout(x0, ff, ref, gains, dt, substeps, km, m_p, i_p, states, taus):
    """The plant under τ_k = ff_k − kp (q_k − q_ref,k) − kd (q̇_k − q̇_ref,k) on the joints
    (ref = (q_ref, q̇_ref), gains = (kp, kd)), τ_k held over the period (kernels.rk4_step):
    states[0] = x0, states[k+1] after τ_k."""
    q_ref, qd_ref = ref
    kp, kd = gains
    n = x0.shape[0] // 2
    nj = ff.shape[1]
    x = x0.copy()
    states[0] = x
    for k in range(ff.shape[0]):
        for j in range(nj):
            taus[k, j] = ff[k, j] - kp[j] * (x[j] - q_ref[k, j]) - kd[j] * (x[n + j] - qd_ref[k, j])
        kernels.rk4_step(x, taus[k], dt, substeps, km, m_p, i_p)
        states[k + 1] = x


@njit(cache=True, nogil=True)
def _tips(states, km, P):
    """Flexible tip positions of the rows of ``states`` (kernels.tip_position)."""
    n = states.shape[1] // 2
    for k in range(states.shape[0]):
        kernels.tip_position(states[k, :n], km, P[k])


@dataclasses.dataclass(frozen=True)
class BoundSettings:
    """How :func:`payload_bound` solves.

    ``hold``: samples per torque block (1 = a free torque at every control period);
    ``margin``: relative back-off of R_p and of the envelope inside the LP (so the found
    history passes the verdict with rounding to spare); ``trust``: first trust-region half
    width on δτ as a fraction of the stall torque, ``trust_m`` on δm (kg); ``mu``: merit weight of
    the normalised violation (kg per unit); ``tol``: stop when the LP's predicted merit gain is
    below this (kg); ``max_iter``: at most this many LPs; ``eps``: difference step.
    """
    hold: int = 1
    margin: float = 1e-5
    trust: float = 0.05
    trust_m: float = 0.5
    mu: float = 100.0
    tol: float = 1e-4
    max_iter: int = 200
    eps: float = 1e-6
    m_start: float = 1.0
    active: float = 0.7
    corrections: int = 3
    prox: float = 1.0
    feedback_bandwidth: float = 5.0


@dataclasses.dataclass
class PayloadBound:
    """Result of :func:`payload_bound`: the payload, the torque history that carries it, the
    verdict of its re-simulation on the plant, and the iteration log."""
    payload: float
    t: np.ndarray          # (N,) sample times
    tau: np.ndarray        # (N, nj) the torque history
    states: np.ndarray     # (N+1, 2n) its rollout
    verdict: TrialVerdict  # evaluate_trial of the Simulator's re-run (open loop, both constraints)
    converged: bool
    iterations: list       # (m, violation, trust, accepted, predicted gain) per LP
    wall_time: float
    settings: BoundSettings
    message: str = ''


class _Task:
    """The discrete task: plant, reference tips, envelope constants, rest start."""

    def __init__(self, config, settings: BoundSettings):
        self.arm = FlexibleArm(config.plant_params(0.0))
        self.i_p = float(self.arm.payload_inertia)
        self.dt = float(config.control_period)
        self.substeps = resolve_substeps(config.substeps, self.arm, self.dt)
        self.N = int(round(config.duration / self.dt))
        self.t = np.arange(self.N) * self.dt
        self.traj = config.trajectory()
        q_ref, qd_ref, _ = self.traj.sample(self.t)
        self.q_ref, self.qd_ref = np.ascontiguousarray(q_ref), np.ascontiguousarray(qd_ref)
        self.tip_ref = planar_fk(q_ref, [lk.length for lk in self.arm.params.links])
        self.n, self.nj = self.arm.n_dof, self.arm.n_joints
        self.x0 = np.zeros(2 * self.n)
        self.x0[:self.nj] = q_ref[0]
        lim = self.arm.params.motor_limits()
        if np.any(np.isfinite(lim.torque_limit)) or np.any(lim.command_gain != 1.0):
            raise ValueError('payload_bound handles torque_speed motors commanded in torque only '
                             f'(arm {self.arm.params.name!r} has a torque cap or a current command)')
        self.stall, self.K1, self.K2 = lim.k1, lim.k1, lim.k2
        self.km_free = self.arm.kernel_model._replace(clamp=np.zeros(1, dtype=np.int64))  # no clamp
        self.r_p = float(config.accuracy_bound)
        self.hold = int(settings.hold)
        if self.hold < 1:
            raise ValueError(f'hold must be >= 1, got {settings.hold!r}')
        self.nb = -(-self.N // self.hold)            # torque blocks
        self.block = np.arange(self.N) // self.hold  # block of each sample
        # joint PD around the reference (a parameterisation of the history, not a controller:
        # it keeps the long-horizon sensitivities small); rigid joint inertias at the start
        M = self.arm.with_payload(settings.m_start).mass_matrix(self.x0[:self.n])
        w = float(settings.feedback_bandwidth)
        inertia = np.diag(M)[:self.nj]
        self.kp, self.kd = inertia * w ** 2, 2.0 * 0.7 * inertia * w
        self.K = np.zeros((self.nj, 2 * self.n))
        self.K[np.arange(self.nj), np.arange(self.nj)] = self.kp
        self.K[np.arange(self.nj), self.n + np.arange(self.nj)] = self.kd

    def rollout(self, U, m):
        """States (N+1, 2n) and torques (N, nj) of the plant under the block feed-forward U
        (nb, nj) plus the joint PD (:func:`_rollout`), no clamp."""
        ff = np.ascontiguousarray(U[self.block])
        states = np.empty((self.N + 1, 2 * self.n))
        taus = np.empty_like(ff)
        _rollout(self.x0, ff, (self.q_ref, self.qd_ref), (self.kp, self.kd), self.dt, self.substeps,
                 self.km_free, float(m), self.i_p, states, taus)
        return states, taus

    def violation(self, states, taus, margin):
        """Normalised worst violation: tip (|p − r| − R_p')/R_p and envelope excess / K1."""
        P = np.empty((self.N, 2))
        _tips(np.ascontiguousarray(states[:self.N]), self.arm.kernel_model, P)
        g = np.linalg.norm(P - self.tip_ref, axis=1)
        tip = np.max(g - self.r_p * (1 - margin)) / self.r_p
        qd = states[:self.N, self.n:self.n + self.nj]
        lim = self.K1 * (1 - margin)
        env = np.max((np.abs(taus + self.K2 * qd) - lim) / self.K1)
        if not (np.isfinite(tip) and np.isfinite(env)):
            return math.inf
        return max(0.0, tip, env)


def _sensitivities(task: _Task, states, taus, m, eps):
    """Tip distances g (N,), their gradients (N, nv) and the joint rates' gradients (N, nj, nv)
    with respect to z = [δU (nb·nj), δm] along a rollout (forward recursion of the step
    Jacobians through the joint PD: dτ_k/dz = E_k − K G_k, G_{k+1} = A_k G_k + B_k dτ_k/dz + S_k e_m),
    and the torques' gradients (N, nj, nv)."""
    N, n, nj, nb = task.N, task.n, task.nj, task.nb
    nx = 2 * n
    A = np.empty((N, nx, nx))
    B = np.empty((N, nx, nj))
    S = np.empty((N, nx))
    P = np.empty((N, 2))
    C = np.empty((N, 2, n))
    _linearise(np.ascontiguousarray(states), taus, task.dt, task.substeps, task.arm.kernel_model,
               float(m), task.i_p, eps, (A, B, S, P, C))
    nv = nb * nj + 1
    d = P - task.tip_ref
    g = np.linalg.norm(d, axis=1)
    nrm = np.divide(d, g[:, None], out=np.zeros_like(d), where=g[:, None] > 0)
    tip_grad = np.zeros((N, nv))
    qd_grad = np.zeros((N, nj, nv))
    tau_grad = np.zeros((N, nj, nv))
    G = np.zeros((nx, nv))
    for k in range(N):
        w = (task.block[k] + 1) * nj                  # columns that can be non-zero
        T = -task.K @ G                               # dτ_k/dz = E_k − K G_k
        b = task.block[k] * nj
        T[:, b:b + nj] += np.eye(nj)
        tip_grad[k] = nrm[k] @ (C[k] @ G[:n])
        qd_grad[k] = G[n:n + nj]
        tau_grad[k] = T
        G[:, :w] = A[k] @ G[:, :w] + B[k] @ T[:, :w]
        G[:, -1] = A[k] @ G[:, -1] + B[k] @ T[:, -1] + S[k]
    return g, tip_grad, qd_grad, tau_grad


def _lp(task: _Task, states, taus, m, trust, trust_m, s: BoundSettings, rows_in, m_step='free'):
    """The LP of one SLP step: (δU (nb, nj), δm, slack) or None. Only the rows of the working
    set ``rows_in`` (tip (N,), envelope (2, nj, N) booleans; see :func:`_near`) enter; the
    rollout of the step checks every row. ``m_step``: 'free' (maximise m), 'fixed' (δm = 0,
    minimise the slack: a correction) or 'down' (δm ≤ 0, minimise the slack: restoration of
    an infeasible iterate)."""
    N, n, nj, nb = task.N, task.n, task.nj, task.nb
    g, tip_grad, qd_grad, tau_grad = _sensitivities(task, states, taus, m, s.eps)
    nv = nb * nj + 1
    rows, rhs = [], []
    lim = 1.0 - 2.0 * s.margin   # tighter than the acceptance test (violation at 1 × margin)
    tk = np.flatnonzero(rows_in[0])
    rows.append(tip_grad[tk] / task.r_p)
    rhs.append(lim - g[tk] / task.r_p)
    qd = states[:N, n:n + nj]
    for j in range(nj):
        grad = (tau_grad[:, j] + task.K2[j] * qd_grad[:, j]) / task.K1[j]
        val = (taus[:, j] + task.K2[j] * qd[:, j]) / task.K1[j]
        for side, sign in enumerate((1.0, -1.0)):
            ek = np.flatnonzero(rows_in[1][side, j])
            rows.append(sign * grad[ek])
            rhs.append(lim - sign * val[ek])
    A_ub = np.vstack(rows)
    A_ub = np.hstack([A_ub, -np.ones((A_ub.shape[0], 1))])      # the elastic slack
    b_ub = np.concatenate(rhs)
    cost = np.zeros(nv + 1)
    cost[nv - 1] = -1.0 if m_step == 'free' else 0.0
    cost[nv] = s.mu
    du = np.tile(trust * task.K1, nb)
    dm = {'free': (max(-trust_m, -m), trust_m), 'fixed': (0.0, 0.0),
          'down': (max(-trust_m, -m), 0.0)}[m_step]
    # δU = p − q with 0 ≤ p, q ≤ trust·K1 and an ℓ1 proximal cost on p + q: a step to the
    # box's corner in every torque costs s.prox · trust_m kg (keeps LP steps off the corners)
    nu = nv - 1
    w = np.tile(s.prox * trust_m / (nu * trust * task.K1), nb)
    A_split = np.hstack([A_ub[:, :nu], -A_ub[:, :nu], A_ub[:, nu:]])
    c_split = np.r_[w, w, cost[nu:]]
    bounds = [(0.0, d) for d in du] * 2 + [dm, (0.0, None)]
    res = linprog(c_split, A_ub=sp.csr_matrix(A_split), b_ub=b_ub, bounds=bounds, method='highs')
    if res.status != 0:
        return None
    z = res.x
    return (z[:nu] - z[nu:2 * nu]).reshape(nb, nj), float(z[2 * nu]), float(z[2 * nu + 1])


def _near(task: _Task, states, taus, active):
    """Rows at or above ``active`` of their bound: tip (N,), envelope (2, nj, N) booleans."""
    P = np.empty((task.N, 2))
    _tips(np.ascontiguousarray(states[:task.N]), task.arm.kernel_model, P)
    g = np.linalg.norm(P - task.tip_ref, axis=1)
    val = (taus + task.K2 * states[:task.N, task.n:task.n + task.nj]) / task.K1
    return g >= active * task.r_p, np.stack([val.T >= active, -val.T >= active])


class _Iterate:
    """Block torques U and payload m with their rollout and normalised violation."""

    def __init__(self, task: _Task, U, m, s: BoundSettings):
        self.U, self.m = U, float(m)
        self.states, self.taus = task.rollout(U, m)
        self.viol = task.violation(self.states, self.taus, s.margin)


def _grow(rows_in, near):
    """The working set only grows."""
    return rows_in[0] | near[0], rows_in[1] | near[1]


def payload_bound(config, settings: BoundSettings = BoundSettings(), guess=None,
                  progress: Optional[Callable[[str], None]] = None) -> PayloadBound:
    """The largest payload an envelope-feasible torque history carries on ``config``'s task.

    ``config``: a :class:`flexarm_payload.search.SearchConfig` (plant arm, reference,
    R_p, control period, substeps, run duration). ``guess``: (payload, torques (N, nj)) to
    start from, default the eq. 2-I torque of the prescribed reference at ``settings.m_start``
    (:func:`flexarm_sim.prescribed.prescribed_motion`). Returns the last accepted iterate
    with the verdict of its re-simulation by :class:`flexarm_sim.simulator.Simulator`
    (:func:`bound_verdict`).
    """
    s = settings
    say = progress or (lambda _m: None)
    t0 = time.perf_counter()
    task = _Task(config, s)
    if guess is None:
        m = float(s.m_start)
        pm = prescribed_motion(task.arm.with_payload(m), task.traj, task.dt, duration=config.duration)
        tau0 = pm['tau'][:task.N]
    else:
        m, tau0 = float(guess[0]), np.asarray(guess[1], float)[:task.N]
    U = np.stack([tau0[task.block == b].mean(axis=0) for b in range(task.nb)])
    trust, trust_m = s.trust, s.trust_m
    it = _Iterate(task, U, m, s)
    rows_in = _near(task, it.states, it.taus, s.active)
    log = []
    converged, msg = False, 'max_iter'
    for k in range(int(s.max_iter)):
        step = _lp(task, it.states, it.taus, it.m, trust, trust_m, s, rows_in,
                   'free' if it.viol == 0.0 else 'down')
        if step is None:
            msg = 'LP failed'
            break
        trial = _Iterate(task, it.U + step[0], it.m + step[1], s)
        rows_in = _grow(rows_in, _near(task, trial.states, trial.taus, s.active))
        n_corr = 0
        while trial.viol > 0.0 and it.viol == 0.0 and n_corr < s.corrections:
            corr = _lp(task, trial.states, trial.taus, trial.m, trust, trust_m, s, rows_in, 'fixed')
            if corr is None:
                break
            trial = _Iterate(task, trial.U + corr[0], trial.m, s)
            rows_in = _grow(rows_in, _near(task, trial.states, trial.taus, s.active))
            n_corr += 1
        # feasible iterates: accept a feasible trial with more payload; infeasible ones
        # (restoration): accept a smaller violation
        accepted = (trial.viol == 0.0 and trial.m > it.m) if it.viol == 0.0 else trial.viol < it.viol
        log.append((it.m, it.viol, trust, accepted, step[1]))
        say(f'  SLP {k:3d}: m = {it.m:.6f} kg, violation {it.viol:.2e}, trust {trust:.3g}; '
            f'step dm {step[1]:+.2e} kg, {n_corr} corrections, violation {trial.viol:.2e}'
            f'{"" if accepted else " (rejected)"}')
        if accepted:
            gain = trial.m - it.m
            it = trial
            trust, trust_m = min(2 * trust, 1.0), min(2 * trust_m, 10.0)
            if it.viol == 0.0 and gain < s.tol and step[1] < s.tol:
                converged, msg = True, 'converged'
                break
        else:
            trust, trust_m = 0.5 * trust, 0.5 * trust_m
            if trust_m < s.tol:
                converged, msg = it.viol == 0.0, 'trust region below tol'
                break
    m, taus, states = it.m, it.taus, it.states
    verdict = bound_verdict(config, m, taus)
    return PayloadBound(payload=m, t=task.t, tau=taus, states=states, verdict=verdict,
                        converged=converged and verdict.passed, iterations=log,
                        wall_time=time.perf_counter() - t0, settings=s, message=msg)


def rollout(config, payload, tau, integrator='rk4'):
    """The plant of ``config`` carrying ``payload`` driven open loop by ``tau`` (N, nj), no
    envelope clamp (:class:`flexarm_sim.simulator.Simulator`): (states (N+1, 2n), tips (N, 2))."""
    arm = FlexibleArm(config.plant_params(payload))
    sim = Simulator(arm, config.control_period, substeps=config.substeps, integrator=integrator,
                    apply_envelope=False)
    tau = np.asarray(tau, float)
    q0 = config.trajectory().sample(0.0)[0]
    sim.reset(q0)
    if integrator == 'rk4':
        states = sim.run(tau)[0]
    else:
        states = np.empty((tau.shape[0] + 1, 2 * arm.n_dof))
        states[0] = sim.state
        for k in range(tau.shape[0]):
            sim.step(tau[k])
            states[k + 1] = sim.state
    tips = np.array([arm.tip_position(x[:arm.n_dof]) for x in states[:-1]])
    return states, tips


def bound_verdict(config, payload, tau, integrator='rk4') -> TrialVerdict:
    """The project's verdict (open loop, envelope and accuracy) of the torque history ``tau``
    on the plant carrying ``payload``: re-simulated by the Simulator, judged by evaluate_trial."""
    states, tips = rollout(config, payload, tau, integrator)
    arm = FlexibleArm(config.plant_params(payload))
    n, nj = arm.n_dof, arm.n_joints
    N = tau.shape[0]
    t = np.arange(N) * config.control_period
    q_ref = config.trajectory().sample(t)[0]
    tip_ref = planar_fk(q_ref, [lk.length for lk in arm.params.links])
    return evaluate_trial(t, tips, tip_ref, tau, states[:N, n:n + nj], arm.params.motor_limits(),
                          config.accuracy_bound, mode='open_loop',
                          payload=float(payload))


jit_cache.refresh_on_change(__name__, depends_on=(kernels,))
