"""Open-loop Maximum Load Carrying Capacity (MLCC paper steps 1–11; Yao 1993 eq. 12–24).

Pure library module (numpy; the arm model comes from :mod:`flexarm_sim`); no ROS.
The joint motion is prescribed, the modes respond by MLCC paper eq. 2-II, and the
load-coefficient iteration (or an exact bisection, the cross-check) finds the
largest payload that keeps both bounds.

References
----------
* B. Yao, M. H. Korayem, A. Basu (1993), "Maximum allowable load of flexible
  manipulators for given dynamic trajectory": deflection bound eq. 8–10,
  DC-motor bounds eq. 11, actuator load coefficient eq. 12, 16, total
  coefficient eq. 17, procedure eq. 18–24.
* Korayem et al. (2010), "the MLCC paper": open-loop steps 1–11, eq. 42–46.

Load coefficients (what is implemented, and why it differs from the print)
--------------------------------------------------------------------------
Both papers define a coefficient as "remaining capacity / increase caused by
the trial load".  Taken literally (``C = (R_p − Δ_e)/(max Δ_e − max Δ_n)``)
that is the *extra* load that still fits, in units of the trial load, so the
allowable load is ``m_p + C·m_p``; Yao's one-shot formula ``m_load = c·m_e``
and the MLCC paper's update ``m_p ← C·m_p`` (step 11) only have the right
fixed point if the coefficient is the *total* allowable load in units of the
trial load.  We therefore use, with every quantity linearised in the load
(the load enters the dynamics as a tip inertial force, Yao eq. 13–15)::

    deviation   Δ(m) ≈ Δ_n + (m/m_p)(Δ_e − Δ_n)
    torque      τ(m) ≈ τ_n + (m/m_p)(τ_e − τ_n)

and ``C`` = the largest ``m/m_p`` that keeps every point within its bound:

* accuracy (MLCC eq. 45 / Yao eq. 9; per point k)::

      C_p(k) = 1 + (R_p − Δ_e(k)) / (max_k Δ_e − max_k Δ_n)
      C_p    = min_k C_p(k) = (R_p − max Δ_n) / (max Δ_e − max Δ_n)

  i.e. the paper's coefficient plus one.  The denominator is Yao's
  max-minus-max (the load also shifts the vibration frequency, so point-wise
  differences of the deflection are meaningless, Yao Fig. 2–3).

* actuator (Yao eq. 12, 16 / MLCC eq. 44; per point k and joint i).  With
  the joint motion prescribed, the DC-motor bounds ``τ_L, τ_U`` (eq. 42) depend
  on the prescribed q̇ only, hence not on the load.  With the load-induced
  increment ``Δτ = τ_e − τ_n``::

      Δτ > 0:  C_a(k,i) = (τ_U − τ_n)/Δτ     (= 1 + (τ_U − τ_e)/Δτ)
      Δτ < 0:  C_a(k,i) = (τ_L − τ_n)/Δτ     (= 1 + (τ_L − τ_e)/Δτ)
      Δτ = 0:  C_a(k,i) = +inf  (0 if τ_n is already outside)

  i.e. Yao's "max of τ⁺, τ⁻" (12c) is read as "the bound on the side the
  load pushes the torque towards", and the denominator is the point-wise
  increment (torques have signs: a max-minus-max denominator would mix
  different points and joints).  ``C_a = min_{k,i} C_a(k,i)`` (eq. 44).

* ``C = min(C_a, C_p)`` over the requested constraints (eq. 46), clipped to
  ``[0, max_growth]``.

Step 11 is read as a fixed-point iteration ``m_p ← C·m_p``: since ``C`` is the
total allowable load in units of ``m_p``, the iteration has converged when the
trial load *is* the allowable one, ``|C − 1| ≤ tol`` (``converged=True``,
result ``C·m_p`` as printed).  The printed test ``|C^{i+1} − C^i| ≤ tol`` is
available as ``IterationRule(stop_rule="paper")`` but is not the default: it also fires when
the iteration merely creeps (seen on a stiff arm where the binding point
switches between iterations, stopping 0.6 % short).  When the deviation and
torques are affine in the load the iteration is exact after one step;
otherwise it is a secant iteration through the no-load point, safeguarded
(``IterationRule.accelerate``) by Illinois false position on ``C(m) − 1`` once two
iterates bracket the fixed point.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

from flexarm_sim.model import FlexibleArm
from flexarm_sim.motor import torque_envelope
from flexarm_sim.params import ArmParams
from flexarm_sim.prescribed import prescribed_motion

from .verdict import (CONSTRAINTS, TrialVerdict, check_accuracy_bound, check_constraints,
                      evaluate_trial, finite_float, positive_float)

__all__ = [
    'OpenLoopResponse',
    'open_loop_response',
    'IterationRule',
    'MLCCResult',
    'open_loop_mlcc',
    'open_loop_mlcc_bisection',
    'open_loop_trial',
]



@dataclass
class OpenLoopResponse:
    """Flexible response to a prescribed joint motion on the grid ``t``."""

    t: np.ndarray          # (k,)
    q: np.ndarray          # (k, n_dof)
    qd: np.ndarray         # (k, n_dof)
    qdd_f: np.ndarray      # (k, n_modes)
    tau: np.ndarray        # (k, n_joints)  eq. 2-I
    tip: np.ndarray        # (k, 2) flexible tip (deflections included)
    tip_ref: np.ndarray    # (k, 2) desired tip (rigid FK of the reference)
    payload: float

    @property
    def deviation(self) -> np.ndarray:
        return np.linalg.norm(self.tip - self.tip_ref, axis=1)

    def at(self, idx) -> 'OpenLoopResponse':
        return OpenLoopResponse(self.t[idx], self.q[idx], self.qd[idx], self.qdd_f[idx],
                                self.tau[idx], self.tip[idx], self.tip_ref[idx], self.payload)


def open_loop_response(arm: FlexibleArm, trajectory, dt: float = 1e-3) -> OpenLoopResponse:
    """Open-loop flexible response with the joint motion prescribed (eq. 2-I/2-II):
    :func:`flexarm_sim.prescribed.prescribed_motion` from rest over the trajectory's
    duration, with the desired tip (rigid FK of the reference)."""
    dt = finite_float('dt', dt)
    if dt <= 0:
        raise ValueError(f'dt must be > 0, got {dt!r}')
    m = prescribed_motion(arm, trajectory, dt)
    t = m["t"]
    lengths = [lp.length for lp in arm.params.links]
    tip_ref = np.asarray(trajectory.tip_path(t, lengths), dtype=float).reshape(t.size, 2)
    qdd_f = np.ascontiguousarray(m["qdd"][:, arm.n_joints:])
    return OpenLoopResponse(t, m["q"], m["qd"], qdd_f, m["tau"], m["tip"], tip_ref,
                            float(arm.payload_mass))


def _point_index(t: np.ndarray, n_points: Optional[int]) -> np.ndarray:
    """Grid indices of Yao's m digitised points (uniform over [0, T])."""
    if n_points is None:
        return np.arange(t.size)
    n_points = int(n_points)
    if n_points < 2:
        raise ValueError(f'n_points must be >= 2 (or None for every step), got {n_points}')
    h = (t[-1] - t[0]) / (t.size - 1)
    idx = np.rint((np.linspace(t[0], t[-1], n_points) - t[0]) / h).astype(int)
    return np.unique(np.clip(idx, 0, t.size - 1))



