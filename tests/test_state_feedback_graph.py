"""The rig's controller (control_mode state_feedback) driving the simulated Quanser arm through the ROS graph."""

import time

import numpy as np
import pytest
import rclpy

from flexarm_control.closed_loop import run_closed_loop
from flexarm_control.settings import build_controller
from flexarm_sim import ArmParams, FlexibleArm
from flexarm_sim.graph import EFFORT_COMMANDS, JOINT_STATES, STRAIN_GAUGES, stamp_ns
from flexarm_sim.sensors import SensorMap
from rosgraph import NodeProcess, Probe, run_lockstep_trial

pytestmark = pytest.mark.ros
DURATION, DT, SUBSTEPS = 1.0, 0.002, 8
CONTROLLER = {"control_mode": "state_feedback", "arm": "quanser_2dsfl", "control_period": DT,
              "run_duration": DURATION, "trajectory.type": "quintic", "trajectory.q0": [0.0, 0.0],
              "trajectory.qf": [0.3, 0.2], "trajectory.duration": 0.4}


def _ros_args(values):
    out = []
    for k, v in values.items():
        out += ["-p", f"{k}:={v if not isinstance(v, list) else '[' + ','.join(map(str, v)) + ']'}"]
    return out


@pytest.fixture(scope="module")
def probe():
    p = Probe("state_feedback_probe")
    for topic in (JOINT_STATES, STRAIN_GAUGES, EFFORT_COMMANDS):
        p.subscribe(topic)
    yield p
    p.close()
    rclpy.try_shutdown()


def test_state_feedback_over_dds_equals_the_in_process_loop(ros_env_factory, tmp_path, probe):
    env = ros_env_factory()
    plant_args = ["--ros-args", *_ros_args({"arm": "quanser_2dsfl", "control_period": DT, "substeps": SUBSTEPS})]
    with NodeProcess("flexarm-plant", *plant_args, env=env, log_dir=tmp_path), \
            NodeProcess("flexarm-controller", "--ros-args", *_ros_args(CONTROLLER), env=env, log_dir=tmp_path):
        # plant and controller run a first trial by themselves: let it end, then run one from resets
        end = int(round(DURATION * 1e9))
        probe.wait_until(lambda: any(stamp_ns(m.header.stamp) == end for m in probe.messages[JOINT_STATES.name]),
                         timeout=120, what="the first trial's end")
        time.sleep(0.2)
        samples = run_lockstep_trial(probe, DURATION)
        commands = [np.array(m.data) for m in probe.messages[EFFORT_COMMANDS.name]]
    n = int(round(DURATION / DT))
    assert len(samples) == n + 1 and len(commands) == n
    assert samples[0].name == ["joint1", "joint2"]
    plant = FlexibleArm(ArmParams.from_yaml("quanser_2dsfl"))
    rec = run_closed_loop(plant, build_controller(CONTROLLER), DURATION, DT, substeps=SUBSTEPS)
    sensors = SensorMap(plant)
    encoders = np.array([sensors.read(rec["q"][k], rec["qd"][k])[0] for k in range(n + 1)])
    dds = np.array([samples[k * round(DT * 1e9)].position for k in range(n + 1)])
    assert np.max(np.abs(dds - encoders)) == 0.0          # the same loop, to the last bit
    assert np.all(np.abs(encoders[-1] - [0.3, 0.2]) < 0.04)   # it follows the reference (0.4 s quintic)
    assert np.all(np.abs(np.array(commands)) <= np.array([0.94, 1.2]) + 1e-12)   # currents within the limits
