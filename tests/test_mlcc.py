"""MLCC library (flexarm_payload.verdict, .openloop, .sweep): trial verdicts, open-loop MLCC, generic search.

Physics checks only assert what is certain (orderings, agreement of the two
methods, the binding constraint being active at the MLCC); the papers'
figures (Yao 1993: 0.5 kg actuator only, 0.341 kg both, R_p = 10 mm) are
printed next to ours, not asserted.
"""

import dataclasses
import math

import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.motor import torque_speed_limits
from flexarm_control.trajectories import yao1993_trajectory
from flexarm_payload.openloop import (
    IterationRule, open_loop_mlcc, open_loop_mlcc_bisection, open_loop_response, open_loop_trial)
from flexarm_payload.sweep import search_max_payload
from flexarm_payload.verdict import evaluate_trial

DT = 5e-3          # RK4 step for the tests (the response agrees with 1 ms to ~1e-9)
R_P = 0.01         # Yao 1993: R_p = 10 mm
M_E = 0.1          # Yao 1993: initial end-effector mass


# --------------------------------------------------------------------------
# evaluate_trial on synthetic signals
# --------------------------------------------------------------------------

def synthetic(k=101, dev=0.0, tau=0.1, qd=0.0, n=2):
    t = np.linspace(0.0, 1.0, k)
    ref = np.stack([np.cos(t), np.sin(t)], axis=1)
    tip = ref + np.stack([np.broadcast_to(dev, t.shape), np.zeros(k)], axis=1)
    return (t, tip, ref, np.broadcast_to(np.asarray(tau, float), (k, n)).copy(),
            np.full((k, n), qd))


def test_trial_pass():
    t, tip, ref, tau, qd = synthetic(dev=0.004, tau=0.3)
    v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01)
    assert v.passed and v.violated == () and v.first_violation_time is None
    assert v.max_deviation == pytest.approx(0.004)
    assert v.max_torque_ratio == pytest.approx(0.3)
    assert v.binding_constraint == 'accuracy'      # 0.4 of R_p used vs 0.3 of the envelope
    assert v.saturation_time == 0.0 and not v.saturated
    assert v.joint_max_torque_ratio == pytest.approx((0.3, 0.3))


def test_trial_accuracy_fail():
    t, tip, ref, tau, qd = synthetic(tau=0.2)
    tip[60:, 1] += 0.02                            # 20 mm off from t = 0.6 s
    v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01)
    assert not v.passed and v.binding_constraint == 'accuracy' and v.violated == ('accuracy',)
    assert v.first_violation_time == pytest.approx(0.6)
    assert v.max_deviation == pytest.approx(0.02)
    assert v.time_of_max_deviation == pytest.approx(0.6)


def test_trial_torque_fail_velocity_dependent_envelope():
    # τ_U = K1 − K2 q̇ = 1 − (1/2)·1 = 0.5 at q̇ = 1 rad/s: τ = 0.6 violates, 0.4 does not
    t, tip, ref, tau, qd = synthetic(tau=0.4, qd=1.0)
    stall, nl = [1.0, 1.0], [2.0, 2.0]
    assert evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(stall, nl), 0.01).passed
    tau[30:40, 1] = 0.6
    v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(stall, nl), 0.01)
    assert not v.passed and v.binding_constraint == 'actuator'
    assert v.first_violation_time == pytest.approx(0.3)
    assert v.max_torque_ratio == pytest.approx(1.2)
    assert v.joint_max_torque_ratio == pytest.approx((0.8, 1.2))
    assert v.joint_time_of_max_ratio[1] == pytest.approx(0.3)
    # negative torque against τ_L = −K1 − K2 q̇ = −1.5
    tau2 = np.full_like(tau, -1.6)
    assert evaluate_trial(t, tip, ref, tau2, qd, torque_speed_limits(stall, nl), 0.01).binding_constraint == 'actuator'
    # the actuator alone: accuracy ignored
    tip[:, 0] += 1.0
    assert evaluate_trial(t, tip, ref, tau * 0.5, qd, torque_speed_limits(stall, nl), 0.01,
                          constraints=('actuator',)).passed


def test_trial_both_violated_names_the_first():
    t, tip, ref, tau, qd = synthetic(tau=0.2)
    tip[70:, 0] += 0.05
    tau[20:, 0] = 2.0
    v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01)
    assert set(v.violated) == {'actuator', 'accuracy'}
    assert v.binding_constraint == 'actuator' and v.first_violation_time == pytest.approx(0.2)
    assert v.first_accuracy_violation == pytest.approx(0.7)


