"""RK4 substeps from the fastest eigenvalue of the linearised arm (simulator.auto_substeps)."""

import dataclasses
import glob
from pathlib import Path

import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm, JointParams
from flexarm_sim.params import ParameterError
from flexarm_sim import simulator
from flexarm_sim.plant_settings import validate_plant_settings
from flexarm_sim.simulator import (AUTO_SUBSTEPS, MIN_AUTO_SUBSTEPS, SimulationError, Simulator, auto_substeps,
                                   linearised_spectral_radius)
from test_fe_verification import quanser

CONFIG = Path(__file__).resolve().parent.parent / "flexarm_sim" / "config"


PAPER_ARMS = sorted(p for p in glob.glob(str(CONFIG / "*.yaml")) if not Path(p).stem.startswith("quanser"))


@pytest.mark.parametrize("path", PAPER_ARMS)
def test_the_papers_arms_keep_four_substeps(path):
    arm = FlexibleArm(ArmParams.from_yaml(path))
    assert auto_substeps(arm, 1e-3) == MIN_AUTO_SUBSTEPS == 4
    assert Simulator(arm, 1e-3).substeps == 4  # the default is auto


def _stiffer(arm, factor):
    links = tuple(dataclasses.replace(link, flexural_rigidity=link.flexural_rigidity * factor)
                  for link in arm.params.links)
    return FlexibleArm(dataclasses.replace(arm.params, links=links))


def _table1(ei_factor=1.0):
    return _stiffer(FlexibleArm(ArmParams.from_yaml("mlcc_table1")), ei_factor)


def test_stiff_arms_get_more_substeps_independent_of_payload():
    counts = [auto_substeps(_table1(f), 1e-3) for f in (1.0, 100.0, 1e4)]
    assert counts[0] == 4 < counts[1] < counts[2]
    assert counts[2] / counts[1] == pytest.approx(10.0, rel=0.2)   # frequencies ∝ √EI
    stiff = _table1(1e4)
    assert auto_substeps(stiff.with_payload(5.0, 0.2), 1e-3) == counts[2]
    assert abs(auto_substeps(stiff, 5e-4) - counts[2] / 2) <= 1


def test_the_spectral_radius_is_computed_once_for_an_arm_and_its_payload_twins(monkeypatch):
    calls = []

    def counted(arm):
        calls.append(arm)
        return linearised_spectral_radius(arm)

    monkeypatch.setattr(simulator, "linearised_spectral_radius", counted)
    arm = _table1(100.0)
    n = auto_substeps(arm, 1e-3)
    twin = arm.with_payload(3.0, 0.1)
    assert auto_substeps(twin, 2e-3) == auto_substeps(arm, 2e-3) and Simulator(twin, 1e-3).substeps == n
    assert calls == [arm]
    assert auto_substeps(_table1(100.0), 1e-3) == n and len(calls) == 2  # another arm: its own


def test_a_stiff_damping_eigenvalue_counts_too():
    """Joint friction plus back-EMF slope (here 1 N m s/rad) on a joint without hub inertia: a
    fast real eigenvalue, inside RK4's real-axis limit only with more substeps."""
    arm = quanser("clamped_loaded", 2)  # joints: stall 1 N m, no-load 1 rad/s, joint 1 without hub
    radius = linearised_spectral_radius(arm)
    assert radius > 1e4
    assert auto_substeps(arm, 2e-3) == int(np.ceil(2e-3 * radius / (2.785 / 2)))


def _free_vibration(arm, substeps, seconds=0.5, dt=1e-3):
    """Undamped free motion from joint rates (1, −2) rad/s and a small random modal displacement."""
    sim = Simulator(arm, dt, substeps=substeps, apply_envelope=False)
    q0 = np.zeros(arm.n_dof)
    q0[arm.n_joints:] = np.random.default_rng(4).normal(0.0, 1e-6, arm.n_modes)
    qd0 = np.zeros(arm.n_dof)
    qd0[:2] = 1.0, -2.0
    sim.reset(q0, qd0)
    e0 = arm.energy(sim.q, sim.qd)
    states, _ = sim.run(np.zeros((int(seconds / dt), arm.n_joints)))
    n = arm.n_dof
    return np.array([arm.energy(s[:n], s[n:]) for s in states[::10]]) / e0 - 1.0, states


