"""Replay node: republish a recorded bag, on its recorded timing or in lockstep with a consumer.

Usage::

    flexarm-replay BAG [--rate R | --lockstep] [--topics /a /b ...] [--loop]
                       [--wait-timeout S] [--answer-timeout S] [--output OUT_BAG] [--reset]

(or the same as ROS parameters: ``--ros-args -p bag:=BAG -p rate:=R -p mode:=lockstep
-p topics:="[/a, /b]" -p loop:=true``; a command-line argument wins over a parameter).

Timed mode (default): every recorded message of the selected topics is published with its
recorded type, on its recorded (absolute) name, as the recorded CDR bytes (rclpy's
``Publisher.publish(bytes)`` publishes a serialized message as is), spaced by the recorded log
times divided by ``rate``.

Lockstep mode: the recorded plant samples (``plant/ground_truth`` if recorded,
``strain_gauges``, ``tip_position``, ``joint_states`` of one stamp, see :func:`lockstep_samples`,
each after a ``clock`` of its stamp, recorded or not) are published one at a time, and the next
one only after the consumer's command on ``effort_controller/commands`` arrived, so a fresh controller computes its own commands for the
recorded measurements.  These names are resolved in the replay's namespace: a bag recorded from
an arm in ``/arm1`` (topics ``/arm1/joint_states`` ...) is replayed in lockstep with ``--ros-args -r __ns:=/arm1``, against a
controller in ``/arm1`` (its ``controller/reset`` is ``/arm1/controller/reset``); no names are
mapped.  The recorded commands are not republished; the answers are compared with them at the
end (and written, with the samples, to ``--output`` if given).  Samples the recording left
unanswered (the one at ``run_duration``) get a short grace period instead of the answer
timeout.  An unanswered sample is republished every heartbeat period (the plant's; the
controller answers a stamp once).

Safety: a recorded message type is imported only from an installed interface package
(:func:`flexarm_payload.bag.message_class`: an allow-list from the ament index), and the bag's
files must lie in the bag directory; anything else is refused before an import.

Exit status: 0 done (or interrupted), 1 lockstep without a consumer, 2 bad arguments, a
refused message type or a missing / truncated / corrupt bag (one ``[replay] error: ...`` line
on stderr, no traceback).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Dict, Iterable, List, Optional, Sequence, Tuple

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from flexarm_sim.graph import (CLOCK, CONTROLLER_INPUTS, CONTROLLER_RESET, EFFORT_COMMANDS, JOINT_STATES,
                               PLANT_SAMPLE_TOPICS, PLANT_TOPIC_ORDER, REPLAY_NODE, STREAM, cdr_stamp_ns,
                               declare_settings, describe, init, stamp, subscription)
from flexarm_sim.parameter_table import Setting
from flexarm_sim.plant_settings import HEARTBEAT_PERIOD

from .bag import BagError, BagMessage, BagWriter, bag_info, message_class, read_bag

#: the plant's per-sample topics in the root namespace, in the order a lockstep replay publishes them
#: (a recorded plant/ground_truth too, after them: graph.PLANT_TOPIC_ORDER)
PLANT_TOPICS = tuple(topic.in_namespace() for topic in PLANT_SAMPLE_TOPICS)
#: message types whose CDR payload starts with a builtin_interfaces/Time (a header or the clock)
_STAMP_FIRST = frozenset({
    "rosgraph_msgs/msg/Clock", "std_msgs/msg/Header", "sensor_msgs/msg/JointState",
    "geometry_msgs/msg/PointStamped", "geometry_msgs/msg/PoseStamped",
    "geometry_msgs/msg/TwistStamped", "geometry_msgs/msg/WrenchStamped",
    "sensor_msgs/msg/Imu", "sensor_msgs/msg/Temperature"})
MODES = ("timed", "lockstep")
GRACE = 0.2  # s: wait for an answer the recording does not have
#: the replay's parameters (besides ``topics``); a command-line argument wins over a parameter
REPLAY_SETTINGS = (
    Setting("bag", "", "Bag directory or .mcap file.", read_only=True),
    Setting("rate", 1.0, "Speed factor of the timed replay.", 1e-6, 1e6, read_only=True),
    Setting("mode", "timed", "Replay mode.", choices=MODES, read_only=True),
    Setting("loop", False, "Replay again and again.", read_only=True),
    Setting("wait_timeout", 5.0, "Seconds to wait for matched subscribers.", 0.0, 3600.0, read_only=True),
    Setting("answer_timeout", 5.0, "Lockstep: seconds to wait for a command.", 1e-3, 3600.0, read_only=True),
    Setting("output", "", "Lockstep: bag to record into.", read_only=True),
)
_TOPICS_SETTING = Setting("topics", None, "Replay only these topics (default: all).", read_only=True)


# ----------------------------------------------------------------- pure helpers (no rclpy)


def message_stamp_ns(msg: BagMessage) -> int:
    """The header (or clock) stamp of a recorded message, read from its CDR bytes.

    Types without a leading stamp fall back to the log time.
    """
    if msg.msg_type not in _STAMP_FIRST:
        return msg.t_ns
    try:
        return cdr_stamp_ns(msg.data)
    except ValueError:
        raise BagError(None, f"{msg.topic} at log time {msg.t_ns}: not a CDR {msg.msg_type}") from None


def lockstep_samples(bag_path, topics: Iterable[str] = PLANT_TOPICS
                     ) -> List[Tuple[int, Dict[str, BagMessage]]]:
    """The recorded plant samples: ``[(t_ns, {topic: BagMessage})]`` sorted by stamp.

    Groups the messages of ``topics`` by their header/clock stamp; a stamp recorded twice on
    a topic (a heartbeat republish) keeps its first message, so a bag should hold one trial.
    Raises :class:`BagError` for a missing, unfinished, truncated or corrupt bag.
    """
    wanted = set(topics)
    groups: Dict[int, Dict[str, BagMessage]] = {}
    for msg in read_bag(bag_path):
        if msg.topic in wanted:
            groups.setdefault(message_stamp_ns(msg), {}).setdefault(msg.topic, msg)
    return sorted(groups.items())


def recorded_commands(bag_path, topic: str = EFFORT_COMMANDS.in_namespace()) -> List[BagMessage]:
    """The recorded commands (``/effort_controller/commands`` unless ``topic``) in log-time order."""
    return [m for m in read_bag(bag_path) if m.topic == topic]


def expected_answers(samples, commands: Sequence[BagMessage]) -> Dict[int, Optional[BagMessage]]:
    """stamp -> the recorded command answering it (None: the recording has no answer).

    If the commands were logged at the stamp of the sample they answer (as the flexarm
    recorder does), that decides; otherwise (e.g. receive-time log times) the k-th command
    answers the k-th sample, which is what a lockstep trial does.
    """
    stamps = [t for t, _ in samples]
    by_stamp = {}
    for c in commands:
        by_stamp.setdefault(c.t_ns, c)
    if commands and set(by_stamp) <= set(stamps) and len(by_stamp) == len(commands):
        return {t: by_stamp.get(t) for t in stamps}
    if not commands:  # nothing to go by: expect an answer to every sample
        return {t: None for t in stamps}
    return {t: (commands[k] if k < len(commands) else None) for k, t in enumerate(stamps)}


# ------------------------------------------------------------------------ arguments


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="flexarm-replay", description=(
        "Republish a recorded bag with its recorded timing (scaled by --rate), or in lockstep "
        "with a controller (--lockstep)."))
    p.add_argument("bag", nargs="?", help="bag directory or .mcap file (or -p bag:=...)")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--rate", type=float, help="speed factor of the timed replay (default 1.0)")
    mode.add_argument("--lockstep", action="store_true",
                      help="publish one plant sample per consumer command (and clock)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="replay only these topics")
    p.add_argument("--loop", action="store_true", default=None, help="replay again and again")
    p.add_argument("--wait-timeout", type=float, default=None,
                   help="seconds to wait for matched subscribers before the first publish (5)")
    p.add_argument("--answer-timeout", type=float, default=None,
                   help="lockstep: seconds to wait for the command answering a sample (5)")
    p.add_argument("--output", help="lockstep: write the samples and the answers to this bag")
    p.add_argument("--reset", action="store_true",
                   help="lockstep: call controller/reset before the first pass too "
                        "(it is always called between --loop passes)")
    return p


class _Config:
    def __init__(self, bag: str, mode: str, rate: float, topics: Optional[List[str]], loop: bool,
                 wait_timeout: float, answer_timeout: float, output: Optional[str], reset: bool):
        if not bag:
            raise ValueError("no bag given (positional BAG or -p bag:=...)")
        if mode not in MODES:
            raise ValueError(f"mode must be one of {MODES}, got {mode!r}")
        if not rate > 0 or rate != rate or rate == float("inf"):
            raise ValueError(f"rate must be a positive number, got {rate}")
        if wait_timeout < 0 or answer_timeout <= 0:
            raise ValueError("timeouts must be positive")
        if output and (mode != "lockstep" or loop):
            raise ValueError("--output is only for --lockstep without --loop")
        if output and (Path(output).exists() or Path(output + ".partial").exists()):
            raise ValueError(f"--output {output} exists")
        self.bag, self.mode, self.rate, self.topics, self.loop = bag, mode, rate, topics, loop
        self.wait_timeout, self.answer_timeout = wait_timeout, answer_timeout
        self.output, self.reset = output, reset


# ----------------------------------------------------------------------------- node


class _Stop(Exception):
    """Shutdown (SIGINT) during the replay."""


class ReplayNode(Node):
    def __init__(self, cli: argparse.Namespace):
        super().__init__(REPLAY_NODE)
        # lockstep names, resolved in the replay's namespace (a timed replay uses the recorded ones)
        namespace = self.get_namespace()
        self.plant_topics = tuple(topic.in_namespace(namespace) for topic in PLANT_TOPIC_ORDER)
        self.clock_topic = CLOCK.in_namespace(namespace)
        self.command_topic = EFFORT_COMMANDS.in_namespace(namespace)
        self.consumer_inputs = tuple(topic.in_namespace(namespace) for topic in CONTROLLER_INPUTS)
        declare_settings(self, REPLAY_SETTINGS)
        self.declare_parameter("topics", Parameter.Type.STRING_ARRAY,
                               describe(_TOPICS_SETTING, None))  # no default: every topic
        get = lambda name: self.get_parameter(name).value  # noqa: E731
        try:
            param_topics = get("topics")
        except rclpy.exceptions.ParameterUninitializedException:
            param_topics = None
        mode = "lockstep" if cli.lockstep else ("timed" if cli.rate is not None else get("mode"))
        pick = lambda a, b: b if a is None else a  # noqa: E731
        self.cfg = _Config(pick(cli.bag, get("bag")), mode, pick(cli.rate, get("rate")),
                           pick(cli.topics, param_topics or None), pick(cli.loop, get("loop")),
                           pick(cli.wait_timeout, get("wait_timeout")),
                           pick(cli.answer_timeout, get("answer_timeout")),
                           cli.output or get("output") or None, cli.reset)
        self.executor_ = SingleThreadedExecutor()
        self.executor_.add_node(self)
        self._load()

    # ------------------------------------------------------------------ loading
    def _load(self):
        cfg = self.cfg
        info = bag_info(cfg.bag)
        types = {name: t["type"] for name, t in info["topics"].items()}
        if cfg.topics:
            unknown = [t for t in cfg.topics if t not in types]
            if unknown:
                raise ValueError(f"topics not in the bag: {unknown} (it has {sorted(types)})")
        selected = set(cfg.topics or types)
        if cfg.mode == "lockstep":
            types.setdefault(self.clock_topic, CLOCK.type_name)
            selected = {t for t in self.plant_topics if t in types and t in selected} | {self.clock_topic}
        wanted = selected | ({self.command_topic} if cfg.mode == "lockstep" else set())
        try:  # before anything is read: only installed interface types, nothing else imported
            self.classes = {t: message_class(types[t]) for t in wanted if t in types}
        except (ImportError, AttributeError, ValueError) as exc:
            raise BagError(cfg.bag, f"a recorded message type is refused: {exc}") from None
        if cfg.mode == "lockstep":
            plant = [t for t in self.plant_topics if t in selected]
            self.samples = lockstep_samples(cfg.bag, plant)
            if not self.samples:
                optional = {topic.in_namespace(self.get_namespace()) for topic in PLANT_TOPIC_ORDER
                            if topic not in PLANT_SAMPLE_TOPICS}
                joints = JOINT_STATES.in_namespace(self.get_namespace())
                recorded = sorted(t for t in types if t.endswith(f"/{JOINT_STATES.name}") and t != joints)
                hint = (f"; the bag has {', '.join(recorded)}: run the replay in that namespace "
                        "(--ros-args -r __ns:=/...)" if recorded else "")
                raise BagError(cfg.bag, f"no plant samples to replay in lockstep (none of "
                                        f"{', '.join(t for t in self.plant_topics if t not in optional)}){hint}")
            commands = recorded_commands(cfg.bag, self.command_topic)
            self.expected = expected_answers(self.samples, commands)
            self.recorded = commands
            self.pub_topics = [self.clock_topic] + [t for t in plant if t != self.clock_topic]
            self.total = len(self.samples)
        else:
            self.messages = [m for m in read_bag(cfg.bag) if m.topic in selected]
            if not self.messages:
                raise BagError(cfg.bag, "no messages to replay on the selected topics")
            self.pub_topics = sorted({m.topic for m in self.messages})
            self.total = len(self.messages)
        self.types = types
        self.pubs = {t: self.create_publisher(self.classes[t], t, STREAM) for t in self.pub_topics}
        self.answers: List[bytes] = []
        if cfg.mode == "lockstep":
            self.sub_cmd = subscription(self, EFFORT_COMMANDS, lambda data: self.answers.append(bytes(data)),
                                        STREAM, raw=True)
        what = (f"{self.total} samples in lockstep" if cfg.mode == "lockstep"
                else f"{self.total} messages at rate {cfg.rate:g}")
        self.get_logger().info(f"replay ready: {cfg.bag}: {what} on {', '.join(self.pub_topics)}"
                               f"{' (loop)' if cfg.loop else ''}")

    # ----------------------------------------------------------------- helpers
    def _spin_for(self, seconds: float, until=None) -> bool:
        """Serve callbacks for ``seconds`` or until ``until()`` is true (returned)."""
        deadline = time.monotonic() + seconds
        while True:
            if not rclpy.ok():
                raise _Stop
            if until is not None and until():
                return True
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                return False
            if remaining > 0.002:
                self.executor_.spin_once(timeout_sec=remaining - 0.001)
            else:
                time.sleep(remaining)

    def _wait_for_matches(self) -> bool:
        """Wait (up to wait_timeout) for subscribers on the topics before the first publish.

        Timed: all published topics. Lockstep: the consumer's inputs (joint_states,
        strain_gauges) and a publisher on the command topic; the other topics are not waited
        for (a controller does not subscribe them).
        """
        timeout = self.cfg.wait_timeout
        deadline = time.monotonic() + timeout
        lockstep = self.cfg.mode == "lockstep"
        needed = [t for t in self.pubs if not lockstep or t in self.consumer_inputs] or list(self.pubs)
        while True:
            missing = [t for t in needed if self.pubs[t].get_subscription_count() == 0]
            no_consumer = lockstep and self.sub_cmd.get_publisher_count() == 0
            if not missing and not no_consumer:
                others = [t for t in self.pubs if t not in needed and self.pubs[t].get_subscription_count() == 0]
                self.get_logger().info(
                    f"matched subscribers on {', '.join(needed)}"
                    + (f" and a publisher on {self.command_topic}" if lockstep else "")
                    + (f" (none yet on {', '.join(others)})" if others else ""))
                return True
            if time.monotonic() >= deadline:
                if missing:
                    self.get_logger().warning(
                        f"no matched subscriber after {timeout:g} s on {', '.join(missing)}"
                        + ("" if no_consumer else "; publishing anyway"))
                if no_consumer:
                    self.get_logger().error(
                        f"no publisher on {self.command_topic} after {timeout:g} s: lockstep needs a "
                        "consumer (start a controller)")
                return not no_consumer
            self._spin_for(0.02)

    def _progress(self, done: int, last_pct: int, extra: str = "") -> int:
        pct = 100 * done // self.total
        if pct // 10 > last_pct // 10 or done == self.total:
            unit = "samples" if self.cfg.mode == "lockstep" else "messages"
            self.get_logger().info(f"published {done}/{self.total} {unit} ({pct}%){extra}")
            return pct
        return last_pct

    # ------------------------------------------------------------------ replay
    def run(self) -> int:
        if not self._wait_for_matches():
            return 1
        passes = 0
        while True:
            if self.cfg.mode == "lockstep":
                if (passes or self.cfg.reset) and not self._reset_consumer():
                    return 1
                self._lockstep_pass()
            else:
                self._timed_pass()
            passes += 1
            if not self.cfg.loop:
                return 0
            self.get_logger().info(f"pass {passes} done; looping")

    def _timed_pass(self):
        msgs, rate = self.messages, self.cfg.rate
        t0, start, last_pct = msgs[0].t_ns, time.monotonic(), -1
        for i, m in enumerate(msgs):
            self._spin_for(start + (m.t_ns - t0) * 1e-9 / rate - time.monotonic())
            self.pubs[m.topic].publish(m.data)
            last_pct = self._progress(i + 1, last_pct)
        self._spin_for(0.05)  # let the middleware hand the last messages out

    def _publish_sample(self, t_ns: int, sample: Dict[str, BagMessage]):
        for topic in self.pub_topics:
            if topic in sample:
                self.pubs[topic].publish(sample[topic].data)
            elif topic == self.clock_topic:
                self.pubs[topic].publish(CLOCK.msg_type(clock=stamp(t_ns)))

    def _lockstep_pass(self):
        from rclpy.serialization import deserialize_message
        cmd_cls = self.classes.get(self.command_topic)
        if cmd_cls is None:
            cmd_cls = EFFORT_COMMANDS.msg_type
        writer = None
        if self.cfg.output:
            writer = BagWriter(self.cfg.output, custom_data={"replayed_from": str(self.cfg.bag)})
            for topic in self.pub_topics + [self.command_topic]:
                writer.add_topic(topic, self.types.get(topic, EFFORT_COMMANDS.type_name))
        answered: List[Tuple[int, bytes]] = []
        missed, extra, last_pct = 0, 0, -1
        try:
            for k, (t_ns, sample) in enumerate(self.samples):
                expect = t_ns in self.expected and (self.expected[t_ns] is not None or not self.recorded)
                before = len(self.answers)
                self._publish_sample(t_ns, sample)
                if writer is not None:
                    for topic, m in sample.items():
                        writer.write_serialized(topic, m.data, t_ns)
                got = lambda: len(self.answers) > before  # noqa: E731
                deadline = time.monotonic() + (self.cfg.answer_timeout if expect else GRACE)
                while not got() and time.monotonic() < deadline:
                    left = deadline - time.monotonic()
                    beat = min(HEARTBEAT_PERIOD.default, left) if expect else left
                    if not self._spin_for(beat, got) and expect and time.monotonic() < deadline:
                        self._publish_sample(t_ns, sample)  # answered once per stamp: safe
                if len(self.answers) > before:
                    data = self.answers[before]
                    answered.append((t_ns, data))
                    if writer is not None:
                        writer.write_serialized(self.command_topic, data, t_ns)
                    if not expect:
                        extra += 1
                elif expect:
                    missed += 1
                    self.get_logger().warning(
                        f"no command for the sample at t={t_ns * 1e-9:.6f} s within "
                        f"{self.cfg.answer_timeout:g} s; going on")
                last_pct = self._progress(k + 1, last_pct, f", {len(answered)} answered")
        finally:
            if writer is not None:
                writer.close()
        del self.answers[:]
        diffs = []
        for t_ns, data in answered:
            rec = self.expected.get(t_ns)
            if rec is not None:
                a = deserialize_message(data, cmd_cls).data
                b = deserialize_message(rec.data, cmd_cls).data
                diffs.append(max((abs(x - y) for x, y in zip(a, b)), default=0.0)
                             if len(a) == len(b) else float("inf"))
        summary = (f"lockstep done: {len(self.samples)} samples, {len(answered)} answers "
                   f"({missed} missed, {extra} beyond the recording)")
        if diffs:
            summary += f"; vs the {len(diffs)} recorded commands: max |diff| = {max(diffs):.3g}"
        self.get_logger().info(summary + (f"; written to {self.cfg.output}" if writer else ""))

    def _reset_consumer(self) -> bool:
        from std_srvs.srv import Trigger
        client = self.create_client(Trigger, CONTROLLER_RESET)
        name = client.service_name  # resolved in the replay's namespace
        try:
            deadline = time.monotonic() + max(self.cfg.wait_timeout, 1.0)
            while not client.service_is_ready():
                if time.monotonic() > deadline:
                    self.get_logger().error(f"{name} is not available")
                    return False
                self._spin_for(0.05)
            future = client.call_async(Trigger.Request())
            deadline = time.monotonic() + self.cfg.answer_timeout
            while not future.done():
                if time.monotonic() > deadline:
                    self.get_logger().error(f"{name} did not answer")
                    return False
                self._spin_for(0.01)
            self.get_logger().info(f"{name}: {future.result().message}")
            return True
        finally:
            self.destroy_client(client)


def _error(text: str) -> int:
    print(f"[replay] error: {text}", file=sys.stderr, flush=True)
    return 2


def main(args=None) -> int:
    argv = list(sys.argv if args is None else args)
    cli = _parser().parse_args(rclpy.utilities.remove_ros_args(argv)[1:])
    note = init(argv)
    node = None
    try:
        try:
            node = ReplayNode(cli)
        except (ValueError, rclpy.exceptions.ParameterException,
                rclpy.exceptions.InvalidTopicNameException) as exc:  # BagError is a ValueError
            return _error(str(exc))
        if note:
            node.get_logger().info(note)
        return node.run()
    except BagError as exc:
        return _error(str(exc))
    except (KeyboardInterrupt, ExternalShutdownException, _Stop):
        if node is not None:
            print("[replay] interrupted", file=sys.stderr, flush=True)
        return 0
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()


if __name__ == "__main__":
    sys.exit(main())
