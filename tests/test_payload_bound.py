"""The payload upper bound of the planner (flexarm_payload.planner.payload_bound) on a short task."""

import numpy as np
import pytest

from flexarm_payload.cli import config_from_sections, load_params_file
from flexarm_payload.planner import payload_bound as pb
from flexarm_payload.search import run_search
from flexarm_sim import FlexibleArm
from flexarm_sim.motor import envelope_ratio
from flexarm_sim.simulator import Simulator

DEMO = 'flexarm_payload/config/demo.yaml'


def short_config(**search):
    """The demo arm and controller on a short quintic: 0.3 s motion of (0.0225, 0.01125) rad
    (the demo's peak acceleration over a ninth of its amplitude) and a 0.1 s hold."""
    sec = load_params_file(DEMO)
    sec['controller'].update({'run_duration': 0.4, 'trajectory.duration': 0.3,
                              'trajectory.qf': [0.0225, 0.01125]})
    sec['search'].update(search)
    return config_from_sections(sec)


@pytest.fixture(scope='module')
def bound():
    return pb.payload_bound(short_config(), pb.BoundSettings(hold=20))


def test_sensitivities_match_finite_differences_of_the_rollout():
    cfg = short_config()
    s = pb.BoundSettings(hold=20)
    task = pb._Task(cfg, s)
    rng = np.random.default_rng(3)
    U = rng.normal(scale=2.0, size=(task.nb, task.nj))
    m = 2.0
    states, taus = task.rollout(U, m)
    g, tip_grad, qd_grad, tau_grad = pb._sensitivities(task, states, taus, m, s.eps)
    d = rng.normal(size=tip_grad.shape[1])
    h = 1e-4
    st2, ta2 = task.rollout(U + h * d[:-1].reshape(U.shape), m + h * d[-1])
    P = np.empty((task.N, 2))
    pb._tips(np.ascontiguousarray(st2[:task.N]), task.arm.kernel_model, P)
    g2 = np.linalg.norm(P - task.tip_ref, axis=1)
    far = g > 1e-2 * g.max()                     # the distance is not differentiable at 0
    assert np.max(np.abs(g2 - g - h * tip_grad @ d)[far]) < 1e-2 * np.max(np.abs(g2 - g)[far])
    dqd = st2[:task.N, task.n:task.n + task.nj] - states[:task.N, task.n:task.n + task.nj]
    assert np.max(np.abs(dqd - h * np.einsum('kjv,v->kj', qd_grad, d))) < 1e-2 * np.max(np.abs(dqd))
    dtau = ta2 - taus
    assert np.max(np.abs(dtau - h * np.einsum('kjv,v->kj', tau_grad, d))) < 1e-2 * np.max(np.abs(dtau))


def test_bound_history_is_envelope_feasible_and_passes_the_verdict(bound):
    cfg = short_config()
    assert bound.converged, bound.message
    assert bound.verdict.passed and bound.verdict.mode == 'open_loop'
    assert bound.payload > 0.5
    # independently of the bound's own rollout: a fresh Simulator step by step, no clamp
    arm = FlexibleArm(cfg.plant_params(bound.payload))
    sim = Simulator(arm, cfg.control_period, substeps=cfg.substeps, apply_envelope=False)
    sim.reset(cfg.trajectory().sample(0.0)[0])
    nj = arm.n_joints
    ratios, devs = [], []
    for k, tau in enumerate(bound.tau):
        t = k * cfg.control_period
        ratios.append(envelope_ratio(tau, sim.qd[:nj], arm.params.motor_limits()))
        devs.append(np.linalg.norm(arm.tip_position(sim.q) - arm.rigid_tip_position(cfg.trajectory().sample(t)[0])))
        sim.step(tau)
    assert np.max(ratios) <= 1.0
    assert np.max(devs) <= cfg.accuracy_bound
    # the optimum is at a bound: the envelope or the accuracy is (nearly) used up
    assert max(np.max(ratios), np.max(devs) / cfg.accuracy_bound) > 0.999
    # and the same history with 10 % more payload fails the verdict
    assert not pb.bound_verdict(cfg, 1.1 * bound.payload, bound.tau).passed


def test_bound_is_not_below_the_open_and_closed_loop_mlcc(bound, tmp_path):
    cfg = short_config(payload_max=20.0, tolerance=0.05)
    summary = run_search(cfg, tmp_path, log=lambda _m: None)
    smc = summary['mlcc_closed_loop_kg']
    assert smc is not None and smc > 0
    assert bound.payload >= smc
    assert bound.payload >= summary['mlcc_open_loop_kg']
