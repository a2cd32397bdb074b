"""flexarm-replay over real DDS: record a trial to a bag, replay it timed and in lockstep.

The trial bag is recorded here with raw (serialized) subscriptions in a probe node. Log
times are simulated time: a plant message (/clock, /strain_gauges, /tip_position,
/joint_states) and the observer estimate are logged at their header/clock stamp, the k-th
command and diagnostics at the stamp of the sample they answer (diagnostics data[0], which
the controller publishes right after the command from the same callback). Messages are
written sorted by (log time, receive order).
"""

import shutil
import subprocess
import threading
import time

import numpy as np
import pytest
import rclpy
from rclpy.serialization import deserialize_message
from std_msgs.msg import Float64MultiArray
from std_srvs.srv import Trigger

from flexarm_payload.bag import BagError, BagMessage, BagWriter, bag_info, read_bag
from flexarm_payload.replay_node import PLANT_TOPICS, lockstep_samples, message_stamp_ns
from flexarm_sim.graph import (CONTROLLER_DIAGNOSTICS, CONTROLLER_RESET, EFFORT_COMMANDS, JOINT_STATES,
                               OBSERVER_ESTIMATE, PLANT_RESET, PLANT_SAMPLE_TOPICS, STREAM, subscription)
from rosgraph import BIN, NodeProcess, Probe

pytestmark = pytest.mark.ros
DURATION = 0.3  # s of trial
N = int(round(DURATION / 1e-3))  # commands per trial; N + 1 plant samples
CMD = EFFORT_COMMANDS.in_namespace()
DIAG = CONTROLLER_DIAGNOSTICS.in_namespace()
JOINTS = JOINT_STATES.in_namespace()
RECORDED = (*PLANT_SAMPLE_TOPICS, EFFORT_COMMANDS, OBSERVER_ESTIMATE, CONTROLLER_DIAGNOSTICS)
TOPICS = {topic.in_namespace(): topic for topic in RECORDED}
TYPE_NAMES = {topic.in_namespace(): topic.type_name for topic in RECORDED}


class Recorder:
    """Raw subscriptions on every topic: (receive index, DDS source timestamp in s, CDR bytes) per
    topic. The source timestamp is the publisher's clock at publishing: a replay's pacing is
    measured on it, not on when this busy test process got round to the message."""

    def __init__(self, node):
        self.lock = threading.Lock()
        self.seq = 0
        self.messages = {t: [] for t in TOPICS}
        self.subs = {name: subscription(node, topic, lambda data, info, name=name: self._store(name, data, info),
                                        STREAM, raw=True)
                     for name, topic in TOPICS.items()}

    def _store(self, topic, data, info):
        with self.lock:
            self.messages[topic].append((self.seq, info["source_timestamp"] * 1e-9, bytes(data)))
            self.seq += 1

    def clear(self):
        with self.lock:
            for msgs in self.messages.values():
                msgs.clear()

    def count(self, topic):
        with self.lock:
            return len(self.messages[topic])

    def stamps(self, topic):
        with self.lock:
            return [message_stamp_ns(BagMessage(topic, TYPE_NAMES[topic], 0, d))
                    for _, _, d in self.messages[topic]]


def commands_of(datas):
    return np.array([deserialize_message(d, Float64MultiArray).data for d in datas])


@pytest.fixture(scope="module")
def probe():
    p = Probe("replay_probe")
    p.rec = Recorder(p.node)
    yield p
    p.close()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def trial(ros_env_factory, tmp_path_factory, probe):
    """Record one lockstep trial of plant + controller into a bag; both are stopped after."""
    tmp = tmp_path_factory.mktemp("replay")
    env, rec = ros_env_factory(), probe.rec
    # no heartbeat during the test: the bag holds exactly one trial without republished samples
    with NodeProcess("flexarm-plant", "--ros-args", "-p", "heartbeat_period:=60.0", env=env, log_dir=tmp), \
            NodeProcess("flexarm-controller", "--ros-args", "-p", f"run_duration:={DURATION}",
                        env=env, log_dir=tmp):
        probe.wait_until(lambda: all(sub.get_publisher_count() for sub in rec.subs.values()),
                         timeout=10, what="the probe matching every publisher")
        last = N * 1_000_000
        # The plant <-> controller match is not observable from here; that both nodes' endpoints
        # are in the graph makes it likely. If the plant's reset still published sample 0 before
        # the controller matched it, the trial never starts (no heartbeat); resetting both again
        # then starts a clean one (a generous start timeout: a trial that starts late under load
        # must not be counted twice).
        probe.wait_until(lambda: probe.node.count_subscribers(JOINTS) >= 2 and probe.node.count_subscribers(CMD) >= 2,
                         timeout=10, what="the controller and the plant in the graph")
        for attempt in range(3):
            rec.clear()
            assert probe.call(Trigger, CONTROLLER_RESET, Trigger.Request()).success
            assert probe.call(Trigger, PLANT_RESET, Trigger.Request()).success
            try:
                probe.wait_until(lambda: rec.count(JOINTS) >= 2, timeout=8, what="the trial to start")
                break
            except AssertionError:
                if attempt == 2:
                    raise
        probe.wait_until(lambda: rec.stamps(JOINTS)[-1:] == [last] and rec.count(DIAG) >= N,
                         timeout=30, what="the end of the trial")
        time.sleep(0.2)  # stragglers (there should be none)
    with rec.lock:
        recorded = {t: list(m) for t, m in rec.messages.items()}
    for topic in PLANT_TOPICS:
        assert len(recorded[topic]) == N + 1, topic
    for topic in (CMD, OBSERVER_ESTIMATE.in_namespace(), DIAG):
        assert len(recorded[topic]) == N, topic
    diag_t = [int(round(deserialize_message(d, Float64MultiArray).data[0] * 1e9)) for _, _, d in recorded[DIAG]]
    assert diag_t == [k * 1_000_000 for k in range(N)]
    rows = []
    for topic, msgs in recorded.items():
        for k, (seq, _, data) in enumerate(msgs):
            t = diag_t[k] if topic in (CMD, DIAG) else message_stamp_ns(BagMessage(topic, TYPE_NAMES[topic], 0, data))
            rows.append((t, seq, topic, data))
    rows.sort()
    path = tmp / "trial"
    with BagWriter(path, custom_data={"run_duration": str(DURATION)}) as w:
        for topic in TOPICS:
            w.add_topic(topic, TYPE_NAMES[topic])
        for t, _, topic, data in rows:
            w.write_serialized(topic, data, t)
    return {"bag": path, "tmp": tmp, "commands": commands_of(d for _, _, d in recorded[CMD])}


