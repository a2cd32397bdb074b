"""Payload-search node: the MLCC search through the running plant and controller.

For each candidate payload it sets ``payload_mass`` on the plant (and
``payload_estimate`` on the controller when it follows), resets controller
then plant, records every topic of the lockstep trial to a bag (rosbag2 MCAP
layout) until the controller's ``run_duration`` is reached, judges the trial
and writes ``results.json`` / ``trials.csv``. The search itself
(:func:`flexarm_payload.search.run_search`) is the one the in-process
``flexarm-mlcc`` uses. The plant and controller it drives are named by its
``plant_node`` / ``controller_node`` parameters, relative to its namespace, so each
of several namespaced arms has a search of its own. SIGINT or SIGTERM stops it with
status 130: finished trials and results are kept, the unfinished bag is left as
``.partial``, and a re-run resumes.
"""

from __future__ import annotations

import shutil
import sys
from contextlib import ExitStack
import threading
import time
from pathlib import Path

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterType
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter, parameter_value_to_python
from rclpy.parameter_client import AsyncParameterClient
from std_srvs.srv import Trigger

from flexarm_control.settings import SETTINGS as CONTROLLER_SETTINGS
from flexarm_sim.cdr import (Float64MultiArrayCodec, JointStateCodec, PointStampedCodec,
                             decode_float64_multi_array)
from flexarm_sim.graph import (CONTROLLER_DIAGNOSTICS, EFFORT_COMMANDS, GROUND_TRUTH, JOINT_STATES,
                               OPTIONAL_TRIAL_TOPICS, PAYLOAD_ESTIMATE, PLANT_OPTIONAL_TOPICS, PLANT_SAMPLE_TOPICS,
                               RESET, RESET_SETTLE, SEARCH_NODE, STREAM, TIP_POSITION, TRIAL_TOPICS, LockstepGate,
                               cdr_stamp_ns, create_node, declare_settings, init, make_executor, service_name,
                               spin, subscription)

from .bag import DEFAULT_REORDER_DEPTH, BagWriter, is_finished
from .search import SearchConfig, run_search, trial_verdict
from .search_settings import CONFIG_SETTINGS, PLANT_CONFIG_SETTINGS, SEARCH_SETTINGS, validate_search_settings


#: before the first trial, a plant still at t = 0 after this many s is reset with its controller
#: (SearchNode.settle)
START_KICK = 3.0


def _expected_count(topic, n: int, optional=()) -> int:
    """Messages of ``topic`` in an n-step trial: n + 1 plant samples, n answers (none on the
    ``optional`` topics the controller does not publish in this trial)."""
    if topic in OPTIONAL_TRIAL_TOPICS and topic not in optional:
        return 0
    return n + 1 if topic in PLANT_SAMPLE_TOPICS or topic in PLANT_OPTIONAL_TOPICS else n


def _never_called(_msg):
    """The callback of the recorder's subscriptions: no executor spins their node."""


