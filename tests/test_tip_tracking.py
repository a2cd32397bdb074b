"""Tip-tracking control (issue 12): the slow model, the compensated reference, the closed loop.

The quasi-static modes are checked against their equation through the model's public
API and against the closed-form static deflection of a cantilever; the compensated
reference against the plant's own deflected tip; the closed loop for stability on
plants with more modes than the nominal model, and the compiled runner against the
stepwise per-sample loop (the ROS graph's path) bit for bit.
"""
import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm, JointParams, LinkParams, PayloadParams
from flexarm_sim.kinematics import planar_fk
from flexarm_control import closed_loop, quasi_static
from flexarm_control.settings import build_controller
from flexarm_control.tip_tracking import TipTrackingController
from flexarm_control.trajectories import make_trajectory
from stepwise_loop import simulate_closed_loop

DT = 1e-3
QUINTIC = {"type": "quintic", "q0": [0.0, 0.0], "qf": [1.0, 0.5], "duration": 2.0}
TT = {"control_mode": "tip_tracking"}


def three_link_clamped():
    links = [LinkParams(0.6, 3.0, 200.0, 2, "clamped_free"), LinkParams(0.5, 2.5, 150.0, 2, "clamped_free"),
             LinkParams(0.4, 2.0, 100.0, 2, "clamped_free")]
    joints = [JointParams(60.0, 3.5), JointParams(30.0, 3.5, 0.3, 0.01), JointParams(15.0, 3.5, 0.2, 0.005)]
    return FlexibleArm(ArmParams(links, joints, PayloadParams(0.5, 0.0), (0.0, 0.0)))


ARMS = {
    "table1_1mode_4kg": lambda: FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(1).with_payload(4.0)),
    "table2_2modes_2kg": lambda: FlexibleArm(ArmParams.from_yaml("mlcc_table2").with_payload(2.0)),
    "three_link_clamped_free": three_link_clamped,
}


def reference_for(arm):
    if arm.n_joints == 3:
        return make_trajectory({"type": "quintic", "q0": [0.2, 0.4, 0.3], "qf": [1.0, 0.9, -0.2], "duration": 1.5})
    return make_trajectory(QUINTIC)


@pytest.mark.parametrize("name", sorted(ARMS))
def test_quasi_static_modes_satisfy_their_equation(name):
    """M_fr q̈ + h_f(q, f̄, q̇, 0) = 0 along the motion, evaluated with FlexibleArm.mass_bias."""
    arm = ARMS[name]()
    traj = reference_for(arm)
    t = np.arange(0, traj.duration, 0.01)
    q, qd, qdd = traj.sample(t)
    f = quasi_static.quasi_static_modes(arm, q, qd, qdd)
    nj = arm.n_joints
    assert np.abs(f).max() > 1e-5  # the motion does deflect the links
    worst = 0.0
    for k in range(t.size):
        M, h = arm.mass_bias(np.r_[q[k], f[k]], np.r_[qd[k], np.zeros(arm.n_modes)])
        residual = M[nj:, :nj] @ qdd[k] + h[nj:]
        elastic = arm.stiffness_matrix()[nj:, nj:] @ f[k]
        worst = max(worst, np.abs(residual).max() / max(np.abs(elastic).max(), 1e-300))
    assert worst < 1e-9, worst
    assert f.shape == (t.size, arm.n_modes)


def test_static_modes_give_a_cantilevers_deflection_under_gravity():
    """At rest under gravity f̄ is the static deflection: ρ g L⁴ / (8 EI) at a cantilever's tip."""
    rho, ei, length, g = 2.0, 50.0, 1.0, 9.81
    arm = FlexibleArm(ArmParams([LinkParams(length, rho, ei, 6, "clamped_free")], [JointParams(10.0, 3.0)],
                                PayloadParams(0.0, 0.0), (0.0, -g)))
    f = quasi_static.quasi_static_modes(arm, [[0.0]], [[0.0]], [[0.0]])[0]
    tip_deflection = arm.deflection(np.r_[0.0, f], 0, np.array([length]))[0]
    assert tip_deflection == pytest.approx(-rho * g * length**4 / (8 * ei), rel=1e-3)


