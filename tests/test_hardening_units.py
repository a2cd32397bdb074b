"""Hardening of the plant and controller as plain libraries (issue 10): refusal logging,
measurement rules, reference memory, memory per trial."""

import gc
import time
import tracemalloc

import numpy as np
import pytest

from flexarm_control.controllers import MAX_TABLE_SAMPLES, SampledReference
from flexarm_control.measurements import RATE_LIMIT, Plausibility, further_modes, select
from flexarm_control.settings import build_controller
from flexarm_control.trajectories import make_trajectory
from flexarm_sim.refusals import RefusalLog, Refused

JOINTS = ["joint1", "joint2"]
MODES = ["link1_mode1", "link2_mode1"]


def test_refusals_are_logged_once_a_second_per_kind_with_the_count_held_back():
    lines, now = [], [0.0]
    log = RefusalLog(lines.append, period=1.0, clock=lambda: now[0])
    for _ in range(5):  # a burst of two kinds: each kind shows once
        log.report("bad commands", "bad command")
        log.report("commands lost", "3 lost", count=3)
    assert lines == ["bad command", "3 lost"]
    now[0] = 1.5
    log.report("bad commands", "bad command")
    log.report("commands lost", "2 lost", count=2)
    assert lines[2:] == ["bad command (and 4 more bad commands since the last such line)",
                         "2 lost (and 12 more commands lost since the last such line)"]


@pytest.mark.parametrize("names, said", [
    (["joint1", "joint2", "elbow"], "unknown ['elbow']"),
    (["joint1", "joint1", "joint2"], "repeated ['joint1']"),
    (["joint1"], "missing ['joint2']"),
])
def test_a_joint_sample_must_name_exactly_the_arms_joints(names, said):
    with pytest.raises(Refused, match=said.replace("[", r"\[").replace("]", r"\]")):
        select(names, [0.0] * len(names), [0.0] * len(names), JOINTS, True)


def test_names_in_any_order_and_a_plants_further_modes_are_accepted():
    q, qd = select(["joint2", "joint1"], [2.0, 1.0], [20.0, 10.0], JOINTS, True)
    assert q.tolist() == [1.0, 2.0] and qd.tolist() == [10.0, 20.0]
    names = ["link1_mode1", "link1_mode2", "link2_mode1", "link2_mode2"]
    q_f, _ = select(names, [1.0, 2.0, 3.0, 4.0], [], MODES, False, further_modes(2))
    assert q_f.tolist() == [1.0, 3.0]
    with pytest.raises(Refused, match="unknown"):
        select(names + ["link3_mode1"], [0.0] * 5, [], MODES, False, further_modes(2))


def test_implausible_samples_are_refused_by_the_documented_bounds():
    controller = build_controller({})
    check = Plausibility(controller.arm).check
    speeds = controller.arm.params.motor_limits().no_load_speed
    check(np.zeros(2), RATE_LIMIT * speeds, np.zeros(2))  # at the bound: plausible
    for qd_r, q_f in ((np.array([1e160, 0.0]), np.zeros(2)), (np.zeros(2), np.array([0.0, 1e3])),
                      (np.array([np.nan, 0.0]), np.zeros(2))):
        with pytest.raises(Refused):
            check(np.zeros(2), qd_r, q_f)


def test_the_reference_of_a_long_run_duration_is_not_sampled_up_front():
    traj = make_trajectory({"type": "quintic", "q0": [0.0, 0.0], "qf": [1.0, -0.5], "duration": 2.0})
    tracemalloc.start()
    long = SampledReference(traj, 1e-3, duration=1e6)  # 1e9 samples: 72 GB if sampled up front
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    assert peak < 10_000_000
    short = SampledReference(traj, 1e-3, duration=5.0)  # sampled up front before the fix, too
    for t in (0.0, 1.0, 2.0, 2.001, 2.5, 5.0):
        (a, i), (b, j) = long.row(t), short.row(t)
        assert all(np.array_equal(x[i], y[j]) for x, y in zip(a, b))
    end = long.row(999_999.0)
    assert end[0].q[end[1]].tolist() == traj.q_end.tolist() and not end[0].ff_on[end[1]]
    # the controller node's path: run_duration up to 1e12 s is allowed
    controller = build_controller({"run_duration": 1e12})
    assert controller.reference.grid.q.shape[0] == int(round(controller.trajectory.duration / 1e-3)) + 2


def test_open_loop_refuses_a_table_too_long_to_compute_up_front():
    with pytest.raises(ValueError, match="up front"):
        build_controller({"control_mode": "open_loop", "run_duration": (MAX_TABLE_SAMPLES + 1) * 1e-3})


@pytest.fixture
def controller_node():
    """The controller node in this process, fed samples by direct calls (a fake plant, no DDS peers)."""
    import rclpy

    from flexarm_control.controller_node import ControllerNode

    started = not rclpy.ok()  # an earlier test of this process (xdist worker) may have initialised it
    if started:
        rclpy.init()
    node = ControllerNode()
    yield node
    node.destroy_node()
    if started:
        rclpy.try_shutdown()


def run_node_trial(node, n: int) -> None:
    """controller/reset, then samples 0 .. n-1 ms as the plant publishes them (CDR bytes)."""
    from std_srvs.srv import Trigger

    from flexarm_sim.cdr import JointStateCodec

    strain = JointStateCodec(["link1_mode1", "link1_mode2", "link2_mode1", "link2_mode2"], 4)
    joints = JointStateCodec(JOINTS, 2, 2, 2)
    assert node._on_reset(Trigger.Request(), Trigger.Response()).success
    for k in range(n):
        # the sample's strain as if taken already (_take_strain then does not wait for it)
        node.latest_strain, node.latest_strain_ns = strain.encode(k * 1_000_000, [0.0] * 4), k * 1_000_000
        node._on_joints(joints.encode(k * 1_000_000, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]), time.time_ns())
    assert node.gate.last_ns == (n - 1) * 1_000_000  # every sample was answered


def resident_kb() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4  # resident pages of 4 kB


def test_trials_of_the_controller_node_keep_no_memory(controller_node):
    """Defect 10: every reset rebuilt the whole controller (arm file, model, trajectory, reference
    grid) and the process grew with the trials; a reset now reuses the controller of the settings."""
    for _ in range(20):  # warm-up: compiled code, caches
        run_node_trial(controller_node, 20)
    gc.collect()
    before = resident_kb()
    for _ in range(300):
        run_node_trial(controller_node, 20)
    gc.collect()
    assert resident_kb() - before < 32  # kB over 300 trials (pages, not a timing)