def test_saturation_time_exact_on_step_and_closed_loop_mode():
    t, tip, ref, tau, qd = synthetic(tau=0.5)
    tau[50:, 0] = 1.0                              # at the envelope (q̇ = 0: τ_U = T_s) from 0.5 s
    v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01)
    assert v.passed                                # at, not over, the bound
    assert v.saturation_time == pytest.approx(0.5, abs=1e-12)
    assert v.joint_saturation_time == pytest.approx((0.5, 0.0), abs=1e-12)
    # a closed-loop trial whose command exceeded the envelope: saturation is information only
    tau[50:, 0] = 3.0
    open_v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01, mode='open_loop')
    closed_v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01, mode='closed_loop')
    assert not open_v.passed and open_v.binding_constraint == 'actuator'
    assert closed_v.passed and closed_v.saturated and closed_v.binding_constraint == 'accuracy'
    assert closed_v.saturation_time == pytest.approx(0.5, abs=1e-12)
    tip[80:, 1] += 0.011
    closed_v = evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01, mode='closed_loop')
    assert not closed_v.passed and closed_v.violated == ('accuracy',)
    assert closed_v.first_violation_time == pytest.approx(0.8)


def test_trial_validation():
    t, tip, ref, tau, qd = synthetic()
    for bad in (0.0, -0.01, float('nan')):
        with pytest.raises(ValueError, match='R_p'):
            evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), bad)
    with pytest.raises(ValueError, match='mode'):
        evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01, mode='sideways')
    with pytest.raises(ValueError, match='constraint'):
        evaluate_trial(t, tip, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01, constraints=('speed',))
    with pytest.raises(ValueError, match='shape'):
        evaluate_trial(t, tip[:-1], ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01)
    tip2 = tip.copy()
    tip2[3, 0] = np.nan
    with pytest.raises(ValueError, match='NaN'):
        evaluate_trial(t, tip2, ref, tau, qd, torque_speed_limits(1.0, 3.5), 0.01)


# --------------------------------------------------------------------------
# open-loop response and MLCC on the Yao 1993 arm
# --------------------------------------------------------------------------

@pytest.fixture(scope='module')
def yao():
    return ArmParams.from_yaml('yao1993'), yao1993_trajectory(L=1.05, a=0.1, b=0.01, duration=3.0)


def stiffer(params, factor):
    return dataclasses.replace(params, links=tuple(
        dataclasses.replace(lp, flexural_rigidity=lp.flexural_rigidity * factor)
        for lp in params.links))


def test_open_loop_response_satisfies_the_equations_of_motion(yao):
    params, traj = yao
    arm = FlexibleArm(params.with_payload(0.3))
    r = open_loop_response(arm, traj, dt=DT)
    q_ref, qd_ref, qdd_ref = traj.sample(r.t)
    np.testing.assert_allclose(r.q[:, arm.rigid], q_ref)
    assert np.all(r.q[0, arm.flex] == 0) and np.all(r.qd[0, arm.flex] == 0)
    for i in range(0, r.t.size, 60):               # [τ; 0] = M q̈ + N with q̈ = [q̈_r; q̈_f]
        qdd = arm.forward_dynamics(r.q[i], r.qd[i], r.tau[i])
        np.testing.assert_allclose(qdd, np.r_[qdd_ref[i], r.qdd_f[i]], atol=1e-9)
    fine = open_loop_response(arm, traj, dt=DT / 5)
    assert np.max(np.abs(fine.deviation[::5] - r.deviation)) < 1e-7
    assert np.max(np.abs(fine.tau[::5] - r.tau)) < 1e-7


@pytest.fixture(scope='module')
def yao_results(yao):
    params, traj = yao
    out = {}
    for key, cons in (('actuator', ('actuator',)), ('both', ('actuator', 'accuracy'))):
        out[key, 'iter'] = open_loop_mlcc(params, traj, R_P, m_init=M_E, constraints=cons, dt=DT)
        out[key, 'bis'] = open_loop_mlcc_bisection(params, traj, R_P, m_init=M_E,
                                                   constraints=cons, dt=DT, tol=1e-4)
    print('\nYao 1993 arm, R_p = 10 mm, m_e = 0.1 kg      ours (iteration / bisection)   paper')
    print(f"  actuator only  : {out['actuator', 'iter'].mlcc_kg:.4f} / "
          f"{out['actuator', 'bis'].mlcc_kg:.4f} kg     0.5 kg")
    print(f"  both           : {out['both', 'iter'].mlcc_kg:.4f} / "
          f"{out['both', 'bis'].mlcc_kg:.4f} kg     0.341 kg "
          f"(no-load max deviation {out['both', 'iter'].no_load.max_deviation * 1e3:.2f} mm)")
    return out


