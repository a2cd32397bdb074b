"""The graph contract (flexarm_sim.graph): the lockstep gate as plain Python, names and types."""

import pytest

from flexarm_sim.graph import (CONTROLLER_RESET, EFFORT_COMMANDS, JOINT_STATES, PLANT_RESET, TRIAL_TOPICS,
                               LockstepGate, cdr_stamp_ns, service_name, stamp, stamp_ns)


def test_a_trial_starts_at_stamp_0_and_takes_each_stamp_once():
    gate = LockstepGate()
    sent = (900, 0, 0, 1, 1, 1, 2, 3)  # a previous trial's sample, then heartbeat republishes
    assert [t for t in sent if gate.accept(t)] == [0, 1, 2, 3]
    gate.reset()
    assert not gate.accept(3)  # after a reset an older trial's sample is stale
    assert gate.accept(0)


def test_in_lockstep_a_message_sent_before_the_reset_is_not_the_trials():
    gate = LockstepGate()
    earlier = gate.since_ns
    gate.reset()
    assert gate.since_ns > earlier
    assert gate.sent_before(gate.since_ns - 1) and not gate.sent_before(gate.since_ns)
    realtime = LockstepGate(from_zero=False)  # the first sample to arrive starts a realtime trial
    assert not realtime.sent_before(realtime.since_ns - 10**9)


def test_offer_gives_the_trial_time_and_take_marks_the_answer():
    gate = LockstepGate(from_zero=False)  # realtime: the trial starts at the first sample
    assert gate.offer(5_000) == 0 and gate.origin_ns == 5_000
    assert gate.offer(5_000) == 0  # not taken yet: offered again (a sample that was not used)
    gate.take(5_000)
    assert gate.offer(5_000) is None
    assert gate.offer(7_000) == 2_000


def test_stamps_round_trip_and_the_cdr_stamp_is_read_from_the_bytes():
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    t_ns = 3 * 1_000_000_000 + 250
    assert stamp_ns(stamp(t_ns)) == t_ns
    msg = JointState(name=["joint1"], position=[1.0])
    msg.header.stamp = stamp(t_ns)
    assert cdr_stamp_ns(serialize_message(msg)) == t_ns
    with pytest.raises(ValueError):
        cdr_stamp_ns(b"\x01\x02")


def test_names_and_types_on_the_wire():
    assert PLANT_RESET == "plant/reset" and CONTROLLER_RESET == "controller/reset"
    assert service_name("controller", "set_parameters") == "controller/set_parameters"
    assert JOINT_STATES.type_name == "sensor_msgs/msg/JointState"
    assert EFFORT_COMMANDS.type_name == "std_msgs/msg/Float64MultiArray" and not EFFORT_COMMANDS.stamped
    assert [t.name for t in TRIAL_TOPICS] == [
        "joint_states", "strain_gauges", "tip_position", "effort_controller/commands",
        "observer/estimate", "controller/diagnostics", "controller/payload_estimate", "plant/ground_truth"]


def test_a_node_process_leaves_no_blas_worker_spinning(ros_env):
    """graph.init (every node's start) limits BLAS to one thread: without it, each controller
    rebuilt for a new payload (every search trial) left OpenBLAS's idle worker spinning for
    about 0.1 s of CPU, a core taken from the lockstep loop on a 2-core machine."""
    import subprocess
    import sys

    script = "\n".join([
        "import time",
        "from flexarm_sim import graph",
        "graph.init([])",
        "from flexarm_control.settings import build_controller",
        "build_controller({})",
        "build_controller({'payload_estimate': 1.0})",
        "before = time.process_time()",
        "time.sleep(0.3)",
        "print(time.process_time() - before)",
    ])
    done = subprocess.run([sys.executable, "-c", script], env=ros_env, capture_output=True, text=True,
                          timeout=300, check=True)
    assert float(done.stdout.split()[-1]) < 0.02  # CPU s of the whole process while its main thread sleeps
