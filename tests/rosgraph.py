"""Test helpers: node processes and an in-test probe node talking real DDS."""

from __future__ import annotations

import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import rclpy
from rclpy.exceptions import InvalidHandle
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from std_srvs.srv import Trigger
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from flexarm_sim.graph import (CONTROLLER_RESET, JOINT_STATES, PLANT_RESET, RESET_SETTLE, STREAM, LockstepGate,
                               Topic, stamp_ns, subscription)

BIN = Path(sys.executable).parent
#: s a node may take to log that it is ready: on a fresh clone its first start compiles its
#: per-sample kernels (numba) for its arm's shape, about a minute in this VM's slow phases
START_TIMEOUT = 180


class NodeProcess:
    """A node started as its own process; waits for a line in its log; SIGINT on exit."""

    def __init__(self, script: str, *args: str, env: dict, log_dir: Path, ready: str | None = "ready"):
        self.log_path = Path(log_dir) / f"{script}-{time.monotonic_ns()}.log"
        self.cmd = [str(BIN / script), *args]
        self.env, self.ready = env, ready
        self.proc = None

    def __enter__(self) -> "NodeProcess":
        self._log = open(self.log_path, "w")
        self.proc = subprocess.Popen(self.cmd, env=self.env, stdout=self._log, stderr=subprocess.STDOUT)
        try:
            if self.ready:
                self.wait_for_log(self.ready, timeout=START_TIMEOUT)
        except BaseException:  # a node that did not come up in time is stopped, never left running
            self.__exit__(None, None, None)  # (on the test's domain, it would answer later tests)
            raise
        return self

    def log(self) -> str:
        return self.log_path.read_text()

    def wait_for_log(self, text: str, timeout: float = 10.0) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if text in self.log():
                return
            if self.proc.poll() is not None:
                raise AssertionError(f"{self.cmd} exited with {self.proc.returncode}:\n{self.log()}")
            time.sleep(0.05)
        raise AssertionError(f"{self.cmd}: no {text!r} in the log after {timeout} s:\n{self.log()}")

    def alive(self) -> bool:
        return self.proc.poll() is None

    def __exit__(self, *exc):
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()


def run_to_exit(script: str, *args: str, env: dict, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / script), *args], env=env, capture_output=True, text=True, timeout=timeout)


