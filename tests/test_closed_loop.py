"""flexarm_control.closed_loop: the trial runner equals the stepwise Python loop bit for bit.

MLCC Table 1 plant (2 + 2 modes) with payloads 0 / 3 / 6 kg (6 kg drives the
torques into the motor envelope), controllers from settings.build_controller.
Every recorded array is compared with np.array_equal (exact), together with
its dtype and shape, and the controller's state after the run.
"""
import numpy as np
import pytest

from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.simulator import SimulationError
from flexarm_control import closed_loop
from flexarm_control.controllers import ComputedTorqueController, OpenLoopController
from flexarm_control.defaults import DEFAULT_TRAJECTORY
from flexarm_sim.prescribed import prescribed_motion
from stepwise_loop import simulate_closed_loop
from flexarm_control.settings import build_controller
from flexarm_control.trajectories import make_trajectory

DT = 1e-3
T = 1.0


def plant(m):
    return FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_payload(m))


def assert_same(ref: dict, got: dict):
    assert list(got) == list(ref)
    for key in ref:
        a, b = np.asarray(ref[key]), np.asarray(got[key])
        assert a.dtype == b.dtype and a.shape == b.shape, key
        assert np.array_equal(a, b), f"{key}: max |diff| {np.max(np.abs(a.astype(float) - b)):.3g}"


def controller_state(c):
    return [c.observer.x1.copy(), c.observer.x2.copy(), c.observer.fhat.copy(),
            c.smc.phi.copy(), np.array(c.last_tau, float)]


def assert_compiled_equals_python(arm, c) -> dict:
    """run_closed_loop equals simulate_closed_loop bit for bit, records and final controller state."""
    ref = simulate_closed_loop(arm, c, T, DT, substeps=8)
    ref_state = controller_state(c)
    got = closed_loop.run_closed_loop(arm, c, T, DT, substeps=8)
    assert_same(ref, got)
    for a, b in zip(ref_state, controller_state(c)):
        assert np.array_equal(a, b)
    return got


@pytest.mark.parametrize("m, modes_known", [(0.0, False), (3.0, True), (6.0, False)])
def test_equals_simulate_closed_loop(m, modes_known):
    arm = plant(m)
    c = build_controller({"payload_estimate": m}, arm.modes_per_link if modes_known else None)
    got = assert_compiled_equals_python(arm, c)
    if m == 6.0:
        assert got["saturated"].any()          # the envelope clamp is exercised
        assert np.any(got["tau"] != got["tau_raw"])
    else:
        assert not got["saturated"].any()


@pytest.mark.parametrize("settings", [{"observer.enabled": False}, {"switching": "sign"},
                                      {"switching": "sign", "observer.enabled": False, "lambda_prime": 0.05}])
def test_without_observer_and_sign_switching(settings):
    arm = plant(2.0)
    assert_compiled_equals_python(arm, build_controller(dict(settings, payload_estimate=1.5)))


def test_varying_phi_payload_range_and_q0():
    arm = plant(2.0)
    c = build_controller({"payload_estimate": 1.0, "payload_max": 3.0, "varying_phi": True})
    q0 = [0.05, -0.02]
    assert_same(simulate_closed_loop(arm, c, 0.3, DT, q0=q0),
                closed_loop.run_closed_loop(arm, c, 0.3, DT, q0=q0))


def test_batch_equals_single_runs():
    arm = plant(0.0)
    payloads = [0.0, 3.0, 6.0]
    batch = closed_loop.run_closed_loop_batch(arm, payloads, T, DT)
    fixed = closed_loop.run_closed_loop_batch(arm, payloads[:2], T, DT, controller_payload=1.5,
                                           workers=1)
    assert len(batch) == 3 and len(fixed) == 2
    for m, rec in zip(payloads, batch):
        assert_same(closed_loop.run_closed_loop(plant(m), build_controller({"payload_estimate": m}),
                                             T, DT), rec)
    for m, rec in zip(payloads, fixed):
        assert_same(closed_loop.run_closed_loop(plant(m), build_controller({"payload_estimate": 1.5}),
                                             T, DT), rec)


def test_tip_tracking_batch_equals_single_runs_and_the_stepwise_loop():
    """control_mode tip_tracking: threads of the batch = single compiled runs = the per-sample loop."""
    arm, payloads, tt = plant(0.0), [0.0, 6.0], {"control_mode": "tip_tracking"}
    batch = closed_loop.run_closed_loop_batch(arm, payloads, T, DT, settings=tt)
    for m, rec in zip(payloads, batch):
        c = build_controller(dict(tt, payload_estimate=m))
        assert closed_loop.is_compiled(c)
        assert_same(closed_loop.run_closed_loop(plant(m), c, T, DT), rec)
        assert_same(simulate_closed_loop(plant(m), c, T, DT), rec)


