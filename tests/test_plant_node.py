"""The plant node in its own process, exercised over real DDS by a probe node."""

import math
import time

import numpy as np
import pytest
import rclpy
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.motor import torque_envelope, torque_speed_limits
from flexarm_sim.params import resolve_arm_file
from flexarm_sim.graph import CLOCK, EFFORT_COMMANDS, JOINT_STATES, PLANT_RESET, RELIABLE, STRAIN_GAUGES, stamp_ns
from flexarm_sim.simulator import Simulator
from rosgraph import NodeProcess, Probe, run_to_exit

pytestmark = pytest.mark.ros


@pytest.fixture(scope="module")
def probe():
    p = Probe("plant_probe")
    for topic in (JOINT_STATES, STRAIN_GAUGES, CLOCK):
        p.subscribe(topic)
    p.commands = p.node.create_publisher(EFFORT_COMMANDS.msg_type, EFFORT_COMMANDS.name, RELIABLE)
    yield p
    p.close()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def plant(ros_env_factory, tmp_path_factory, probe):
    with NodeProcess("flexarm-plant", "--ros-args", "-p", "arm:=mlcc_table1", "-p", "payload_mass:=1.0",
                     env=ros_env_factory(), log_dir=tmp_path_factory.mktemp("plant")) as node:
        probe.wait_for_subscribers(probe.commands)
        yield node


def reset(probe):
    for topic in probe.messages:
        probe.messages[topic].clear()
    assert probe.call(Trigger, PLANT_RESET, Trigger.Request()).success
    probe.wait_until(lambda: probe.messages[JOINT_STATES.name] and probe.messages[STRAIN_GAUGES.name], what="sample 0")


def step(probe, tau):
    """Send one command for the latest sample and wait for the next sample (lockstep)."""
    before = stamp_ns(probe.latest(JOINT_STATES.name).header.stamp)
    probe.commands.publish(Float64MultiArray(data=[float(v) for v in tau]))
    probe.wait_until(lambda: stamp_ns(probe.messages[JOINT_STATES.name][-1].header.stamp) > before,
                     timeout=5, what="the next sample")
    return probe.latest(JOINT_STATES.name)


def run_sequence(probe, torques):
    reset(probe)
    return [step(probe, tau) for tau in torques]


def test_lockstep_samples_topics_and_clock(plant, probe):
    samples = run_sequence(probe, [[5.0, -2.0]] * 20)
    stamps = [stamp_ns(m.header.stamp) for m in samples]
    assert stamps == [1_000_000 * (k + 1) for k in range(20)]
    assert samples[-1].name == ["joint1", "joint2"]
    assert samples[-1].effort.tolist() == [5.0, -2.0]
    strain = probe.latest(STRAIN_GAUGES.name)
    assert strain.name == ["link1_mode1", "link1_mode2", "link2_mode1", "link2_mode2"]
    assert len(strain.velocity) == 0 and stamp_ns(strain.header.stamp) == stamps[-1]
    # /clock is published first, on its own topic: its subscription may take it a moment later
    probe.wait_until(lambda: probe.messages[CLOCK.name] and stamp_ns(probe.messages[CLOCK.name][-1].clock)
                     == stamps[-1], timeout=5.0,
                     what="the /clock of the last sample")


def test_lockstep_matches_the_library_bit_for_bit_and_is_reproducible(plant, probe):
    rng = np.random.default_rng(7)
    torques = rng.uniform(-30, 30, size=(50, 2)).tolist()
    first = run_sequence(probe, torques)
    second = run_sequence(probe, torques)
    assert [m.position.tolist() for m in first] == [m.position.tolist() for m in second]
    assert [m.velocity.tolist() for m in first] == [m.velocity.tolist() for m in second]
    sim = Simulator(FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_payload(1.0)), 1e-3)
    for msg, tau in zip(first, torques):
        sim.step(tau)
        assert msg.position.tolist() == sim.q[:2].tolist()
        assert msg.effort.tolist() == sim.applied_torque.tolist()


def test_applied_torque_never_leaves_the_envelope(plant, probe):
    samples = run_sequence(probe, [[500.0, -500.0]] * 300)
    previous_rate = np.zeros(2)
    for msg in samples:
        lo, hi = torque_envelope(previous_rate, torque_speed_limits([66.0, 29.0], [3.5, 3.5]))
        effort = np.array(msg.effort)
        assert np.all(effort >= lo - 1e-12) and np.all(effort <= hi + 1e-12)
        assert np.allclose(effort, [hi[0], lo[1]])  # saturated on the side commanded
        previous_rate = np.array(msg.velocity)
    assert abs(samples[-1].velocity[0]) > 0.5  # the speed-dependent bound was exercised


