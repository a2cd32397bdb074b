"""Hardening of the plant and controller nodes over real DDS (issue 10, defects 1, 4, 5, 7, 9;
steady-clock timers and use_sim_time; choices)."""

import signal
import time

import numpy as np
import pytest
import rclpy
from rcl_interfaces.srv import DescribeParameters
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from flexarm_sim.graph import (CLOCK, CONTROLLER_RESET, EFFORT_COMMANDS, FASTDDS_PROFILE, FASTDDS_PROFILE_VARIABLES,
                               JOINT_STATES, PLANT_SAMPLE_TOPICS, RELIABLE, STRAIN_GAUGES, service_name, stamp,
                               stamp_ns)
from rosgraph import NodeProcess, Probe, run_lockstep_trial, run_to_exit

pytestmark = pytest.mark.ros
JOINTS = ["joint1", "joint2"]
MODES = ["link1_mode1", "link1_mode2", "link2_mode1", "link2_mode2"]  # the plant's (mlcc_table1)


@pytest.fixture(scope="module")
def probe():
    p = Probe("hardening_probe")
    for topic in PLANT_SAMPLE_TOPICS + (EFFORT_COMMANDS,):
        p.subscribe(topic)
    p.commands = p.node.create_publisher(EFFORT_COMMANDS.msg_type, EFFORT_COMMANDS.name, RELIABLE)
    p.fake_joints = p.node.create_publisher(JOINT_STATES.msg_type, JOINT_STATES.name, RELIABLE)
    p.fake_strain = p.node.create_publisher(STRAIN_GAUGES.msg_type, STRAIN_GAUGES.name, RELIABLE)
    yield p
    p.close()
    rclpy.try_shutdown()


def wait_for_stamp(probe, topic, stamp_at_least_ns, timeout=60):
    probe.wait_until(lambda: probe.messages[topic.name] and
                     stamp_ns(probe.messages[topic.name][-1].header.stamp) >= stamp_at_least_ns,
                     timeout=timeout, what=f"{topic.name} at {stamp_at_least_ns} ns")


# ------------------------------------------------------------------ defect 1: signals
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize("mode", ["lockstep", "realtime"])
def test_a_signal_stops_a_busy_plant_and_controller_cleanly(ros_env, tmp_path, probe, mode, sig):
    plant_args = ["-p", f"mode:={mode}"] + (["-p", "control_period:=0.002"] if mode == "realtime" else [])
    controller_args = ["-p", "run_duration:=1000.0"]
    if mode == "realtime":
        controller_args += ["-p", "time_reference:=first_sample", "-p", "control_period:=0.002"]
    probe.clear()
    with NodeProcess("flexarm-plant", "--ros-args", *plant_args, env=ros_env, log_dir=tmp_path) as plant, \
            NodeProcess("flexarm-controller", "--ros-args", *controller_args, env=ros_env,
                        log_dir=tmp_path) as controller:
        if mode == "lockstep":  # the pair runs a trial by itself: wait until it is under way
            wait_for_stamp(probe, JOINT_STATES, 200_000_000)
        else:
            probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) > 100, timeout=60, what="commands")
        for node in (plant, controller):  # both at once: each is busy when its signal lands
            node.proc.send_signal(sig)
        for node in (plant, controller):
            assert node.proc.wait(timeout=30) == 0, node.log()
            assert "Traceback" not in node.log() and "RCLError" not in node.log(), node.log()


# ------------------------------------------------------------------ steady clock, use_sim_time
def test_a_plant_with_use_sim_time_still_republishes_an_unanswered_sample(ros_env, tmp_path, probe):
    """The heartbeat runs on the steady clock: with use_sim_time the plant's clock stays at its
    own /clock (0: no command comes), which used to stop the heartbeat timer for good."""
    probe.clear()
    args = ["-p", "use_sim_time:=true", "-p", "heartbeat_period:=0.05"]
    with NodeProcess("flexarm-plant", "--ros-args", *args, env=ros_env, log_dir=tmp_path):
        probe.wait_until(lambda: len(probe.messages[JOINT_STATES.name]) >= 5, timeout=30, what="heartbeat republishes")
    assert {stamp_ns(m.header.stamp) for m in probe.messages[JOINT_STATES.name]} == {0}