class TrialRecorder:
    """Raw subscriptions to every trial topic; writes them to the current bag.

    Log time = the simulated time of the sample a message belongs to: the header stamp of
    stamped messages; for commands the sample they answer (the k-th command of a
    trial answers the sample at k control periods); for diagnostics their data[0], the sample
    time. A stamped topic is recorded from its sample at t = 0 on and each stamp once, so
    neither a sample of the previous trial nor a heartbeat republish of an unanswered sample
    (the plant's ``heartbeat_period``, when the controller lags) enters the bag; nor does any
    message *sent* before the trial started (DDS source timestamp, LockstepGate.sent_before):
    commands sent before the trial (the plant and controller's own start-up trial) were seen to
    reach this node seconds late, and would shift the k-th rule. A trial whose messages do not
    match its steps is refused (:meth:`check`), never written as a wrong bag.

    The subscriptions live on a node of their own that no executor spins: a thread of the
    recorder takes their messages directly, with their message info (the events executor
    does not hand that out, and the single-threaded executor's per-message cost made the
    recorder the graph search's largest CPU load).
    """

    #: the recorder's thread waits at most this long (ns) for a message before it looks at close()
    WAIT_NS = 100_000_000
    #: after a message woke it, the thread lets this many s of messages gather before it takes them
    #: all: a few samples per wake-up instead of one per message (less CPU taken from the loop)
    GATHER = 0.002

    def __init__(self, node: Node):
        self._lock = threading.Lock()
        self._writer = None
        self.period_ns = None
        self.optional = ()  # the OPTIONAL_TRIAL_TOPICS of the trial being recorded
        self.messages = {topic.name: [] for topic in TRIAL_TOPICS}
        self._trial = {}  # per stamped topic: the lockstep gate of the trial being recorded
        self._started = LockstepGate()  # its reset: when the trial being recorded started
        self.latest_joint_stamp = None  # of the latest joint_states message, recording or not
        self.bag_names = {topic.name: topic.in_namespace(node.get_namespace()) for topic in TRIAL_TOPICS}
        self._node = Node(f"{node.get_name()}_recorder", namespace=node.get_namespace(), context=node.context)
        self.subscriptions = [subscription(self._node, topic, _never_called, STREAM, raw=True)
                              for topic in TRIAL_TOPICS]
        self.failure = None  # what stopped the recorder's thread, if anything did
        self._closing = self._close_failure = None  # the thread closing the last trial's bag, its error
        self._stopped = None  # the writer of a trial stopped with close=False, until close_bag()
        self._running = True
        self._thread = threading.Thread(target=self._take_messages, name="recorder", daemon=True)
        self._thread.start()

    def _take_messages(self):
        """Take every message of every trial topic, until :meth:`close`: wait (in rcl, GIL released)
        until one arrives, let more gather, then take one message of each topic in turn until none
        is left, so that a recorder lagging the lockstep loop still takes the topics' messages
        about in log-time order (the bag writer reorders a bounded number)."""
        context = self._node.context
        try:
            with ExitStack() as stack:
                handles = [sub.handle for sub in self.subscriptions]
                for handle in (*handles, context.handle):
                    stack.enter_context(handle)
                wait_set = _rclpy.WaitSet(len(handles), 0, 0, 0, 0, 0, context.handle)
                pairs = [(topic, handle, sub.msg_type)
                         for topic, handle, sub in zip(TRIAL_TOPICS, handles, self.subscriptions)]
                while self._running:
                    wait_set.clear_entities()
                    for handle in handles:
                        wait_set.add_subscription(handle)
                    wait_set.wait(self.WAIT_NS)
                    if not wait_set.get_ready_entities("subscription"):
                        continue
                    time.sleep(self.GATHER)
                    took = True
                    while took and self._running:
                        took = False
                        for topic, handle, msg_type in pairs:
                            if (taken := handle.take_message(msg_type, True)) is not None:
                                self._on_message(topic, taken[0], taken[1]["source_timestamp"])
                                took = True
        except Exception as exc:  # noqa: BLE001 - kept for the trial to report (raise_failure)
            if self._running and rclpy.ok():  # else: the context was shut down under the thread
                self.failure = exc

    def raise_failure(self) -> None:
        """RuntimeError if the recorder's thread stopped with an error."""
        if self.failure is not None:
            raise RuntimeError(f"the recorder stopped: {self.failure!r}")

    def close(self) -> None:
        """Stop taking messages, wait for the last bag to be closed, destroy the recorder's node."""
        self._running = False
        self._thread.join(timeout=5)
        if self._closing is not None:
            self._closing.join()
        self._node.destroy_node()

    def publisher_counts(self) -> dict:
        return {sub.topic_name: sub.get_publisher_count() for sub in self.subscriptions}

    def matched(self) -> bool:
        """Every trial topic has a publisher matched with this recorder."""
        return all(self.publisher_counts().values())

    def _on_message(self, topic, data: bytes, sent_ns: int):
        t_ns = cdr_stamp_ns(data) if topic.stamped else None
        if topic is JOINT_STATES:
            self.latest_joint_stamp = t_ns
        with self._lock:
            if self._writer is None or self._started.sent_before(sent_ns):
                return  # not recording, or sent before this trial
            if topic in PLANT_OPTIONAL_TOPICS and topic not in self.optional:
                return  # not a topic of this trial's bag
            if topic.stamped:
                if not self._trial[topic.name].accept(t_ns):
                    return  # before the trial's t = 0, or a heartbeat republish
            elif topic is EFFORT_COMMANDS:
                t_ns = len(self.messages[topic.name]) * self.period_ns  # the sample it answers
            else:  # diagnostics, payload estimate: data[0] is the sample time (s)
                t_ns = round(decode_float64_multi_array(data)[0] * 1e9)
            self.messages[topic.name].append((t_ns, data))
            self._writer.write_serialized(self.bag_names[topic.name], data, t_ns)

    def start(self, bag_path: Path, custom_data: dict, period_ns: int, optional=(), n_steps: int | None = None):
        """Record a new trial to ``bag_path``; ``optional``: the OPTIONAL_TRIAL_TOPICS it has. With
        ``n_steps``, the bag writer holds the whole trial and writes it in log-time order when the
        bag is closed (in the background, :meth:`stop`), so that a topic whose messages DDS delivers
        seconds late (a reliable repair under heavy load) still goes in; else its reorder buffer
        holds DEFAULT_REORDER_DEPTH messages."""
        depth = DEFAULT_REORDER_DEPTH if n_steps is None else sum(
            _expected_count(topic, n_steps, optional) for topic in TRIAL_TOPICS)
        writer = BagWriter(bag_path, overwrite=True, custom_data=custom_data, reorder_depth=depth)
        for topic in TRIAL_TOPICS:
            if topic in PLANT_OPTIONAL_TOPICS and topic not in optional:
                continue  # a bag of a plant without it has no such channel
            writer.add_topic(self.bag_names[topic.name], topic.type_name, "reliable")
        with self._lock:
            self.messages = {topic.name: [] for topic in TRIAL_TOPICS}
            self._trial = {topic.name: LockstepGate() for topic in TRIAL_TOPICS if topic.stamped}
            self.period_ns = period_ns
            self.optional = tuple(optional)
            self._started.reset()
            self._writer = writer

    def total(self) -> int:
        with self._lock:
            return sum(len(m) for m in self.messages.values())

    def counts(self) -> dict:
        with self._lock:
            return {name: len(m) for name, m in self.messages.items()}

    def complete(self, n: int) -> bool:
        """All messages of an n-step trial arrived (n + 1 samples, n answers)."""
        with self._lock:
            return all(len(self.messages[topic.name]) >= _expected_count(topic, n, self.optional)
                       for topic in TRIAL_TOPICS)

    def check(self, n: int) -> None:
        """RuntimeError unless an n-step trial has exactly n + 1 samples and n answers per topic
        (more answers than samples: commands of another trial were counted in)."""
        counts = self.counts()
        wrong = {topic.name: counts[topic.name] for topic in TRIAL_TOPICS
                 if counts[topic.name] != _expected_count(topic, n, self.optional)}
        if wrong:
            raise RuntimeError(f"the trial's messages do not match its {n} steps: {wrong}")

    def stop(self, close: bool = True):
        """Stop recording and return the trial's messages. The bag is closed in the background
        (the writer's held messages go to the file while the next trial runs); :meth:`finish`
        waits for it, and the next stop() does. With ``close=False`` the closing starts at
        :meth:`close_bag`: a caller that works on the messages first (the verdict) then does not
        share the process's interpreter lock with the writing."""
        with self._lock:
            writer, self._writer = self._writer, None
        self.finish()
        self._stopped = writer
        if close:
            self.close_bag()
        return self.messages

    def close_bag(self) -> None:
        """Start closing the stopped trial's bag in the background (see :meth:`stop`)."""
        writer, self._stopped = self._stopped, None
        if writer is not None:
            self._closing = threading.Thread(target=self._close_bag, args=(writer,), name="bag-close", daemon=True)
            self._closing.start()

    def _close_bag(self, writer):
        try:
            writer.close()
        except Exception as exc:  # noqa: BLE001 - raised by finish(); the bag stays .partial
            self._close_failure = exc

    def finish(self) -> None:
        """Wait until the last stopped trial's bag is closed; RuntimeError if closing it failed
        (the bag is then left as ``.partial``)."""
        self.close_bag()
        if self._closing is not None:
            self._closing.join()
            self._closing = None
        failure, self._close_failure = self._close_failure, None
        if failure is not None:
            raise RuntimeError(f"closing a trial's bag failed: {failure!r}") from failure

    def abort(self):
        with self._lock:
            writer, self._writer = self._writer, None
        if writer is not None:
            writer.abort()


