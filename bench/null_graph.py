"""The graph search's message pattern without its computation: the floor of ``search_graph_s``.

A null plant publishes the plant node's per-sample topics (graph.PLANT_SAMPLE_TOPICS: clock,
strain gauges, joint states, tip position), as CDR bytes of the demo arm's shapes, and answers
every command (taken in a thread of its own) with the next sample; a null controller takes the joint states in a thread of its
own and the strain gauges after them, and answers with the controller node's three topics (command, observer estimate,
diagnostics), as the controller node does; the search's own recorder (search_node.TrialRecorder,
in the benchmark process, not writing a bag) takes every trial topic (all but the clock). Same QoS, executors and
raw CDR as the nodes; no physics, no control law, no bag writing, no reset between trials. The
plant runs ``trials`` trials of ``steps`` lockstep round trips back to back and prints the wall
time of them (from its first sample after everything matched).

Run a role as ``python bench/null_graph.py plant|controller [trials steps]``;
:func:`message_floor` runs the three and returns the wall seconds.
"""

from __future__ import annotations

import sys
import threading
import time
from pathlib import Path

if __name__ == "__main__":  # run as a script: the repository root for `bench`
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from rclpy.node import Node  # noqa: E402

from flexarm_sim.cdr import Float64MultiArrayCodec, JointStateCodec, PointStampedCodec, encode_clock  # noqa: E402
from flexarm_sim.graph import (CLOCK, COMMAND_QUEUE, CONTROLLER_DIAGNOSTICS, CONTROLLER_INPUTS,  # noqa: E402
                               EFFORT_COMMANDS, JOINT_STATES, OBSERVER_ESTIMATE, PLANT_SAMPLE_TOPICS,
                               STRAIN_GAUGES, TIP_POSITION, TRIAL_TOPICS, TakenSubscription, TakingThread,
                               publisher, run_node, sender)

PERIOD_NS = 1_000_000
N_JOINTS, N_STRAIN, N_ESTIMATE = 2, 4, 2  # the demo arm (mlcc_table1, 2 modes per link) and controller (1 per link)
DIAGNOSTIC_ROWS = 6  # the controller node's DIAGNOSTIC_FIELDS
READY, DONE = "null graph ready", "null graph done:"


class NullGraphPlant(Node):
    """The plant node's per-sample publishing, no simulation; ``trials`` × ``steps`` round trips."""

    def __init__(self, trials: int, steps: int):
        super().__init__("null_plant")
        self.trials, self.steps = trials, steps
        self.pub = [publisher(self, topic) for topic in PLANT_SAMPLE_TOPICS]
        self.send = [sender(pub) for pub in self.pub]
        zeros = [0.0] * N_JOINTS
        joints = JointStateCodec([f"joint{i + 1}" for i in range(N_JOINTS)], N_JOINTS, N_JOINTS, N_JOINTS)
        strain = JointStateCodec([f"mode{i + 1}" for i in range(N_STRAIN)], N_STRAIN)
        tip = PointStampedCodec("base")
        self.encode = {CLOCK.name: encode_clock,
                       STRAIN_GAUGES.name: lambda t: strain.encode(t, [0.0] * N_STRAIN),
                       JOINT_STATES.name: lambda t: joints.encode(t, zeros, zeros, zeros),
                       TIP_POSITION.name: lambda t: tip.encode(t, 0.0, 0.0)}
        # the readers each topic waits for: the controller's inputs, the recorder's trial topics
        self.readers = {topic.name: (topic in CONTROLLER_INPUTS) + (topic in TRIAL_TOPICS)
                        for topic in PLANT_SAMPLE_TOPICS}
        self.step = self.done = 0
        self.start = None
        self.lock = threading.Lock()
        self.taker = TakingThread(self, EFFORT_COMMANDS, self._on_command, self.lock, COMMAND_QUEUE)
        self.timer = self.create_timer(0.1, self._start_when_matched)
        self.get_logger().info(READY)

    def destroy_node(self):
        self.taker.stop()
        super().destroy_node()

    def _start_when_matched(self):
        with self.lock:
            self._start_if_matched()

    def _start_if_matched(self):
        if all(pub.get_subscription_count() >= self.readers[pub.topic_name.lstrip("/")] for pub in self.pub) \
                and self.taker.subscription.get_publisher_count() >= 1:
            self.timer.cancel()
            time.sleep(1.0)  # let the matching settle on the readers' side too
            self.start = time.perf_counter()
            self._publish()

    def _publish(self):
        t_ns = self.step * PERIOD_NS
        for topic, send in zip(PLANT_SAMPLE_TOPICS, self.send):
            send(self.encode[topic.name](t_ns))

    def _on_command(self, _data: bytes, _sent_ns: int):
        if self.start is None:
            return
        self.step += 1
        if self.step == self.steps:
            self.step, self.done = 0, self.done + 1
            if self.done == self.trials:
                seconds = time.perf_counter() - self.start
                self.get_logger().info(f"{DONE} {self.trials * self.steps} round trips in {seconds:.6f} s")
                self.start = None
                return
        self._publish()