def test_the_plant_publishes_the_clock_of_a_sample_first(ros_env, tmp_path, probe):
    """Every sample's /clock is written before its other topics (their DDS source timestamps)."""
    probe.clear()
    sent = {topic.name: {} for topic in PLANT_SAMPLE_TOPICS}

    def keep(name, t_of):
        return lambda msg, info: sent[name].setdefault(t_of(msg), info["source_timestamp"])
    for topic in PLANT_SAMPLE_TOPICS:
        t_of = (lambda m: stamp_ns(m.clock)) if topic is CLOCK else (lambda m: stamp_ns(m.header.stamp))
        probe.node.create_subscription(topic.msg_type, topic.name, keep(topic.name, t_of), RELIABLE)
    with NodeProcess("flexarm-plant", "--ros-args", env=ros_env, log_dir=tmp_path):
        probe.wait_for_subscribers(probe.commands)
        probe.wait_until(lambda: len(probe.messages[JOINT_STATES.name]) >= 1, timeout=30, what="sample 0")
        for k in range(1, 21):
            probe.commands.publish(Float64MultiArray(data=[1.0, 1.0]))
            wait_for_stamp(probe, JOINT_STATES, k * 1_000_000, timeout=10)
        probe.wait_until(lambda: all(20_000_000 in sent[t.name] for t in PLANT_SAMPLE_TOPICS), what="every topic")
    for k in range(1, 21):
        order = sorted(PLANT_SAMPLE_TOPICS, key=lambda topic: sent[topic.name][k * 1_000_000])
        assert order == list(PLANT_SAMPLE_TOPICS), k


def test_a_controller_with_use_sim_time_runs_lockstep_trials_on_the_plants_clock(ros_env, tmp_path, probe):
    duration = 0.5
    probe.clear()
    with NodeProcess("flexarm-plant", "--ros-args", env=ros_env, log_dir=tmp_path), \
            NodeProcess("flexarm-controller", "--ros-args", "-p", "use_sim_time:=true",
                        "-p", f"run_duration:={duration}", env=ros_env, log_dir=tmp_path):
        wait_for_stamp(probe, JOINT_STATES, 500_000_000)  # the trial the pair runs by itself
        samples = run_lockstep_trial(probe, duration)
        assert sorted(samples) == [k * 1_000_000 for k in range(501)]
        # the controller's clock follows /clock: at the trial's end it reads the trial's last
        # stamp (a reset of an idle controller changes no trial; /clock is best effort: ask again)
        for _ in range(50):
            reply = probe.call(Trigger, CONTROLLER_RESET, Trigger.Request())
            if "node clock 0.500 s" in reply.message:
                break
            time.sleep(0.1)
        assert reply.success and "node clock 0.500 s" in reply.message, reply.message


# ------------------------------------------------------------------ the controller alone, fed by the probe
@pytest.fixture
def controller(ros_env, tmp_path, probe):
    with NodeProcess("flexarm-controller", "--ros-args", env=ros_env, log_dir=tmp_path) as node:
        probe.wait_for_subscribers(probe.fake_joints)
        probe.wait_for_subscribers(probe.fake_strain)
        assert probe.call(Trigger, CONTROLLER_RESET, Trigger.Request()).success
        probe.clear()
        yield node


def send_sample(probe, t_ns, joint_names=JOINTS, velocity=(0.0, 0.0)):
    strain = JointState(name=MODES, position=[0.0] * 4)
    joints = JointState(name=list(joint_names), position=[0.0] * len(joint_names), velocity=list(velocity))
    strain.header.stamp = joints.header.stamp = stamp(t_ns)
    probe.fake_strain.publish(strain)
    probe.fake_joints.publish(joints)
    time.sleep(0.1)  # the two topics of one sample meet at the controller before the next sample