class SearchNode(Node):
    """The MLCC search driving the plant and controller nodes, one recorded trial per payload.

    The nodes it drives are its ``plant_node`` and ``controller_node`` parameters, relative to
    its namespace; their parameters are read and set through rclpy's AsyncParameterClient.
    """

    def __init__(self):
        super().__init__(SEARCH_NODE)
        values = validate_search_settings(declare_settings(self, SEARCH_SETTINGS))
        self.output_dir = Path(values["output_dir"])  # read-only: read once
        self.plant, self.controller = values["plant_node"], values["controller_node"]
        self.recorder = TrialRecorder(self)
        self.period_ns = None  # from the plant, in configure()
        self.plant_ground_truth = False  # whether the plant publishes plant/ground_truth (configure())
        # clients made once, here: the search runs in the main thread while the executor spins
        self.parameter_clients = {node: AsyncParameterClient(self, node) for node in (self.plant, self.controller)}
        self.reset_clients = {node: self.create_client(Trigger, service_name(node, RESET))
                              for node in (self.plant, self.controller)}

    def value(self, name):
        return self.get_parameter(name).value

    # ---------------------------------------------------------- services
    @staticmethod
    def _ready_within(ready, timeout: float, poll: float = 0.01) -> bool:
        """Whether ``ready()`` comes true within ``timeout`` s, asked every ``poll`` s (rclpy's
        wait_for_service asks every 0.25 s: each wait at start-up cost up to that much)."""
        deadline = time.monotonic() + timeout
        while not ready():
            if time.monotonic() > deadline:
                return False
            time.sleep(poll)
        return True

    def _result(self, future, what: str, timeout: float = 30.0):
        if not self._ready_within(future.done, timeout, poll=0.001):
            raise RuntimeError(f"{what} did not answer within {timeout} s")
        return future.result()

    def _parameter_client(self, node: str, timeout: float = 30.0) -> AsyncParameterClient:
        client = self.parameter_clients[node]
        if not self._ready_within(client.services_are_ready, timeout):
            raise RuntimeError(f"the parameter services of {node} are not available (is the node running?)")
        return client

    def remote_parameters(self, wanted: dict) -> dict:
        """Per node of ``wanted`` (node name → parameter names) the values of those parameters it
        has. The requests go out together once every node's services are there, so the nodes'
        discovery and answers overlap (a new process waits up to seconds for either)."""
        clients = {node: self._parameter_client(node) for node in wanted}
        futures = {node: clients[node].get_parameters(list(names)) for node, names in wanted.items()}
        values = {}
        for node, names in wanted.items():
            reply = self._result(futures[node], f"{node}/get_parameters")
            values[node] = {name: parameter_value_to_python(value) for name, value in zip(names, reply.values)
                            if value.type != ParameterType.PARAMETER_NOT_SET}  # not set: the node has no such parameter
        return values

    def set_remote(self, wanted: dict) -> None:
        """Set parameters of several nodes (node name → {parameter name: value}); the requests
        go out together, so the nodes check and apply them at the same time (the controller
        builds its new controller then); ValueError naming the first value refused."""
        futures = {node: self._parameter_client(node).set_parameters(
            [Parameter(name, value=float(value)) for name, value in values.items()])
            for node, values in wanted.items()}
        for node, future in futures.items():
            results = self._result(future, f"{node}/set_parameters").results
            for (name, value), result in zip(wanted[node].items(), results):
                if not result.successful:
                    raise ValueError(f"{node} refused {name}={value}: {result.reason}")

    def reset(self, node: str):
        client, name = self.reset_clients[node], service_name(node, RESET)
        if not self._ready_within(client.service_is_ready, 30.0):
            raise RuntimeError(f"service {name} is not available (is the node running?)")
        reply = self._result(client.call_async(Trigger.Request()), name)
        if not reply.success:
            raise RuntimeError(f"{name} failed: {reply.message}")

    # ------------------------------------------------------------ search
    def configure(self) -> SearchConfig:
        """SearchConfig from this node's parameters and the running plant's and controller's."""
        remote = self.remote_parameters({self.plant: [*PLANT_CONFIG_SETTINGS, "mode", "ground_truth"],
                                         self.controller: [s.name for s in CONTROLLER_SETTINGS]})
        plant, controller = remote[self.plant], remote[self.controller]
        if plant.get("mode") != "lockstep":
            raise ValueError("the search needs the plant in lockstep mode")
        controller.pop("control_period", None)
        self.period_ns = int(round(plant["control_period"] * 1e9))
        self.plant_ground_truth = bool(plant.get("ground_truth", False))
        values = {name: plant[name] for name in PLANT_CONFIG_SETTINGS}
        values.update({name: self.value(name) for name in CONFIG_SETTINGS})
        return SearchConfig(controller=controller, **values)

    def graph_trial(self, config: SearchConfig, payload: float, index: int):
        """One closed-loop trial through the graph: (verdict, bag path or None)."""
        bag_path = self.output_dir / "trials" / f"trial_{index:03d}_{payload:.4f}kg"
        wanted = {self.plant: {"payload_mass": payload}}
        if config.controller_follows_payload:
            wanted[self.controller] = {"payload_estimate": config.controller_settings(payload)["payload_estimate"]}
        self.set_remote(wanted)
        self.reset(self.controller)  # from now on it answers only a new trial's sample at t = 0 ...
        time.sleep(RESET_SETTLE)  # ... and the commands it sent before have reached the plant
        n = int(round(config.duration * 1e9 / self.period_ns))
        optional = (((PAYLOAD_ESTIMATE,) if config.controller["identification.enabled"] else ())
                    + ((GROUND_TRUTH,) if self.plant_ground_truth else ()))
        self.recorder.start(bag_path, {"payload_kg": repr(payload), "trial_index": str(index),
                                       "config_digest": config.digest()}, self.period_ns, optional, n)
        try:
            self.reset(self.plant)
            deadline = time.monotonic() + self.value("trial_timeout")
            seen, last_change = -1, time.monotonic()
            while not self.recorder.complete(n):
                self.recorder.raise_failure()
                now, total = time.monotonic(), self.recorder.total()
                if total != seen:
                    seen, last_change = total, now
                if now > deadline or now - last_change > 10.0:
                    raise RuntimeError(f"trial {index} (payload {payload} kg) stalled with "
                                       f"{self.recorder.counts()} of {n + 1} samples")
                time.sleep(0.005)
            self.recorder.check(n)
            messages = self.recorder.stop(close=False)
        except BaseException:
            self.recorder.abort()  # leaves <bag>.partial, never mistaken for a finished bag
            raise
        try:
            verdict = self._verdict(config, payload, messages, n)
        finally:
            self.recorder.close_bag()
        if not self.value("record_bags"):
            self.recorder.finish()
            shutil.rmtree(bag_path, ignore_errors=True)
        return verdict, (str(bag_path) if self.value("record_bags") else None)

    def _verdict(self, config, payload, messages, n):
        stamps = np.arange(n + 1, dtype=np.int64) * self.period_ns
        _, _, qd, effort = _samples(messages[JOINT_STATES.name], stamps, JointStateCodec.decode_many)
        _, tip = _samples(messages[TIP_POSITION.name], stamps, PointStampedCodec.decode_many)
        diag = Float64MultiArrayCodec.decode_many([d for _, d in messages[CONTROLLER_DIAGNOSTICS.name]])
        diag = diag[np.argsort(diag[:, 0], kind="stable")]  # data[0]: the sample time
        if not np.array_equal(np.rint(diag[:, 0] * 1e9 / self.period_ns), np.arange(n)):
            raise RuntimeError(f"the trial's diagnostics do not answer its samples 0 .. {n - 1}")
        nj = qd.shape[1]
        if messages[GROUND_TRUTH.name]:  # the joint rates themselves (joint_states: the encoders' hub rates)
            qd = _samples(messages[GROUND_TRUTH.name], stamps, JointStateCodec.decode_many)[2][:, :nj]
        t = np.arange(n) * self.period_ns * 1e-9
        # the torque applied over [t_k, t_k+1) is in the sample at t_k+1
        return trial_verdict(config, payload, t, tip[:n, :2], diag[:, 1 + nj:1 + 2 * nj], effort[1:], qd[:n])

    def settle(self, timeout: float = 60.0):
        """Before the first trial: wait until every trial topic has a publisher matched with the
        recorder and the plant is past t = 0. Plant and controller start a trial by themselves
        at start-up (the plant republishes its unanswered sample at t = 0 every heartbeat, and a
        controller waiting for t = 0 answers it); it may go on: our trial's resets end it, and
        its messages, sent before them, count in neither node nor the recorder
        (LockstepGate.sent_before). A plant still at t = 0 (its controller not yet answering)
        would republish that sample after our controller reset: answered then, it would make
        the trial's own sample 0 "answered already".

        The start-up trial can stall at t = 0: when the controller's command publisher had not
        yet matched the plant's subscription as it answered (discovery goes on in each direction
        on its own), the command is lost and the sample stays answered. A plant still at t = 0
        after START_KICK s is therefore reset with its controller (as a trial starts), until it
        goes on."""
        deadline = time.monotonic() + timeout
        while not self.recorder.matched():  # discovery: what is sent now reaches the recorder
            if time.monotonic() > deadline:
                raise RuntimeError(f"no publisher on some trial topic after {timeout} s "
                                   f"(publishers per topic: {self.recorder.publisher_counts()})")
            time.sleep(0.01)
        kick = time.monotonic() + START_KICK
        while self.recorder.latest_joint_stamp in (None, 0):
            if time.monotonic() > deadline:
                raise RuntimeError(f"the plant's sample at t = 0 was not answered within {timeout} s "
                                   "(is the controller running?)")
            if time.monotonic() > kick:
                self.get_logger().info(f"the plant is still at t = 0 after {START_KICK} s: resetting it "
                                       "and the controller")
                try:
                    self.reset(self.controller)
                    time.sleep(RESET_SETTLE)
                    self.reset(self.plant)
                except RuntimeError as exc:  # a node still busy (e.g. compiling at its first sample)
                    self.get_logger().info(f"{exc}; waiting on")
                kick = time.monotonic() + START_KICK
            time.sleep(0.01)

    def run(self) -> dict:
        config = self.configure()
        self.settle()
        self.get_logger().info(f"search ready: arm {config.arm!r}, R_p {config.accuracy_bound} m, "
                               f"payloads [{config.payload_min}, {config.payload_max}] kg, "
                               f"output {self.output_dir}")
        summary = run_search(config, self.output_dir, closed_loop_trial=lambda m, i: self.graph_trial(config, m, i),
                             bag_ok=is_finished, log=self.get_logger().info)
        self.recorder.finish()  # the last trial's bag
        return summary