@dataclass
class MLCCResult:
    """Result of an open-loop MLCC computation.

    ``iterations``: (m_p, C_a, C_p, C) per load-coefficient step (for the
    bisection: (m, nan, nan, 1.0 if passed else 0.0) per trial);
    ``final``: verdict of the trial at ``mlcc_kg``.
    """

    mlcc_kg: float
    binding_constraint: Optional[str]
    iterations: List[Tuple[float, float, float, float]]
    converged: bool
    final: Optional[TrialVerdict]
    method: str
    constraints: Tuple[str, ...]
    accuracy_bound: float
    stop_reason: str = ''
    n_simulations: int = 0
    bracket: Optional[Tuple[float, float]] = None
    no_load: Optional[TrialVerdict] = None


class _OpenLoopProblem:
    """Shared set-up: the arm, the trajectory, the digitised points, the no-load case."""

    def __init__(self, arm_params, trajectory, accuracy_bound, constraints, n_points, dt,
                 inertia_per_kg=0.0):
        if isinstance(arm_params, FlexibleArm):
            self.arm = arm_params
        elif isinstance(arm_params, ArmParams):
            self.arm = FlexibleArm(arm_params.with_payload(0.0))
        elif isinstance(arm_params, str):
            self.arm = FlexibleArm(ArmParams.from_yaml(arm_params).with_payload(0.0))
        else:
            raise ValueError('arm_params must be ArmParams, FlexibleArm or a built-in arm name')
        self.traj = trajectory
        self.r_p = check_accuracy_bound(accuracy_bound)
        self.constraints = check_constraints(constraints)
        self.dt = dt
        self.n_points = n_points
        self.inertia_per_kg = float(inertia_per_kg)
        self.limits = self.arm.params.motor_limits()
        self.n_sims = 0
        self._cache: Dict[float, OpenLoopResponse] = {}
        base = self.response(0.0)
        self.idx = _point_index(base.t, n_points)
        self.base = base.at(self.idx)
        qd_r = self.base.qd[:, :self.arm.n_joints]
        self.tau_lo, self.tau_hi = torque_envelope(qd_r, self.limits)

    def response(self, m: float) -> OpenLoopResponse:
        key = float(m)
        if key not in self._cache:
            arm = self.arm.with_payload(key, self.inertia_per_kg * key)
            self._cache[key] = open_loop_response(arm, self.traj, self.dt)
            self.n_sims += 1
        return self._cache[key]

    def points(self, m: float) -> OpenLoopResponse:
        return self.response(m).at(self.idx)

    def verdict(self, resp: OpenLoopResponse) -> TrialVerdict:
        nj = self.arm.n_joints
        return evaluate_trial(resp.t, resp.tip, resp.tip_ref, resp.tau, resp.qd[:, :nj],
                              self.limits, self.r_p, mode='open_loop',
                              constraints=self.constraints, payload=resp.payload)

    def trial(self, m: float) -> TrialVerdict:
        return self.verdict(self.points(m))

    # load coefficients ---------------------------------------------------
    def c_actuator(self, loaded: OpenLoopResponse) -> np.ndarray:
        """C_a(k, i), see the module docstring."""
        tn, te = self.base.tau, loaded.tau
        d = te - tn
        with np.errstate(divide='ignore', invalid='ignore'):
            c = np.where(d > 0, (self.tau_hi - tn) / d,
                         np.where(d < 0, (self.tau_lo - tn) / d, np.inf))
        inside = (tn <= self.tau_hi) & (tn >= self.tau_lo)
        c = np.where((d == 0) & ~inside, 0.0, c)
        return np.maximum(c, 0.0)

    def c_accuracy(self, loaded: OpenLoopResponse) -> np.ndarray:
        """C_p(k), see the module docstring."""
        de, dn = loaded.deviation, self.base.deviation
        den = float(de.max() - dn.max())
        if den > 1e-15:
            c = 1.0 + (self.r_p - de) / den
        elif de.max() <= self.r_p:
            c = np.full_like(de, np.inf)      # the load does not raise the peak deviation
        else:                                 # over the bound and not load-driven: shrink
            c = np.full_like(de, self.r_p / de.max())
        return np.maximum(c, 0.0)