def agree(a, b):
    return abs(a - b) <= max(2e-3, 5e-3 * max(a, b))


def test_yao_actuator_only_at_least_both(yao_results):
    assert yao_results['actuator', 'iter'].mlcc_kg >= yao_results['both', 'iter'].mlcc_kg
    assert yao_results['actuator', 'bis'].mlcc_kg >= yao_results['both', 'bis'].mlcc_kg


def test_yao_iteration_and_bisection_agree(yao_results):
    for key in ('actuator', 'both'):
        it, bis = yao_results[key, 'iter'], yao_results[key, 'bis']
        assert it.converged and bis.converged
        assert agree(it.mlcc_kg, bis.mlcc_kg), (key, it.mlcc_kg, bis.mlcc_kg)
        assert it.iterations[0][0] == M_E


def test_yao_actuator_only_binding_is_active(yao, yao_results):
    params, traj = yao
    it, bis = yao_results['actuator', 'iter'], yao_results['actuator', 'bis']
    assert it.binding_constraint == 'actuator' and it.mlcc_kg > 0
    assert it.final.max_torque_ratio == pytest.approx(1.0, abs=5e-3)
    assert bis.final.passed and bis.final.max_torque_ratio == pytest.approx(1.0, abs=2e-3)
    above = open_loop_trial(params, traj, R_P, 1.01 * bis.mlcc_kg, constraints=('actuator',), dt=DT)
    assert not above.passed and above.binding_constraint == 'actuator'


def test_yao_accuracy_binding_is_active(yao):
    # R_p = 20 mm: the no-load arm is inside the bound, so the accuracy bound decides (> 0 kg)
    params, traj = yao
    it = open_loop_mlcc(params, traj, 0.02, m_init=M_E, dt=DT)
    bis = open_loop_mlcc_bisection(params, traj, 0.02, m_init=M_E, dt=DT, tol=1e-4)
    assert it.binding_constraint == 'accuracy' and it.converged and it.mlcc_kg > 0
    assert agree(it.mlcc_kg, bis.mlcc_kg)
    assert it.final.max_deviation == pytest.approx(0.02, rel=5e-3)
    assert bis.final.passed and bis.final.max_deviation == pytest.approx(0.02, rel=2e-3)
    above = open_loop_trial(params, traj, 0.02, 1.01 * bis.mlcc_kg, dt=DT)
    assert not above.passed and above.binding_constraint == 'accuracy'
    print(f'\nYao arm, R_p = 20 mm, both constraints: {it.mlcc_kg:.4f} (iteration) / '
          f'{bis.mlcc_kg:.4f} kg (bisection)')


def test_stiffer_arm_carries_at_least_as_much_under_the_accuracy_bound(yao):
    params, traj = yao
    for r_p in (R_P, 0.02):
        soft = open_loop_mlcc(params, traj, r_p, constraints=('accuracy',), dt=DT)
        stiff = open_loop_mlcc(stiffer(params, 100.0), traj, r_p, constraints=('accuracy',), dt=DT)
        assert stiff.mlcc_kg >= soft.mlcc_kg
        assert stiff.converged


def test_open_loop_validation(yao):
    params, traj = yao
    with pytest.raises(ValueError, match='R_p'):
        open_loop_mlcc(params, traj, 0.0)
    with pytest.raises(ValueError, match='m_init'):
        open_loop_mlcc(params, traj, R_P, m_init=-1.0)
    with pytest.raises(ValueError, match='tol'):
        open_loop_mlcc_bisection(params, traj, R_P, tol=float('nan'))
    with pytest.raises(ValueError, match='constraint'):
        open_loop_mlcc(params, traj, R_P, constraints=())
    with pytest.raises(ValueError, match='stop_rule'):
        IterationRule(stop_rule='printed')
    with pytest.raises(ValueError, match='tol'):
        IterationRule(tol=0.0)
    with pytest.raises(ValueError, match='max_iter'):
        IterationRule(max_iter=0)


def test_paper_stop_rule_stops_no_later_than_the_fixed_point_rule(yao):
    params, traj = yao
    fixed = open_loop_mlcc(params, traj, R_P, m_init=M_E, dt=DT)
    paper = open_loop_mlcc(params, traj, R_P, m_init=M_E, dt=DT, rule=IterationRule(stop_rule='paper'))
    assert len(paper.iterations) <= len(fixed.iterations)
    assert paper.mlcc_kg == pytest.approx(fixed.mlcc_kg, rel=0.05)


