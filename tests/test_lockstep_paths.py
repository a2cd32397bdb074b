"""The graph search's faster paths (issue 10, graph speed): the controller takes a sample's strain
message right after its joint states, the recorder closes a trial's bag in the background."""

import shutil
import time

import pytest

from flexarm_sim.cdr import JointStateCodec
from flexarm_sim.graph import EFFORT_COMMANDS, STRAIN_GAUGES, STREAM, publisher
from rosgraph import Probe

MODES = ["link1_mode1", "link1_mode2", "link2_mode1", "link2_mode2"]
JOINTS = ["joint1", "joint2"]


@pytest.fixture
def controller_and_probe():
    """The controller node in this process (not spun: samples are fed by direct calls) and a
    probe node that publishes strain messages over DDS and records the commands."""
    from flexarm_control.controller_node import ControllerNode

    probe = Probe("lockstep_paths_probe")
    node = ControllerNode()
    probe.subscribe(EFFORT_COMMANDS)
    yield node, probe
    node.destroy_node()
    probe.close()


def _answer(node, probe, stamp_ns: int, publish_strain: bool, sent_ns: int | None = None) -> float:
    """Publish the strain of a sample over DDS (or not), then hand the controller its joint states,
    sent at ``sent_ns`` (default: now), as its taking thread would: the wall seconds the handler took."""
    strain, joints = JointStateCodec(MODES, 4), JointStateCodec(JOINTS, 2, 2, 2)
    if publish_strain:
        probe.pub.publish(strain.encode(stamp_ns, [0.0] * 4))
        time.sleep(0.2)  # delivered to the controller's strain subscription
    start = time.monotonic()
    with node.lock:
        node._on_joints(joints.encode(stamp_ns, [0.0, 0.0], [0.0, 0.0], [0.0, 0.0]),
                        time.time_ns() if sent_ns is None else sent_ns)
    return time.monotonic() - start


def test_the_joint_states_callback_takes_its_samples_strain_and_answers(controller_and_probe):
    from std_srvs.srv import Trigger

    node, probe = controller_and_probe
    probe.pub = publisher(probe.node, STRAIN_GAUGES)
    probe.wait_until(lambda: probe.pub.get_subscription_count() >= 1, what="the controller's strain subscription")
    assert node._on_reset(Trigger.Request(), Trigger.Response()).success
    _answer(node, probe, 0, publish_strain=True)
    probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) == 1, what="the answer to sample 0")
    assert node.gate.last_ns == 0
    # no strain of sample 1: not answered, and the callback waited for it only about STRAIN_WAIT_NS
    from flexarm_control.controller_node import STRAIN_WAIT_NS
    took = _answer(node, probe, 1_000_000, publish_strain=False)
    assert node.gate.last_ns == 0
    assert STRAIN_WAIT_NS * 1e-9 * 0.5 < took < 2.0
    # its strain comes with the plant's heartbeat republish of the sample: answered then
    _answer(node, probe, 1_000_000, publish_strain=True)
    probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) == 2, what="the answer to sample 1")
    assert node.gate.last_ns == 1_000_000


def test_a_previous_trials_sample_0_delivered_after_the_reset_does_not_start_the_trial(controller_and_probe):
    """The CI stall of 2026-12-20: a sample at stamp 0 sent before the controller's reset and
    delivered after it (a reliable repair under load) was answered as the new trial's first, so
    the plant's real sample 0 was refused as answered already and the trial stalled."""
    from std_srvs.srv import Trigger

    node, probe = controller_and_probe
    probe.pub = publisher(probe.node, STRAIN_GAUGES)
    probe.wait_until(lambda: probe.pub.get_subscription_count() >= 1, what="the controller's strain subscription")
    assert node._on_reset(Trigger.Request(), Trigger.Response()).success
    _answer(node, probe, 0, publish_strain=True, sent_ns=node.gate.since_ns - 1_000_000)
    assert node.gate.last_ns is None and node.gate.origin_ns is None
    _answer(node, probe, 0, publish_strain=True)
    probe.wait_until(lambda: len(probe.messages[EFFORT_COMMANDS.name]) == 1, what="the answer to the real sample 0")
    assert node.gate.last_ns == 0


@pytest.fixture
def recorder_and_joints():
    """A TrialRecorder and a publisher of joint states matched with it; ``publish(t_ms)`` sends a sample."""
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Header

    from flexarm_payload.search_node import TrialRecorder
    from flexarm_sim.graph import JOINT_STATES, stamp

    probe = Probe("recorder_probe")
    recorder = TrialRecorder(probe.node)
    try:
        pub = probe.node.create_publisher(JOINT_STATES.msg_type, JOINT_STATES.name, STREAM)
        probe.wait_for_subscribers(pub)

        def publish(t_ms):
            pub.publish(JointState(header=Header(stamp=stamp(t_ms * 1_000_000)), position=[float(t_ms)]))

        def wait_for(count):
            probe.wait_until(lambda: recorder.counts()[JOINT_STATES.name] == count, what=f"{count} samples")

        yield recorder, publish, wait_for
    finally:
        recorder.close()
        probe.close()