def test_bad_commands_are_refused_and_the_plant_keeps_running(plant, probe):
    reset(probe)
    stamp0 = stamp_ns(probe.latest(JOINT_STATES.name).header.stamp)
    for bad in ([float("nan"), 1.0], [1.0], [1.0, 2.0, 3.0], [math.inf, 0.0], [float("nan")] * 2):
        probe.commands.publish(Float64MultiArray(data=bad))
    with pytest.raises(AssertionError):  # no sample advances
        probe.wait_until(lambda: stamp_ns(probe.messages[JOINT_STATES.name][-1].header.stamp) > stamp0, timeout=1.0)
    assert "command rejected" in plant.log()
    msg = step(probe, [1.0, 1.0])
    assert np.all(np.isfinite(msg.position)) and stamp_ns(msg.header.stamp) == stamp0 + 1_000_000
    assert plant.alive()


def test_bad_parameters_are_refused_with_a_reason(plant, probe):
    (negative,) = probe.set_parameters("plant", payload_mass=-1.0)
    assert not negative.successful and negative.reason
    (wrong_type,) = probe.set_parameters("plant", payload_mass="heavy")
    assert not wrong_type.successful
    (unknown,) = probe.set_parameters("plant", no_such_parameter=1.0)
    assert not unknown.successful
    (short,) = probe.set_parameters("plant", initial_joint_positions=[0.1])
    assert not short.successful and "2 finite values" in short.reason
    (read_only,) = probe.set_parameters("plant", control_period=0.01)
    assert not read_only.successful
    assert plant.alive()


def test_payload_change_takes_effect_at_reset(plant, probe):
    try:
        (ok,) = probe.set_parameters("plant", payload_mass=3.0)
        assert ok.successful
        samples = run_sequence(probe, [[20.0, 5.0]] * 30)
        sim = Simulator(FlexibleArm(ArmParams.from_yaml("mlcc_table1").with_payload(3.0)), 1e-3)
        for _ in range(30):
            sim.step([20.0, 5.0])
        assert samples[-1].position.tolist() == sim.q[:2].tolist()
    finally:
        probe.set_parameters("plant", payload_mass=1.0)


def test_refuses_an_invalid_arm_at_start(ros_env, tmp_path):
    bad = tmp_path / "bad_arm.yaml"
    text = resolve_arm_file("mlcc_table1").read_text()
    bad.write_text(text.replace("flexural_rigidity: {value: 1025.0", "flexural_rigidity: {value: -3.0", 1))
    result = run_to_exit("flexarm-plant", "--ros-args", "-p", f"arm:={bad}", env=ros_env)
    assert result.returncode == 2
    assert "flexural_rigidity" in result.stderr and "> 0" in result.stderr  # the field named
    result = run_to_exit("flexarm-plant", "--ros-args", "-p", "mode:=fast", env=ros_env)
    assert result.returncode == 2 and "mode must be one of" in result.stderr


def test_realtime_watchdog_applies_zero_torque(ros_env, tmp_path, probe):
    args = ["--ros-args", "-p", "mode:=realtime", "-p", "control_period:=0.01", "-p", "watchdog_timeout:=0.2"]
    with NodeProcess("flexarm-plant", *args, env=ros_env, log_dir=tmp_path) as node:
        probe.wait_for_subscribers(probe.commands)
        probe.messages[JOINT_STATES.name].clear()
        for _ in range(20):
            probe.commands.publish(Float64MultiArray(data=[3.0, 1.0]))
            time.sleep(0.02)
        probe.wait_until(lambda: any(m.effort.tolist() == [3.0, 1.0] for m in probe.messages[JOINT_STATES.name]),
                         what="the command applied")
        probe.wait_until(lambda: probe.messages[JOINT_STATES.name][-1].effort.tolist() == [0.0, 0.0],
                         timeout=3, what="the watchdog")
        node.wait_for_log("watchdog")
        count = probe.count(JOINT_STATES.name)
        time.sleep(0.5)
        assert probe.count(JOINT_STATES.name) - count >= 20  # keeps stepping at ~100 Hz