def answered_after(probe, n_before: int, t_last_ns: int):
    """The commands after the first ``n_before``, once the sample at ``t_last_ns`` (a good one,
    sent last) is answered: commands arrive in order, so every earlier answer is in."""
    send_sample(probe, t_last_ns)
    probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) > n_before, timeout=10, what="the last answer")
    with probe._lock:
        return [list(m.data) for m in probe.messages[EFFORT_COMMANDS.name][n_before:]]


def test_samples_with_wrong_names_or_going_back_are_not_answered(controller, probe):
    for k in range(3):
        send_sample(probe, k * 1_000_000)
    for t_ns, names in ((3_000_000, JOINTS + ["elbow"]), (4_000_000, ["joint1", "joint1", "joint2"]),
                        (1_000_000, JOINTS), (15_000_000, JOINTS), (5_000_000, JOINTS),
                        (15_000_000, JOINTS)):
        send_sample(probe, t_ns, names)
    answers = answered_after(probe, 0, 16_000_000)
    # 0, 1, 2 ms, then 15 ms (5 ms and the second 15 ms go back), then 16 ms
    assert len(answers) == 5, controller.log()
    log = controller.log()
    assert "unknown ['elbow']" in log and "repeated ['joint1']" in log and "the last answered one" in log, log
    assert controller.alive()


def test_one_huge_velocity_does_not_poison_the_controller(controller, probe):
    send_sample(probe, 0)
    send_sample(probe, 1_000_000, velocity=(1e160, 0.0))
    for k in range(2, 10):
        send_sample(probe, k * 1_000_000)
    answers = answered_after(probe, 0, 10_000_000)
    assert len(answers) == 10 and np.all(np.isfinite(answers)), answers
    assert "beyond 10 x the no-load speeds" in controller.log()


def test_a_reset_after_the_waypoints_file_is_gone_keeps_the_controller_alive(ros_env, tmp_path, probe):
    """The file is read once, when the setting is accepted; a reset builds nothing."""
    table = tmp_path / "waypoints.csv"
    table.write_text("t,q1,q2\n0.0,0.0,0.0\n1.0,0.5,-0.5\n")
    args = ["-p", "trajectory.type:=waypoints", "-p", f"trajectory.file:={table}"]
    with NodeProcess("flexarm-controller", "--ros-args", *args, env=ros_env, log_dir=tmp_path) as node:
        probe.wait_for_subscribers(probe.fake_joints)
        probe.wait_for_subscribers(probe.fake_strain)
        table.unlink()
        (refused,) = probe.set_parameters("controller", **{"trajectory.file": str(table)})
        assert not refused.successful and "waypoints file not found" in refused.reason
        reply = probe.call(Trigger, CONTROLLER_RESET, Trigger.Request())
        assert reply.success and node.alive(), node.log()
        probe.clear()
        assert len(answered_after(probe, 0, 0)) == 1  # the trial starts: sample 0 answered
        assert node.alive()


# ------------------------------------------------------------------ the plant flooded with commands
def test_a_burst_of_different_bad_commands_logs_each_kind(ros_env, tmp_path, probe):
    with NodeProcess("flexarm-plant", "--ros-args", "-p", "heartbeat_period:=60.0", env=ros_env,
                     log_dir=tmp_path) as plant:
        # the probe's own subscription to the commands counts too: wait for the plant's as well
        probe.wait_until(lambda: probe.commands.get_subscription_count() > 1, what="the plant's subscription")
        for _ in range(3):
            probe.commands.publish(Float64MultiArray(data=[1.0]))
            probe.commands.publish(Float64MultiArray(data=[float("inf"), 0.0]))
        plant.wait_for_log("needs 2 values")
        plant.wait_for_log("NaN or inf")
        assert plant.alive()