def _samples(pairs, stamps: np.ndarray, decode_many) -> tuple:
    """``decode_many`` of a stamped topic's (stamp, CDR bytes) pairs in stamp order; RuntimeError
    unless their stamps are ``stamps``."""
    pairs = sorted(pairs, key=lambda pair: pair[0])
    got = [t for t, _ in pairs]
    if got != stamps.tolist():
        missing = sorted(set(stamps.tolist()) - set(got))
        raise RuntimeError(f"trial lost samples at {missing[:5]} ns" if missing else
                           f"the trial's samples are not stamped 0 .. {len(stamps) - 1} periods")
    return decode_many([data for _, data in pairs])


def main(args=None):
    note = init(args)
    node = create_node(SearchNode, note)
    if node is None:
        rclpy.try_shutdown()
        raise SystemExit(2)
    executor = make_executor()  # services and parameter calls only: the recorder takes its own messages
    executor.add_node(node)
    spinner = threading.Thread(target=spin, args=(executor,), daemon=True)
    spinner.start()
    status = 0
    try:
        summary = node.run()
        print(f"open-loop MLCC:   {summary['mlcc_open_loop_kg']} kg "
              f"(binding: {summary['binding_constraint_open_loop']})", flush=True)
        print(f"closed-loop MLCC: {summary['mlcc_closed_loop_kg']} kg "
              f"(binding: {summary['binding_constraint_closed_loop']})", flush=True)
    except (ValueError, RuntimeError) as exc:
        node.get_logger().error(str(exc))
        status = 2
    except (KeyboardInterrupt, ExternalShutdownException):  # SIGINT, SIGTERM (graph.init)
        print("search interrupted: finished trials and results are kept", file=sys.stderr, flush=True)
        status = 130
    finally:
        node.recorder.close()
        rclpy.try_shutdown()  # wakes the executor: the spinner returns before the node goes
        spinner.join(timeout=5)
        node.destroy_node()
    raise SystemExit(status)


if __name__ == "__main__":
    main()