def run_replay(*args, env, timeout=60):
    return subprocess.run([str(BIN / "flexarm-replay"), *args], env=env, capture_output=True,
                          text=True, timeout=timeout)


def test_lockstep_samples_groups_the_plant_topics_by_stamp(trial):
    samples = lockstep_samples(trial["bag"])
    assert [t for t, _ in samples] == [k * 1_000_000 for k in range(N + 1)]
    assert all(sorted(s) == sorted(PLANT_TOPICS) for _, s in samples)
    assert all(message_stamp_ns(m) == t for t, s in samples for m in s.values())


def test_lockstep_replay_into_a_fresh_controller_reproduces_the_commands(trial, probe, ros_env, tmp_path):
    rec = probe.rec
    rec.clear()
    answers = tmp_path / "answers"
    with NodeProcess("flexarm-controller", "--ros-args", "-p", f"run_duration:={DURATION}",
                     env=ros_env, log_dir=tmp_path) as controller:
        # the probe takes the fresh controller's commands only once it matched their publisher:
        # the replay's burst of samples may be over before a late match (CI: 5 s without them)
        probe.wait_until(lambda: rec.subs[CMD].get_publisher_count() >= 1, timeout=10,
                         what="the probe matching the fresh controller's commands")
        t0 = time.monotonic()
        out = run_replay(str(trial["bag"]), "--lockstep", "--output", str(answers), env=ros_env)
        elapsed = time.monotonic() - t0
        assert out.returncode == 0, out.stdout + out.stderr
        probe.wait_until(lambda: len(rec.messages[CMD]) >= N, timeout=5, what="all commands")
        time.sleep(0.1)
        assert controller.alive()
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    assert "Traceback" not in log
    with rec.lock:
        fresh = commands_of(d for _, _, d in rec.messages[CMD])
    assert fresh.shape == trial["commands"].shape == (N, 2)  # none for the sample at run_duration
    diff = np.max(np.abs(fresh - trial["commands"]))
    print(f"lockstep replay: {N} commands in {elapsed:.2f} s (incl. startup), max |diff| = {diff:.3g}, "
          f"bit-identical: {np.array_equal(fresh, trial['commands'])}")
    assert diff <= 1e-9
    assert f"{N} answers (0 missed, 0 beyond the recording)" in log, log
    assert "max |diff| = 0" in log, log
    # every recorded sample was republished, in order (read from the answers bag: the probe may
    # match the replay process's publishers only after its short burst)
    replayed = [m.t_ns for m in read_bag(answers) if m.topic == JOINTS]
    assert replayed == [k * 1_000_000 for k in range(N + 1)]
    # the answers bag: the replayed samples and the fresh commands at the stamps they answer
    info = bag_info(answers)
    assert {t: v["count"] for t, v in info["topics"].items()} == {**{t: N + 1 for t in PLANT_TOPICS}, CMD: N}
    written = [m for m in read_bag(answers) if m.topic == CMD]
    assert [m.t_ns for m in written] == [k * 1_000_000 for k in range(N)]
    assert np.array_equal(commands_of(m.data for m in written), fresh)