def open_loop_trial(arm_params, trajectory, accuracy_bound, payload,
                    constraints=CONSTRAINTS, n_points: Optional[int] = 64,
                    dt: float = 1e-3) -> TrialVerdict:
    """Verdict of one open-loop trial at ``payload`` (same points as the MLCC routines)."""
    prob = _OpenLoopProblem(arm_params, trajectory, accuracy_bound, constraints, n_points, dt)
    m = finite_float('payload', payload)
    if m < 0:
        raise ValueError(f'payload must be >= 0, got {payload!r}')
    return prob.trial(m)


@dataclass(frozen=True)
class IterationRule:
    """How the load-coefficient iteration of :func:`open_loop_mlcc` steps and stops.

    Step 11: ``m_p ← C·m_p`` (C clipped to ``[0, max_growth]``) until
    ``|C − 1| ≤ tol`` (``stop_rule='fixed_point'``, default) or also when
    ``|C^{i+1} − C^i| ≤ tol`` (``stop_rule='paper'``, the printed test; it
    can stop early when the iteration creeps), at most ``max_iter`` steps.
    ``accelerate``: once two iterates bracket the fixed point (C − 1 changes
    sign) the next trial load is the Illinois false-position root of
    ``C(m) − 1`` instead of ``C·m_p`` (the plain step can creep or cycle when
    the binding point or joint switches between iterations).
    """

    tol: float = 1e-3
    max_iter: int = 30
    max_growth: float = 10.0
    stop_rule: str = 'fixed_point'
    accelerate: bool = True

    def __post_init__(self):
        if self.stop_rule not in ('fixed_point', 'paper'):
            raise ValueError(f"stop_rule must be 'fixed_point' or 'paper', got {self.stop_rule!r}")
        positive_float('tol', self.tol)
        if int(self.max_iter) < 1:
            raise ValueError(f'max_iter must be >= 1, got {self.max_iter!r}')