class Probe:
    """An rclpy node in the test process, spun in a background thread."""

    def __init__(self, name: str = "probe"):
        if not rclpy.ok():
            rclpy.init()
        self.node = Node(name)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.messages: dict[str, list] = {}
        self._since_ns = 0  # messages sent before this (DDS source time) are not kept: clear()
        self._lock = threading.Lock()
        self._stop = False
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop and rclpy.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except InvalidHandle:
                # an entity the test thread destroyed while the executor built its wait set
                # from a snapshot that still held it: the next spin builds it without
                continue

    def subscribe(self, topic: Topic, qos=STREAM) -> None:
        """Keep every message on ``topic`` in ``messages[topic.name]``."""
        self.messages[topic.name] = []

        def store(msg, info, name=topic.name):
            with self._lock:
                if info["source_timestamp"] >= self._since_ns:
                    self.messages[name].append(msg)
        subscription(self.node, topic, store, qos)

    def clear(self) -> None:
        """Forget every message, and every message sent before now that is still on its way
        (under load DDS delivers a previous trial's last commands late)."""
        with self._lock:
            self._since_ns = time.time_ns()
            for msgs in self.messages.values():
                msgs.clear()

    def count(self, topic: str) -> int:
        with self._lock:
            return len(self.messages[topic])

    def latest(self, topic: str):
        with self._lock:
            return self.messages[topic][-1]

    def wait_until(self, predicate, timeout: float = 10.0, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self._lock:
                if predicate():
                    return
            time.sleep(0.002)
        raise AssertionError(f"timed out after {timeout} s waiting for {what}")

    def wait_for_subscribers(self, publisher, timeout: float = 10.0) -> None:
        self.wait_until(lambda: publisher.get_subscription_count() > 0, timeout, "a matched subscriber")

    def call(self, srv_type, name: str, request, timeout: float = 10.0):
        client = self.node.create_client(srv_type, name)
        if not client.wait_for_service(timeout_sec=timeout):
            raise AssertionError(f"service {name} not available")
        future = client.call_async(request)
        deadline = time.monotonic() + timeout
        while not future.done():
            if time.monotonic() > deadline:
                raise AssertionError(f"service {name} did not answer")
            time.sleep(0.005)
        self.node.destroy_client(client)
        return future.result()

    def set_parameters(self, node_name: str, **values):
        """Set parameters on another node; returns the list of SetParametersResult."""
        request = SetParameters.Request(parameters=[Parameter(name=k, value=_param_value(v))
                                                    for k, v in values.items()])
        return self.call(SetParameters, f"/{node_name}/set_parameters", request).results

    def close(self):
        self._stop = True
        self._thread.join(timeout=5)
        self.node.destroy_node()


def run_lockstep_trial(probe: Probe, duration: float) -> dict:
    """Reset controller then plant (as the search does); the trial's /joint_states by stamp.

    Samples before the trial's t = 0 are the previous trial's (the plant's heartbeat
    republishes its last, unanswered sample), so they are skipped by the lockstep gate, as
    the search's recorder does. ``probe`` must subscribe /joint_states; it is cleared first.
    """
    probe.clear()
    assert probe.call(Trigger, CONTROLLER_RESET, Trigger.Request()).success
    time.sleep(RESET_SETTLE)  # commands of a running trial reach the plant before its reset
    assert probe.call(Trigger, PLANT_RESET, Trigger.Request()).success
    end = int(round(duration * 1e9))

    def this_trial():
        gate = LockstepGate()
        return [m for m in probe.messages[JOINT_STATES.name] if gate.accept(stamp_ns(m.header.stamp))]

    probe.wait_until(lambda: any(stamp_ns(m.header.stamp) == end for m in this_trial()),
                     timeout=60, what=f"the trial's sample at {end} ns")
    with probe._lock:
        return {stamp_ns(m.header.stamp): m for m in this_trial()}


def _param_value(v) -> ParameterValue:
    if isinstance(v, bool):
        return ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=v)
    if isinstance(v, int):
        return ParameterValue(type=ParameterType.PARAMETER_INTEGER, integer_value=v)
    if isinstance(v, float):
        return ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=v)
    if isinstance(v, str):
        return ParameterValue(type=ParameterType.PARAMETER_STRING, string_value=v)
    return ParameterValue(type=ParameterType.PARAMETER_DOUBLE_ARRAY, double_array_value=list(v))



def search_in_process_and_through_the_graph(sections: dict, tmp_path: Path, env: dict, name: str):
    """The MLCC search of a parameters file with ``sections`` (node -> parameters) run in process
    and through plant, controller and search nodes; checks that both find the same MLCC from the
    same trials (payloads and verdicts) and returns (config, local results, graph results)."""
    import json

    import yaml

    from flexarm_payload.cli import config_from_sections, load_params_file
    from flexarm_payload.search import run_search
    params = tmp_path / f"{name}.yaml"
    params.write_text(yaml.safe_dump({node: {"ros__parameters": p} for node, p in sections.items()}))
    config = config_from_sections(load_params_file(params))
    local = run_search(config, tmp_path / "local", log=lambda _: None)
    out = tmp_path / "graph"
    args = ["--ros-args", "--params-file", str(params)]
    with NodeProcess("flexarm-plant", *args, env=env, log_dir=tmp_path) as plant, \
            NodeProcess("flexarm-controller", *args, env=env, log_dir=tmp_path) as controller:
        result = run_to_exit("flexarm-search", *args, "-p", f"output_dir:={out}", env=env, timeout=600)
        node_logs = "".join(f"\n--- {node.cmd[0]} (last lines):\n{node.log()[-3000:]}" for node in (plant, controller))
    assert result.returncode == 0, result.stderr + node_logs
    graph = json.loads((out / "results.json").read_text())
    assert graph["mlcc_closed_loop_kg"] == local["mlcc_closed_loop_kg"], (graph["trials"], result.stderr[-4000:])
    assert [(g["payload_kg"], g["passed"]) for g in graph["trials"]] == \
        [(p["payload_kg"], p["passed"]) for p in local["trials"]]
    return config, local, graph