def test_open_loop_compiled_and_computed_torque_fallback():
    arm = plant(1.0)
    traj = make_trajectory(DEFAULT_TRAJECTORY)
    ctrl_arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(1))
    ol = OpenLoopController(ctrl_arm, traj, control_period=DT, duration=T)
    assert closed_loop.is_compiled(ol)
    assert_same(simulate_closed_loop(arm, ol, 0.5, DT), closed_loop.run_closed_loop(arm, ol, 0.5, DT))
    ct = ComputedTorqueController(ctrl_arm, traj, control_period=DT, duration=T)
    assert not closed_loop.is_compiled(ct)
    assert_same(simulate_closed_loop(arm, ct, 0.2, DT), closed_loop.run_closed_loop(arm, ct, 0.2, DT))


def test_same_errors_as_python_loop():
    arm = plant(6.0)
    errors = []
    for run in (simulate_closed_loop, closed_loop.run_closed_loop):
        c = build_controller({"control_period": 0.005})
        with pytest.raises(SimulationError) as info:
            run(arm, c, 1.0, 0.005, substeps=1)
        errors.append(str(info.value))
    assert errors[0] == errors[1]
    with pytest.raises(ValueError):
        closed_loop.run_closed_loop(arm, build_controller({}), 0.1, 2e-3)   # period mismatch
    with pytest.raises(ValueError):
        c = build_controller({})
        closed_loop.run_closed_loop_batch(arm, [0.0, 1.0], 0.1, controllers=[c, c])


@pytest.mark.parametrize("m", [1.0, 6.0])
def test_feedforward_equals_simulate_closed_loop(tmp_path, m):
    # a waypoints table with the nominal model's prescribed-motion torques (0.8 s), run for
    # 1 s: the feed-forward law while the table lasts, eq. 27 after it; 6 kg saturates
    from flexarm_control.trajectories import WaypointTrajectory
    traj = make_trajectory({"type": "quintic", "q0": [0.0, 0.0], "qf": [0.25, 0.12], "duration": 0.8})
    ctrl_arm = FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_modes(1).with_payload(m))
    motion = prescribed_motion(ctrl_arm, traj, 0.01)
    path = tmp_path / "planned.csv"
    WaypointTrajectory(motion["t"], motion["q"][:, :2], feedforward=motion["tau"]).to_file(path)
    arm = plant(m)
    c = build_controller({"payload_estimate": m, "trajectory.type": "waypoints",
                          "trajectory.file": str(path), "feedforward": True})
    got = assert_compiled_equals_python(arm, c)
    plain = closed_loop.run_closed_loop(arm, build_controller({"payload_estimate": m, "trajectory.type": "waypoints",
                                                            "trajectory.file": str(path)}), T, DT, substeps=8)
    assert not np.array_equal(plain["tau_raw"][:800], got["tau_raw"][:800])   # the feed-forward acts
    assert got["saturated"].any() == (m == 6.0)


def test_compiled_trials_release_everything_they_allocate():
    """Each trial kernel's sample is compiled without numba's runtime (jit_cache.NO_RUNTIME), so
    nothing it calls may leave an allocation to it: an array returned into it would never be
    released, one per sample (as eq. 23's geometric mean once did). numba's allocation counters
    over a trial of each compiled kind: every allocation is freed. And the samples allocate
    nothing (the plant step's work arrays are on its stack), except eq. 23's geometric mean:
    a trial three times as long allocates as often."""
    from numba.core.runtime import _nrt_python, rtsys
    _nrt_python.memsys_enable_stats()
    arm = plant(1.0)
    tt = {"control_mode": "tip_tracking"}
    for settings, per_sample in (({"payload_estimate": 0.5, "payload_max": 2.0}, True),   # M̂ of a payload range (eq. 23)
                                 ({"payload_estimate": 1.0}, False), (tt, False),
                                 (dict(tt, **{"identification.enabled": True, "identification.points": 3}), False),
                                 ({"control_mode": "open_loop"}, False)):
        c = build_controller(settings)
        assert closed_loop.is_compiled(c)
        closed_loop.run_closed_loop(arm, c, 0.01, DT)   # compiled before counting
        counts = []
        for duration in (0.1, 0.3):
            before = rtsys.get_allocation_stats()
            closed_loop.run_closed_loop(arm, c, duration, DT)
            after = rtsys.get_allocation_stats()
            allocated, freed = after.alloc - before.alloc, after.free - before.free
            assert allocated == freed > 0, settings
            assert after.mi_alloc - before.mi_alloc == after.mi_free - before.mi_free, settings
            counts.append(allocated)
        assert (counts[1] > counts[0]) == per_sample, (settings, counts)