def open_loop_mlcc(arm_params, trajectory, accuracy_bound, m_init: float = 0.1,
                   constraints: Sequence[str] = CONSTRAINTS, n_points: Optional[int] = 64,
                   dt: float = 1e-3, inertia_init: float = 0.0,
                   rule: IterationRule = IterationRule()) -> MLCCResult:
    """Open-loop MLCC by the load-coefficient iteration (MLCC steps 1–11).

    ``m_init`` is the initial end-effector mass m_e (step 5); the load's
    rotary inertia scales with the mass (Yao eq. 17c), starting at
    ``inertia_init``.  Constraints are checked at ``n_points`` digitised
    points (uniform over [0, T], nearest integration nodes; None = every
    step).  See the module docstring for C_a, C_p, and :class:`IterationRule`
    for step 11.  The result is ``C·m_p``, the linearised fixed point: the
    final trial may exceed a bound by O(tol).
    """
    m = positive_float('m_init', m_init)
    tol, max_growth, stop_rule = float(rule.tol), rule.max_growth, rule.stop_rule
    prob = _OpenLoopProblem(arm_params, trajectory, accuracy_bound, constraints, n_points, dt,
                            finite_float('inertia_init', inertia_init) / m)
    no_load = prob.verdict(prob.base)
    iterations: List[Tuple[float, float, float, float]] = []
    c_prev = None
    converged = False
    reason = 'max_iter'
    binding = None
    lo = hi = None            # bracketing iterates (m, C − 1): C > 1 at lo, C < 1 at hi
    side = 0                  # Illinois: which end was kept last
    for _ in range(int(rule.max_iter)):
        loaded = prob.points(m)
        ca = float(prob.c_actuator(loaded).min()) if 'actuator' in prob.constraints else math.inf
        cp = float(prob.c_accuracy(loaded).min()) if 'accuracy' in prob.constraints else math.inf
        binding = 'actuator' if ca <= cp else 'accuracy'
        c = min(max(min(ca, cp), 0.0), max_growth)
        iterations.append((m, ca, cp, c))
        if c == 0.0:
            m, reason, converged = 0.0, 'no_capacity', True
            break
        if abs(c - 1.0) <= tol:
            m, reason, converged = c * m, 'fixed_point', True
            break
        if (stop_rule == 'paper' and c_prev is not None and abs(c - c_prev) <= tol
                and c < max_growth):
            m, reason = c * m, 'coefficient_stalled'
            break
        c_prev = c
        f = c - 1.0
        if f > 0:
            if lo is None or m > lo[0]:
                lo = [m, f]
            if side == 1 and hi is not None:
                hi[1] *= 0.5
            side = 1
        else:
            if hi is None or m < hi[0]:
                hi = [m, f]
            if side == -1 and lo is not None:
                lo[1] *= 0.5
            side = -1
        if rule.accelerate and lo is not None and hi is not None:
            m = lo[0] - lo[1] * (hi[0] - lo[0]) / (hi[1] - lo[1])
        else:
            m = c * m
    final = prob.trial(m)
    return MLCCResult(mlcc_kg=float(m), binding_constraint=binding, iterations=iterations,
                      converged=converged, final=final, method='load_coefficient',
                      constraints=prob.constraints, accuracy_bound=prob.r_p,
                      stop_reason=reason, n_simulations=prob.n_sims, no_load=no_load)