def test_a_flood_of_commands_is_applied_in_full(ros_env, tmp_path, probe):
    """10 000 commands sent as fast as possible: a lockstep plant applies every one (issue 10, defect 9)."""
    flood = 10_000
    publisher = probe.node.create_publisher(EFFORT_COMMANDS.msg_type, EFFORT_COMMANDS.name, EFFORT_COMMANDS.qos)
    try:
        with NodeProcess("flexarm-plant", "--ros-args", "-p", "heartbeat_period:=60.0", env=ros_env,
                         log_dir=tmp_path):
            # the probe's own subscription to the commands counts too: wait for the plant's as well
            probe.wait_until(lambda: publisher.get_subscription_count() > 1, what="the plant's subscription")
            probe.clear()
            for _ in range(flood):
                publisher.publish(Float64MultiArray(data=[0.0, 0.0]))
            wait_for_stamp(probe, JOINT_STATES, flood * 1_000_000, timeout=120)
            time.sleep(0.5)
            assert stamp_ns(probe.latest(JOINT_STATES.name).header.stamp) == flood * 1_000_000
    finally:
        probe.node.destroy_publisher(publisher)


# ------------------------------------------------------------------ choices
def test_choices_are_described_and_enforced_on_a_running_node(ros_env, tmp_path, probe):
    result = run_to_exit("flexarm-plant", "--ros-args", "-p", "integrator:=euler", env=ros_env)
    assert result.returncode == 2 and "integrator must be one of" in result.stderr, result.stderr
    with NodeProcess("flexarm-controller", "--ros-args", env=ros_env, log_dir=tmp_path):
        reply = probe.call(DescribeParameters, service_name("controller", "describe_parameters"),
                           DescribeParameters.Request(names=["switching"]))
        assert reply.descriptors[0].additional_constraints == "one of: sat, sign"
        (refused,) = probe.set_parameters("controller", switching="bang")
        assert not refused.successful and "switching must be one of" in refused.reason


# ------------------------------------------------------------------ discovery
def test_a_node_without_a_discovery_range_stays_on_this_machine_and_says_so(ros_env, tmp_path):
    unset = ("ROS_AUTOMATIC_DISCOVERY_RANGE", *FASTDDS_PROFILE_VARIABLES)
    env = {k: v for k, v in ros_env.items() if k not in unset}
    with NodeProcess("flexarm-plant", env=env, log_dir=tmp_path) as plant:
        plant.wait_for_log("ROS_AUTOMATIC_DISCOVERY_RANGE not set: using LOCALHOST discovery")
        plant.wait_for_log(f"FASTRTPS_DEFAULT_PROFILES_FILE not set: using {FASTDDS_PROFILE}")
    with NodeProcess("flexarm-plant", env=dict(env, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST",
                                               FASTRTPS_DEFAULT_PROFILES_FILE=str(FASTDDS_PROFILE)),
                     log_dir=tmp_path) as plant:
        plant.wait_for_log("plant ready")
        assert "ROS_AUTOMATIC_DISCOVERY_RANGE not set" not in plant.log()
        assert "PROFILES_FILE not set" not in plant.log()


def test_the_default_fastdds_profile_only_shortens_the_announcement_period():
    """The profile graph.init loads parses, is Fast DDS's default participant profile, and sets
    nothing but the participant announcement period (to below a second)."""
    import xml.etree.ElementTree as ET
    ns = {"dds": "http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles"}
    (participant,) = ET.parse(FASTDDS_PROFILE).getroot().findall("dds:profiles/dds:participant", ns)
    assert participant.get("is_default_profile") == "true"
    leaves = [element for element in participant.iter() if len(element) == 0]
    assert [leaf.tag.split("}")[1] for leaf in leaves] == ["sec", "nanosec"]
    period = participant.find("dds:rtps/dds:builtin/dds:discovery_config/dds:leaseAnnouncement", ns)
    assert 0 < int(period.find("dds:sec", ns).text) + int(period.find("dds:nanosec", ns).text) * 1e-9 < 1.0