def test_the_rule_is_stable_and_its_margin_matters():
    """At the rule's substeps a free vibration of every mode stays bounded and loses energy only
    by RK4's damping of the fastest mode (it never gains); with fewer than half of them
    (h·max|λ| beyond RK4's stability limit) the same run grows without bound."""
    arm = _table1(1e4)
    n = auto_substeps(arm, 1e-3)
    assert 1e-3 / n * linearised_spectral_radius(arm) <= 2.785 / 2
    drift, states = _free_vibration(arm, n)
    assert np.all(np.isfinite(states))
    assert drift.max() < 1e-9 and drift.min() > -5e-3
    finer, _ = _free_vibration(arm, 4 * n)
    assert np.max(np.abs(finer)) < np.max(np.abs(drift))
    try:
        drift_few, _ = _free_vibration(arm, int(n / 2.2))
        grew = not np.all(drift_few < 1e3)
    except SimulationError:
        grew = True
    assert grew


def test_negative_substeps_are_refused():
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1"))
    with pytest.raises(ValueError, match="substeps must be an integer >= 0"):
        Simulator(arm, 1e-3, substeps=-1)
    with pytest.raises(ParameterError, match="substeps"):
        validate_plant_settings({"substeps": -1}, arm.params)
    assert validate_plant_settings({}, arm.params)["substeps"] == AUTO_SUBSTEPS
    assert Simulator(arm, 1e-3, substeps=7).substeps == 7


def test_search_config_accepts_auto_and_refuses_negative():
    from flexarm_payload.search import SearchConfig
    assert SearchConfig().substeps == AUTO_SUBSTEPS
    with pytest.raises(Exception, match="substeps must be an integer >= 0"):
        SearchConfig(substeps=-2)


def test_rigid_arm_needs_only_the_floor():
    params = ArmParams.from_yaml("robotica2009_rigid")
    arm = FlexibleArm(params)
    assert linearised_spectral_radius(arm) > 0.0
    joints = tuple(JointParams(j.stall_torque, j.no_load_speed) for j in params.joints)
    assert auto_substeps(FlexibleArm(dataclasses.replace(params, joints=joints)), 1e-3) == 4


def _with_coulomb(params, tau_c, v_c):
    joints = tuple(dataclasses.replace(j, coulomb_friction=tau_c, coulomb_velocity=v_c) for j in params.joints)
    return FlexibleArm(dataclasses.replace(params, joints=joints))


def test_a_stiff_coulomb_regularisation_counts_and_is_resolved():
    """τ_c tanh(q̇/v_c) has slope τ_c/v_c at rest: a small v_c is a fast real eigenvalue. The rule
    counts it, and at the substeps it picks a hub resting against friction under a constant torque
    below τ_c creeps as the regularised law says (τ = τ_c tanh(v/v_c) + b v, solved for v) and as
    a run with four times the substeps; with the count the slope is left out of, it does not."""
    from scipy.optimize import brentq
    params = ArmParams.from_yaml("mlcc_table1")
    tau_c, v_c, tau = 2.0, 1e-3, 1.0
    arm = _with_coulomb(params, tau_c, v_c)
    n = auto_substeps(arm, 1e-3)
    without = auto_substeps(_with_coulomb(params, 0.0, v_c), 1e-3)
    assert n > without
    b = params.joints[0].viscous_friction
    v_creep = brentq(lambda v: tau_c * np.tanh(v / v_c) + b * v - tau, 0.0, v_c * 10)

    def creep(substeps):
        sim = Simulator(arm, 1e-3, substeps=substeps, apply_envelope=False)
        sim.reset(np.zeros(arm.n_dof))
        states, _ = sim.run(np.tile([tau, 0.0], (1000, 1)))   # joint 2 has no torque: it rests
        return states[-200:, arm.n_dof]                        # joint 1's rate over the last 0.2 s

    rates = creep(n)
    assert np.all(np.abs(rates / v_creep - 1.0) < 0.02), (rates.min(), rates.max(), v_creep)
    np.testing.assert_allclose(rates, creep(4 * n), rtol=1e-3)
    coarse = creep(without)
    assert not np.all(np.abs(coarse / v_creep - 1.0) < 0.02)