# --------------------------------------------------------------------------
# search_max_payload
# --------------------------------------------------------------------------

class Counted:
    """A trial function recording every payload it was asked for."""

    def __init__(self, passes, fail_after=None):
        self.passes = passes
        self.calls = []
        self.fail_after = fail_after

    def __call__(self, m):
        if self.fail_after is not None and len(self.calls) >= self.fail_after:
            raise KeyboardInterrupt('trial node died')
        self.calls.append(float(m))
        return dataclasses.make_dataclass('V', ['passed'])(bool(self.passes(m)))


def test_search_monotone_threshold():
    fn = Counted(lambda m: m <= 0.437)
    res = search_max_payload(fn, 0.0, 1.0, coarse_points=6, tol=0.01)
    assert res.monotonic and res.status == 'found'
    assert 0.437 - 0.01 <= res.mlcc_kg <= 0.437
    lo, hi = res.bracket
    assert lo <= 0.437 < hi and hi - lo <= 0.01
    assert res.pattern == [True, True, True, False, False, False]
    assert len(fn.calls) == len(set(fn.calls)) == res.n_evaluated <= 6 + 5
    assert [m for m, _ in res.trials] == fn.calls


def test_search_non_monotone_is_reported():
    fn = Counted(lambda m: m < 0.3 or 0.5 < m < 0.7)
    res = search_max_payload(fn, 0.0, 1.0, coarse_points=6, tol=0.01)
    assert res.pattern == [True, True, False, True, False, False]
    assert not res.monotonic and res.status == 'found_non_monotonic'
    assert 0.29 <= res.mlcc_kg < 0.3                # below the first fail
    assert len(fn.calls) == len(set(fn.calls))


def test_search_edges():
    res = search_max_payload(Counted(lambda m: True), 0.0, 2.0)
    assert res.status == 'above_range' and res.mlcc_kg == 2.0 and res.bracket[1] == math.inf
    res = search_max_payload(Counted(lambda m: m < 0.5), 1.0, 2.0)
    assert res.status == 'below_range' and res.mlcc_kg is None


def test_search_resume_does_not_repeat_trials():
    passes = lambda m: m <= 0.61           # noqa: E731
    ref = search_max_payload(Counted(passes), 0.0, 1.0, tol=0.005)
    done = {}
    dying = Counted(passes, fail_after=8)  # the 9th trial never finishes
    with pytest.raises(KeyboardInterrupt):
        search_max_payload(dying, 0.0, 1.0, tol=0.005, done=done)
    assert len(done) == 8
    again = Counted(passes)
    res = search_max_payload(again, 0.0, 1.0, tol=0.005, done=done)
    assert not set(again.calls) & set(dying.calls)
    assert len(again.calls) + len(dying.calls) == ref.n_evaluated
    assert res.mlcc_kg == ref.mlcc_kg and sorted(res.reused) == sorted(dying.calls)
    assert len(done) == ref.n_evaluated
    # everything finished: nothing is evaluated
    none = Counted(passes)
    res = search_max_payload(none, 0.0, 1.0, tol=0.005, done=done)
    assert none.calls == [] and res.n_evaluated == 0 and res.mlcc_kg == ref.mlcc_kg


def test_search_vectorised_sweep_is_one_batch():
    batches = []

    def batch(ms):
        batches.append(np.array(ms))
        return [bool(m <= 0.437) for m in ms]

    res = search_max_payload(batch, 0.0, 1.0, coarse_points=6, tol=0.01, vectorized=True)
    scalar = search_max_payload(Counted(lambda m: m <= 0.437), 0.0, 1.0, coarse_points=6, tol=0.01)
    assert batches[0].size == 6 and all(b.size == 1 for b in batches[1:])
    assert res.mlcc_kg == scalar.mlcc_kg and res.pattern == scalar.pattern


def test_search_validation():
    fn = Counted(lambda m: True)
    for kwargs, msg in (({'m_lo': -0.1, 'm_hi': 1.0}, 'm_lo'),
                        ({'m_lo': 1.0, 'm_hi': 1.0}, 'm_hi'),
                        ({'m_lo': 0.0, 'm_hi': 1.0, 'tol': 0.0}, 'tol'),
                        ({'m_lo': float('nan'), 'm_hi': 1.0}, 'm_lo'),
                        ({'m_lo': 0.0, 'm_hi': float('nan')}, 'm_hi'),
                        ({'m_lo': 0.0, 'm_hi': 1.0, 'coarse_points': 1}, 'coarse_points')):
        with pytest.raises(ValueError, match=msg):
            search_max_payload(fn, **kwargs)
    assert fn.calls == []
