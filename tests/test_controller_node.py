"""Plant and controller as separate processes, closed loop over real DDS."""

import time

import numpy as np
import pytest
import rclpy
from sensor_msgs.msg import JointState

from flexarm_control.settings import build_controller
from stepwise_loop import simulate_closed_loop
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.graph import (CONTROLLER_DIAGNOSTICS, EFFORT_COMMANDS, JOINT_STATES, OBSERVER_ESTIMATE, RELIABLE,
                               STRAIN_GAUGES, TIP_POSITION, stamp_ns)
from rosgraph import NodeProcess, Probe, run_lockstep_trial

pytestmark = pytest.mark.ros
DURATION = 1.0  # s of the default trajectory (keeps the test short)


@pytest.fixture(scope="module")
def probe():
    p = Probe("controller_probe")
    for topic in (JOINT_STATES, STRAIN_GAUGES, OBSERVER_ESTIMATE, TIP_POSITION, EFFORT_COMMANDS,
                  CONTROLLER_DIAGNOSTICS):
        p.subscribe(topic)
    p.fake_joints = p.node.create_publisher(JOINT_STATES.msg_type, JOINT_STATES.name, RELIABLE)
    p.fake_strain = p.node.create_publisher(STRAIN_GAUGES.msg_type, STRAIN_GAUGES.name, RELIABLE)
    yield p
    p.close()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def graph(ros_env_factory, tmp_path_factory, probe):
    logs = tmp_path_factory.mktemp("graph")
    env = ros_env_factory()
    with NodeProcess("flexarm-plant", "--ros-args", "-p", "arm:=mlcc_table1", env=env, log_dir=logs) as plant, \
            NodeProcess("flexarm-controller", "--ros-args", "-p", f"run_duration:={DURATION}",
                        env=env, log_dir=logs) as controller:
        # plant and controller run a first trial by themselves: let it end and drain
        wait_for_sample(probe, int(round(DURATION * 1e9)))
        time.sleep(0.2)
        yield plant, controller


def wait_for_sample(probe, stamp):
    probe.wait_until(lambda: any(stamp_ns(m.header.stamp) == stamp for m in probe.messages[JOINT_STATES.name]),
                     timeout=60, what=f"the sample at {stamp} ns")


def run_trial(probe):
    """A lockstep trial; returns once the probe has its last sample, all its commands and its
    last tip position (the last joint states can reach the probe before the others)."""
    samples = run_lockstep_trial(probe, DURATION)
    n = int(round(DURATION / 1e-3))
    probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) >= n and any(
        stamp_ns(m.header.stamp) == n * 1_000_000 for m in probe.messages[TIP_POSITION.name]),
        what="the trial's commands and last tip position")
    return samples


def test_closed_loop_over_dds_equals_the_in_process_loop(graph, probe):
    samples = run_trial(probe)
    n = int(round(DURATION / 1e-3))
    assert sorted(samples) == [k * 1_000_000 for k in range(n + 1)]  # one command per sample
    assert len(probe.messages[EFFORT_COMMANDS.name]) == n
    plant = FlexibleArm(ArmParams.from_yaml("mlcc_table1"))
    rec = simulate_closed_loop(plant, build_controller({"run_duration": DURATION}), DURATION, 1e-3)
    dds_q = np.array([samples[k * 1_000_000].position for k in range(n + 1)])
    assert np.max(np.abs(dds_q - rec["q"][:, :2])) == 0.0  # same trajectory, to the last bit
    tips = {stamp_ns(m.header.stamp): (m.point.x, m.point.y) for m in probe.messages[TIP_POSITION.name]}
    tip = np.array([tips[k * 1_000_000] for k in range(n + 1)])
    tip_error = np.hypot(*(tip - rec["tip_ref"]).T)
    print(f"max tip error over DDS: {tip_error.max() * 1e3:.3f} mm")
    assert tip_error.max() < 5e-3
    est = probe.messages[OBSERVER_ESTIMATE.name][-1]
    assert est.name == ["link1_mode1", "link2_mode1"] and len(est.velocity) == 2
    diag = probe.messages[CONTROLLER_DIAGNOSTICS.name][-1]
    assert diag.layout.data_offset == 1 and len(diag.data) == 1 + 6 * 2


def test_reset_gives_the_same_trial_twice(graph, probe):
    first = run_trial(probe)
    second = run_trial(probe)
    assert all(first[k].position.tolist() == second[k].position.tolist() for k in first)


def test_corrupted_samples_get_no_command_and_the_node_survives(graph, probe):
    plant, controller = graph
    run_trial(probe)  # the trial is over: the controller is idle at t = DURATION
    before = len(probe.messages[EFFORT_COMMANDS.name])
    strain_names = ["link1_mode1", "link1_mode2", "link2_mode1", "link2_mode2"]
    for k, (name, value) in enumerate(((["joint1", "joint2"], float("nan")), (["joint1", "elbow"], 0.0))):
        # fresh stamps inside the trial window: after the last answered sample (999 ms), before 1 s
        stamp = 999_500_000 + k * 100_000
        strain = JointState(name=strain_names, position=[0.0] * 4)
        joints = JointState(name=name, position=[value, 0.0], velocity=[0.0, 0.0])
        strain.header.stamp.nanosec = joints.header.stamp.nanosec = stamp
        probe.fake_strain.publish(strain)
        probe.fake_joints.publish(joints)
        time.sleep(1.1)  # the refusal log is throttled to one line per second
    controller.wait_for_log("NaN or inf in the measurement")
    controller.wait_for_log("missing ['joint2']")
    assert len(probe.messages[EFFORT_COMMANDS.name]) == before
    assert controller.alive() and plant.alive()