def _joint_stamps(bag):
    from flexarm_payload.bag import read_bag
    return [m.t_ns for m in read_bag(bag) if m.topic == "/joint_states"]


def test_the_recorder_closes_a_bag_in_the_background_and_reports_a_failed_close(tmp_path, recorder_and_joints):
    from flexarm_payload.bag import is_finished

    recorder, publish, wait_for = recorder_and_joints
    for name in ("first", "second"):
        recorder.start(tmp_path / name, {}, 1_000_000, n_steps=2)
        for t_ms in (0, 2, 1):  # out of order: the bag is written sorted when it is closed
            publish(t_ms)
        wait_for(3)
        if name == "second":
            shutil.rmtree(tmp_path / "second.partial")  # closing it must fail
        recorder.stop()
    # the first bag was closed by the second stop() at the latest
    assert is_finished(tmp_path / "first")
    assert _joint_stamps(tmp_path / "first") == [0, 1_000_000, 2_000_000]
    with pytest.raises(RuntimeError, match="closing a trial's bag failed"):
        recorder.finish()
    recorder.finish()  # reported once
    assert not is_finished(tmp_path / "second")


def test_a_trial_stopped_without_closing_is_closed_at_close_bag_or_finish(tmp_path, recorder_and_joints):
    """stop(close=False) (the search judges the trial first): the bag stays unfinished until
    close_bag(), and finish() closes one that close_bag() was not asked for."""
    from flexarm_payload.bag import is_finished
    from flexarm_sim.graph import JOINT_STATES

    recorder, publish, wait_for = recorder_and_joints
    for name in ("judged_first", "never_asked"):
        recorder.start(tmp_path / name, {}, 1_000_000, n_steps=1)
        publish(0)
        publish(1)
        wait_for(2)
        messages = recorder.stop(close=False)
        assert [t for t, _ in messages[JOINT_STATES.name]] == [0, 1_000_000]
        time.sleep(0.2)
        assert not is_finished(tmp_path / name)  # not closed behind the caller's back
        if name == "judged_first":
            recorder.close_bag()
            recorder.finish()
    recorder.finish()
    assert _joint_stamps(tmp_path / "judged_first") == _joint_stamps(tmp_path / "never_asked") == [0, 1_000_000]


def test_a_command_sent_before_the_plants_reset_is_not_applied_after_it():
    """The plant's side of the same rule: a previous trial's command delivered after the plant's
    reset would step the new trial from t = 0 with it, every later answer one period late."""
    import rclpy
    from std_srvs.srv import Trigger

    from flexarm_sim.cdr import Float64MultiArrayCodec
    from flexarm_sim.plant_node import PlantNode

    started = not rclpy.ok()
    if started:
        rclpy.init()
    plant = PlantNode()
    try:
        assert plant._on_reset(Trigger.Request(), Trigger.Response()).success
        command = Float64MultiArrayCodec(plant.base_arm.n_joints).encode([0.5] * plant.base_arm.n_joints)
        with plant.lock:
            plant._on_command(command, plant.trial.since_ns - 1_000_000)
        assert plant.sim.step_count == 0
        with plant.lock:
            plant._on_command(command, time.time_ns())
        assert plant.sim.step_count == 1
    finally:
        plant.destroy_node()
        if started:
            rclpy.try_shutdown()


def test_a_taking_thread_logs_a_failing_message_and_takes_the_next():
    """graph.TakingThread: an error in the handler is logged and the thread goes on (the node
    keeps running); every message reaches the handler with its source time, under the lock."""
    import threading

    from flexarm_sim.graph import TakingThread

    probe = Probe("taking_thread_probe")
    pub = publisher(probe.node, STRAIN_GAUGES)
    lock, handled, errors = threading.Lock(), [], []
    probe.node.get_logger().error = errors.append  # the thread logs through the node's logger

    def handler(data: bytes, sent_ns: int):
        assert lock.locked()
        handled.append(sent_ns)
        if len(handled) == 1:
            raise RuntimeError("a bad message")

    taker = TakingThread(probe.node, STRAIN_GAUGES, handler, lock)
    try:
        probe.wait_until(lambda: pub.get_subscription_count() >= 1, what="the taking subscription")
        codec = JointStateCodec(MODES, 4)
        before = time.time_ns()
        for k in range(2):
            pub.publish(codec.encode(k, [0.0] * 4))
        probe.wait_until(lambda: len(handled) == 2, what="both messages handled")
        assert all(before <= t <= time.time_ns() for t in handled)
        assert len(errors) == 1 and "a bad message" in errors[0]
    finally:
        taker.stop()
        probe.close()