def open_loop_mlcc_bisection(arm_params, trajectory, accuracy_bound, m_init: float = 0.1,
                             tol: float = 1e-4, max_iter: int = 60,
                             constraints: Sequence[str] = CONSTRAINTS,
                             n_points: Optional[int] = 64, dt: float = 1e-3,
                             m_max: float = 1e4, inertia_init: float = 0.0) -> MLCCResult:
    """Largest payload passing the open-loop trial at every point, by bisection.

    Brackets by doubling from ``m_init`` until a trial fails (up to
    ``m_max``), then bisects to ``tol`` (kg).  Exact up to ``tol`` for the
    same digitised points as :func:`open_loop_mlcc`, assuming the pass/fail
    boundary is a single threshold.  ``mlcc_kg`` is the last passing payload.
    """
    m0 = positive_float('m_init', m_init)
    tol = positive_float('tol', tol)
    prob = _OpenLoopProblem(arm_params, trajectory, accuracy_bound, constraints, n_points, dt,
                            finite_float('inertia_init', inertia_init) / m0)
    no_load = prob.verdict(prob.base)
    iterations: List[Tuple[float, float, float, float]] = []
    verdicts: Dict[float, TrialVerdict] = {0.0: no_load}

    def judge(m):
        v = prob.trial(m)
        verdicts[m] = v
        iterations.append((m, math.nan, math.nan, 1.0 if v.passed else 0.0))
        return v.passed

    if not no_load.passed:
        return MLCCResult(0.0, no_load.binding_constraint, iterations, True, no_load,
                          'bisection', prob.constraints, prob.r_p, 'no_capacity',
                          prob.n_sims, (0.0, 0.0), no_load)
    lo, hi = 0.0, m0
    while judge(hi):
        lo, hi = hi, 2.0 * hi
        if hi > m_max:
            return MLCCResult(lo, verdicts[lo].binding_constraint, iterations, False,
                              verdicts[lo], 'bisection', prob.constraints, prob.r_p,
                              'above_m_max', prob.n_sims, (lo, math.inf), no_load)
    n = 0
    while hi - lo > tol and n < max_iter:
        mid = 0.5 * (lo + hi)
        if judge(mid):
            lo = mid
        else:
            hi = mid
        n += 1
    return MLCCResult(lo, verdicts[hi].binding_constraint, iterations, hi - lo <= tol,
                      verdicts[lo], 'bisection', prob.constraints, prob.r_p,
                      'bracket_below_tol' if hi - lo <= tol else 'max_iter',
                      prob.n_sims, (lo, hi), no_load)