class NullGraphController(Node):
    """The controller node's message handling, no control law: every sample answered once."""

    def __init__(self):
        super().__init__("null_controller")
        self.strain = TakenSubscription(self, STRAIN_GAUGES)
        self.send = [sender(publisher(self, topic)) for topic in (EFFORT_COMMANDS, OBSERVER_ESTIMATE, CONTROLLER_DIAGNOSTICS)]
        command = Float64MultiArrayCodec(N_JOINTS)
        estimate = JointStateCodec([f"mode{i + 1}" for i in range(N_ESTIMATE)], N_ESTIMATE, N_ESTIMATE)
        diagnostics = Float64MultiArrayCodec(1 + DIAGNOSTIC_ROWS * N_JOINTS)
        self.messages = (command.encode([0.0] * N_JOINTS), estimate.encode(0, [0.0] * N_ESTIMATE, [0.0] * N_ESTIMATE),
                         diagnostics.encode([0.0] * (1 + DIAGNOSTIC_ROWS * N_JOINTS)))
        self.taker = TakingThread(self, JOINT_STATES, self._on_joints, threading.Lock())
        self.get_logger().info(READY)

    def _on_joints(self, _data: bytes, _sent_ns: int):
        if self.strain.take() is None:
            self.strain.wait(50_000_000)
            self.strain.take()
        for send, message in zip(self.send, self.messages):
            send(message)

    def destroy_node(self):
        self.taker.stop()
        self.strain.destroy()
        super().destroy_node()


def message_floor(trials: int, steps: int, budget: float = 300.0) -> float:
    """Wall s of ``trials`` × ``steps`` lockstep round trips of the null graph (module docstring)."""
    import re
    import tempfile

    from bench.bench_plant import Deadline, Proc, RosClient
    from flexarm_payload.search_node import TrialRecorder

    deadline = Deadline(budget)
    script = [sys.executable, str(Path(__file__).resolve())]
    with tempfile.TemporaryDirectory(prefix="flexarm-bench-") as logs, \
            Proc([*script, "controller"], logs, READY, deadline) as controller:
        controller.wait_ready()
        ros = RosClient("bench_null_search", (), lambda node: None)
        recorder = TrialRecorder(ros.node)
        try:
            with Proc([*script, "plant", str(trials), str(steps)], logs, READY, deadline) as plant:
                plant.wait_ready()
                while (found := re.search(rf"{DONE} \d+ round trips in ([0-9.]+) s", plant.log_path.read_text())) \
                        is None:
                    if plant.proc.poll() is not None:
                        raise RuntimeError(f"the null plant exited: {plant.log_path.read_text()[-2000:]}")
                    deadline.check("the null graph's trials")
                    time.sleep(0.1)
                recorder.raise_failure()
                return float(found.group(1))
        finally:
            recorder.close()
            ros.close()


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    role, rest = argv[0], argv[1:]
    numbers = [int(a) for a in rest if a.isdigit()]
    if role == "plant":
        raise SystemExit(run_node(lambda: NullGraphPlant(*numbers[:2]), rest))
    raise SystemExit(run_node(NullGraphController, rest))


if __name__ == "__main__":
    main()