@pytest.mark.parametrize("name", sorted(ARMS))
def test_compensated_reference_puts_the_deflected_tip_on_the_path(name):
    arm = ARMS[name]()
    traj = reference_for(arm)
    rows = int(round(traj.duration / DT)) + 3
    slow = quasi_static.slow_reference(arm, traj, DT, rows)
    tips = np.array([arm.tip_position(np.r_[slow.q[k], slow.f[k]]) for k in range(rows)])
    lengths = [lp.length for lp in arm.params.links]
    on_path = np.linalg.norm(tips - planar_fk(traj.sample(np.arange(rows) * DT)[0], lengths), axis=1)
    assert on_path.max() <= 1e-9
    assert np.abs(slow.q - traj.sample(np.arange(rows) * DT)[0]).max() > 1e-5  # compensation is not nil
    # the slow torque is eq. 2 (I) on (q_d, f̄)
    nj = arm.n_joints
    for k in (0, rows // 4, rows // 2, rows - 1):
        M, h = arm.mass_bias(np.r_[slow.q[k], slow.f[k]], np.r_[slow.qd[k], slow.fd[k]])
        expected = M[:nj, :nj] @ slow.qdd[k] + M[:nj, nj:] @ slow.fdd[k] + h[:nj]
        np.testing.assert_allclose(slow.tau_ff[k], expected, rtol=1e-12, atol=1e-12)
    assert np.all(slow.qd[-1] == 0.0) and np.all(slow.fdd[-1] == 0.0)  # at rest after the motion


def test_pinned_pinned_compensation_is_the_tip_slope():
    """With pinned–pinned modes the tip is the rigid tip of (q1, q2 + α1): q_d2 = q_ref2 − φ'₁(L₁) f̄₁."""
    arm = ARMS["table1_1mode_4kg"]()
    traj = make_trajectory(QUINTIC)
    slow = quasi_static.slow_reference(arm, traj, DT, 2003)
    q_ref = traj.sample(np.arange(2003) * DT)[0]
    alpha1 = slow.f[:, 0] * arm.links[0].tip_slope[0]
    np.testing.assert_allclose(slow.q[:, 1], q_ref[:, 1] - alpha1, rtol=0, atol=1e-15)
    np.testing.assert_allclose(slow.q[:, 0], q_ref[:, 0], rtol=0, atol=1e-15)


def test_offline_part_is_cached_per_payload():
    a = build_controller(dict(TT, payload_estimate=2.0))
    b = build_controller(dict(TT, payload_estimate=2.0))
    c = build_controller(dict(TT, payload_estimate=3.0))
    assert a.slow is b.slow and a.slow is not c.slow
    assert not np.array_equal(a.slow.tau_ff, c.slow.tau_ff)
    assert not a.slow.tau_ff.flags.writeable


def test_settings_of_the_mode():
    c = build_controller(dict(TT, payload_estimate=6.0))
    first_mode = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(1).with_payload(6.0)).natural_frequencies()[0]
    assert c.omega == pytest.approx(first_mode / 3.0)
    assert build_controller(dict(TT, **{"tip_tracking.omega": 8.0})).omega == 8.0
    with pytest.raises(ValueError, match="tip_tracking models one payload"):
        build_controller(dict(TT, payload_estimate=1.0, payload_max=3.0))
    with pytest.raises(ValueError, match="needs a nominal model with modes"):
        build_controller(dict(TT, modes_per_link=0))
    with pytest.raises(ValueError, match="tip_tracking.zeta"):
        build_controller(dict(TT, **{"tip_tracking.zeta": -1.0}))


@pytest.mark.parametrize("plant_modes", [2, 3])
def test_closed_loop_is_stable_at_no_load_on_plants_with_more_modes(plant_modes):
    """2 s motion + 8 s hold, nominal model 1 mode per link: the tip settles on the goal."""
    plant = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(plant_modes))
    c = build_controller(dict(TT, run_duration=10.0))
    rec = closed_loop.run_closed_loop(plant, c, 10.0, DT)
    t, err = rec["t"], rec["tip_error"]
    assert err.max() < 1e-3
    assert err[t >= 9.0].max() < 1e-6
    assert np.abs(rec["q"][t >= 9.0, 2:]).max() < 1e-6          # the modes have died out
    assert not rec["saturated"].any()


def test_any_arm_three_clamped_free_links_follows_its_path():
    arm = three_link_clamped()
    traj = reference_for(arm)
    c = TipTrackingController(arm, traj, control_period=DT, duration=2.5)
    rec = closed_loop.run_closed_loop(arm, c, 2.5, DT)
    assert rec["tip_error"].max() < 2e-3 and rec["tip_error"][-1] < 1e-4


@pytest.mark.parametrize("m, estimate", [(0.0, 0.0), (5.0, 5.0), (6.5, 4.0)])
def test_compiled_runner_equals_the_stepwise_loop(m, estimate):
    """Bit for bit (the 6.5 kg trial saturates the envelope); the controller's state too."""
    plant = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_payload(m))
    c = build_controller(dict(TT, payload_estimate=estimate))
    ref = simulate_closed_loop(plant, c, 1.5, DT)
    ref_state = [a.copy() for a in c.state]
    got = closed_loop.run_closed_loop(plant, c, 1.5, DT)
    assert closed_loop.is_compiled(c)
    assert list(got) == list(ref)
    for key in ref:
        assert ref[key].dtype == got[key].dtype and np.array_equal(ref[key], got[key]), key
    for a, b in zip(ref_state, c.state):
        assert np.array_equal(a, b)
    assert got["saturated"].any() == (m == 6.5)


def test_demo_task_closed_loop_carries_more_than_the_open_loop(repo_root, tmp_path):
    """flexarm-mlcc's in-process search on the demo task (R_p = 10 mm, payload known, as the search
    sets it): issue 12's target closed/open >= 1.45."""
    from flexarm_payload.cli import config_from_sections, load_params_file
    from flexarm_payload.search import run_search
    sections = load_params_file(repo_root / "flexarm_payload" / "config" / "demo.yaml")
    sections["controller"]["control_mode"] = "tip_tracking"
    doc = run_search(config_from_sections(sections), tmp_path, log=lambda _: None)
    assert doc["closed_loop"]["monotonic"] and doc["closed_loop"]["status"] == "found"
    assert doc["mlcc_closed_loop_kg"] >= 1.45 * doc["mlcc_open_loop_kg"], doc["mlcc_closed_loop_kg"]


def test_modal_trajectory_for_a_payload_grid_is_the_controllers_own():
    """m ↦ f̄(t; m) is what the controller built for m uses; link 1's deflection grows with the
    payload (link 2's pinned–pinned mode has its node at the payload and hardly changes)."""
    c = build_controller(dict(TT, payload_estimate=3.0))
    arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(1))
    rows = c.slow.f.shape[0]
    f_of_m = quasi_static.modal_trajectory(arm, c.trajectory, DT, rows)
    assert np.array_equal(f_of_m(3.0), c.slow.f)
    peaks = [np.abs(f_of_m(m)).max(axis=0) for m in (0.0, 2.0, 4.0, 6.0)]
    assert np.all(np.diff(np.array(peaks)[:, 0]) > 0)