def test_rate_5_replays_every_topic_in_order_at_a_fifth_of_the_recorded_spacing(trial, probe, ros_env):
    stretch = 20  # a bag with 20 ms between samples (6 s recorded): timing measurable over DDS
    stretched = trial["tmp"] / "stretched"
    recorded = list(read_bag(trial["bag"]))
    with BagWriter(stretched) as w:
        for topic in TOPICS:
            w.add_topic(topic, TYPE_NAMES[topic])
        for m in recorded:
            w.write_serialized(m.topic, m.data, m.t_ns * stretch)
    rec = probe.rec
    rec.clear()
    out = run_replay(str(stretched), "--rate", "5", env=ros_env)
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    assert "matched subscribers on /clock, /controller/diagnostics" in log and f"published {len(recorded)}/{len(recorded)} messages (100%)" in log
    time.sleep(0.2)
    with rec.lock:
        got = {t: list(m) for t, m in rec.messages.items()}
    for topic in TOPICS:
        expected = [m.data for m in recorded if m.topic == topic]
        assert [d for _, _, d in got[topic]] == expected, topic  # every message, bytes and order
    # timing: publishing time (DDS source timestamp) vs recorded log time, per sample of /joint_states
    log_t = np.array([m.t_ns * stretch * 1e-9 for m in recorded if m.topic == JOINTS])
    sent = np.array([t for _, t, _ in got[JOINTS]])
    slope = np.polyfit(log_t - log_t[0], sent - sent[0], 1)[0]
    span = sent[-1] - sent[0]
    print(f"--rate 5: recorded span {log_t[-1] - log_t[0]:.2f} s replayed in {span:.3f} s, "
          f"fitted time scale {slope:.4f} (ideal 0.2)")
    assert 0.17 < slope < 0.23
    assert abs(span - (log_t[-1] - log_t[0]) / 5) < 0.15


def _truncated(trial, tmp_path):
    bag = tmp_path / "truncated"
    shutil.copytree(trial["bag"], bag)
    mcap = bag / "truncated_0.mcap"
    (bag / "trial_0.mcap").rename(mcap)
    meta = bag / "metadata.yaml"
    meta.write_text(meta.read_text().replace("trial_0.mcap", "truncated_0.mcap"))
    data = mcap.read_bytes()
    mcap.write_bytes(data[:len(data) // 2])
    return bag


def _garbage(trial, tmp_path):
    f = tmp_path / "garbage.mcap"
    f.write_bytes(np.random.default_rng(0).bytes(4096))
    return f


def _missing(trial, tmp_path):
    return tmp_path / "no_such_bag"


@pytest.mark.parametrize("make_bag, mode", [(_truncated, []), (_garbage, []), (_missing, []),
                                            (_truncated, ["--lockstep"])],
                         ids=["truncated", "garbage", "missing", "truncated-lockstep"])
def test_a_bad_bag_exits_2_with_the_bag_error(trial, tmp_path, ros_env, make_bag, mode):
    bag = make_bag(trial, tmp_path)
    with pytest.raises(BagError) as err:
        list(read_bag(bag))
    out = run_replay(str(bag), *mode, env=ros_env, timeout=30)
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"[replay] error: {err.value}" in out.stderr
    assert "Traceback" not in out.stdout + out.stderr


def _in_namespace(trial, namespace):
    """The trial bag as recorded from an arm in ``namespace`` (topics /arm1/clock ...)."""
    bag = trial["tmp"] / namespace.strip("/")
    if not bag.exists():
        with BagWriter(bag) as w:
            for topic in TOPICS:
                w.add_topic(namespace + topic, TYPE_NAMES[topic])
            for m in read_bag(trial["bag"]):
                w.write_serialized(namespace + m.topic, m.data, m.t_ns)
    return bag


def test_lockstep_replay_in_a_namespace_drives_the_controller_of_that_namespace(trial, ros_env, tmp_path):
    bag, answers = _in_namespace(trial, "/arm1"), tmp_path / "answers"
    with NodeProcess("flexarm-controller", "--ros-args", "-r", "__ns:=/arm1", "-p", f"run_duration:={DURATION}",
                     env=ros_env, log_dir=tmp_path) as controller:
        out = run_replay(str(bag), "--lockstep", "--reset", "--output", str(answers),
                         "--ros-args", "-r", "__ns:=/arm1", env=ros_env)
        assert controller.alive()
    log = out.stdout + out.stderr
    assert out.returncode == 0, log
    assert "/arm1/controller/reset: " in log  # the relative reset service, in the replay's namespace
    assert f"{N} answers (0 missed, 0 beyond the recording)" in log and "max |diff| = 0" in log, log
    counts = {t: v["count"] for t, v in bag_info(answers)["topics"].items()}
    assert counts == {**{"/arm1" + t: N + 1 for t in PLANT_TOPICS}, "/arm1" + CMD: N}
    written = [m for m in read_bag(answers) if m.topic == "/arm1" + CMD]
    assert np.array_equal(commands_of(m.data for m in written), trial["commands"])


def test_lockstep_replay_of_a_namespaced_bag_outside_its_namespace_says_where(trial, ros_env):
    bag = _in_namespace(trial, "/arm1")
    out = run_replay(str(bag), "--lockstep", env=ros_env, timeout=30)
    assert out.returncode == 2, out.stdout + out.stderr
    assert ("no plant samples to replay in lockstep (none of /clock, /strain_gauges, /joint_states, "
            "/tip_position); the bag has /arm1/joint_states: run the replay in that namespace") in out.stderr
