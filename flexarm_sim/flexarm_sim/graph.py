"""The ROS-graph contract of the flexarm nodes: topics, services, QoS and the lockstep rules.

Every node, the tests and the benchmarks take names, message types and QoS from
here (with :mod:`flexarm_sim.plant_settings` for the plant's heartbeat and
control period). Besides the rclpy helpers the nodes share (parameter
declaration from a settings table, executor, spin, run), it holds the lockstep
rules as one plain-Python class, :class:`LockstepGate`. The only module
besides the ``*_node.py`` modules that imports rclpy.

Names are relative (ROS convention): in the root namespace the topics are
``/joint_states``, ``/effort_controller/commands`` ..., started in a namespace
(``--ros-args -r __ns:=/arm1``) ``/arm1/joint_states`` ..., so that several arms
run side by side. ``clock`` too: a namespaced node with ``use_sim_time`` remaps
``/clock:=/arm1/clock``.

Lockstep: the plant publishes a sample (``clock``, ``strain_gauges``, ``joint_states``,
``tip_position``, ``plant/ground_truth`` when the plant's ``ground_truth`` is on, one stamp, in
this order: the controller's inputs right after the clock), the controller
answers it with one command on ``effort_controller/commands``, the plant steps
one control period and publishes the next sample. After ``controller/reset``
then ``plant/reset`` a trial starts at stamp 0; each stamp is answered once (a
heartbeat republish of an unanswered sample is not answered again).
"""

from __future__ import annotations

import os
import re
import signal
import struct
import sys
import threading
import time
import traceback
from pathlib import Path
from typing import NamedTuple

import rclpy
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import PointStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.exceptions import ParameterException
from rclpy.parameter import parameter_dict_from_yaml_file, parameter_value_to_python
from rclpy.executors import ExternalShutdownException
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rclpy.type_support import check_is_valid_msg_type
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray
from threadpoolctl import threadpool_limits

from .parameter_table import Setting, defaults

#: commands and services' peers: reliable, depth 10 (the ros2_control convention)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: published state streams: reliable with a 10000-sample history, so that a recorder or
#: monitor that lags the lockstep loop by a whole trial (10 s at 1 kHz) still gets every message
STREAM = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)
#: the plant's command queue: reliable and keep-all, so that a burst of commands is applied in
#: full (each one in lockstep) instead of the oldest being overwritten in a depth-10 history
COMMAND_QUEUE = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


class Topic(NamedTuple):
    """A topic of the graph: name, message class, the QoS its publisher offers, and whether
    its messages start with a stamp (a header or the clock)."""

    name: str
    msg_type: type
    qos: QoSProfile = STREAM
    stamped: bool = True

    def in_namespace(self, namespace: str = "/") -> str:
        """The absolute name of the topic in ``namespace``, e.g. ``/arm1/joint_states``."""
        return f"{namespace.rstrip('/')}/{self.name}"

    @property
    def type_name(self) -> str:
        """The ROS type name, e.g. ``sensor_msgs/msg/JointState``."""
        return f"{self.msg_type.__module__.split('.')[0]}/msg/{self.msg_type.__name__}"


CLOCK = Topic("clock", Clock)
JOINT_STATES = Topic("joint_states", JointState)
STRAIN_GAUGES = Topic("strain_gauges", JointState)
TIP_POSITION = Topic("tip_position", PointStamped)
EFFORT_COMMANDS = Topic("effort_controller/commands", Float64MultiArray, stamped=False)
OBSERVER_ESTIMATE = Topic("observer/estimate", JointState)
CONTROLLER_DIAGNOSTICS = Topic("controller/diagnostics", Float64MultiArray, stamped=False)
#: the plant's true state with every sample (plant ``ground_truth``): names = joint names then mode
#: names (``link<i>_mode<j>``), position = q, velocity = q̇ — what the sensors measure from
GROUND_TRUTH = Topic("plant/ground_truth", JointState)
#: the payload identification's output, one per answered sample while identification is on:
#: data = [sample time (s), m̂ (kg), σ_m (kg), payload in use (kg), samples in the fit]
PAYLOAD_ESTIMATE = Topic("controller/payload_estimate", Float64MultiArray, stamped=False)

# -- the Quanser rig's recordings (flexarm_payload.realarm: bags converted from its export folders)
#: the references of the rig's hub angles: JointState ``joint1..n``, position = reference (rad)
RIG_HUB_REFERENCE = Topic("rig/hub_reference", JointState)
#: the rig's deflection signals θ12, θ22: JointState ``link1..n``, position = the 2 Hz-filtered,
#: bias-removed K_defl·strain (rad) the rig's controller feeds back; not raw gauge strain
RIG_DEFLECTION_SIGNAL = Topic("rig/deflection_signal", JointState)
#: measured motor currents: JointState ``joint1..n``, effort = current (A); NaN where a joint's
#: recording does not cover the time (the commanded currents go on effort_controller/commands)
RIG_MOTOR_CURRENT = Topic("rig/motor_current", JointState)
#: every topic of a converted rig recording
RIG_TOPICS = (JOINT_STATES, EFFORT_COMMANDS, RIG_HUB_REFERENCE, RIG_DEFLECTION_SIGNAL, RIG_MOTOR_CURRENT)

#: every topic a trial's bag records. Not ``clock``: a trial bag's log times are its samples'
#: simulated times already (``ros2 bag play --clock`` and flexarm-replay publish the clock from
#: them), and a recorder on ``clock`` makes the plant's first publish of every sample, on the
#: lockstep loop's critical path, one to a reader in another process
TRIAL_TOPICS = (JOINT_STATES, STRAIN_GAUGES, TIP_POSITION, EFFORT_COMMANDS, OBSERVER_ESTIMATE,
                CONTROLLER_DIAGNOSTICS, PAYLOAD_ESTIMATE, GROUND_TRUTH)
#: trial topics a trial may leave empty (published only when the controller's or plant's setting is on)
OPTIONAL_TRIAL_TOPICS = (PAYLOAD_ESTIMATE, GROUND_TRUTH)
#: the plant's optional per-sample topics (one message per sample when on), published last
PLANT_OPTIONAL_TOPICS = (GROUND_TRUTH,)
#: the plant's per-sample topics (one stamp each) in publishing order: /clock first, then the
#: controller's inputs (the lockstep loop's critical path), then what only recorders take
PLANT_SAMPLE_TOPICS = (CLOCK, STRAIN_GAUGES, JOINT_STATES, TIP_POSITION)
#: every topic the plant may publish with a sample, in its publishing order
PLANT_TOPIC_ORDER = (*PLANT_SAMPLE_TOPICS, *PLANT_OPTIONAL_TOPICS)
#: what the controller subscribes
CONTROLLER_INPUTS = (JOINT_STATES, STRAIN_GAUGES)

#: node names
PLANT_NODE, CONTROLLER_NODE, SEARCH_NODE, REPLAY_NODE = "plant", "controller", "search", "replay"
#: the reset service every lockstep node offers (Trigger), relative to the node
RESET = "~/reset"


def service_name(node: str, service: str) -> str:
    """The name of a node's service relative to the caller's namespace, e.g. ``plant/reset``
    or ``controller/set_parameters`` (the node and its caller share a namespace)."""
    return f"{node}/{service.removeprefix('~/')}"


def publisher(node, topic: Topic):
    """``node``'s publisher on ``topic`` (its type and offered QoS)."""
    return node.create_publisher(topic.msg_type, topic.name, topic.qos)


def sender(pub):
    """The publish of CDR bytes of rclpy publisher ``pub``, without the per-call checks of
    ``Publisher.publish`` (the message's type, the handle's use count): for a node's
    per-sample messages, sent from its own threads and callbacks, which stop before the node
    is destroyed."""
    return pub.handle.publish_raw


def subscription(node, topic: Topic, callback, qos: QoSProfile = RELIABLE, **kwargs):
    """``node``'s subscription to ``topic``: reliable, depth 10 unless ``qos`` says otherwise
    (a recorder takes STREAM's history)."""
    return node.create_subscription(topic.msg_type, topic.name, callback, qos, **kwargs)


class TakenSubscription:
    """A subscription of ``node`` to ``topic`` that no executor waits on: its owner takes the
    messages (CDR bytes, with the time they were sent) itself, e.g. in a :class:`TakingThread`,
    or the second input of a sample right after the first. It is the node's own (``ros2 node
    info`` lists it); :meth:`destroy` it before the node."""

    def __init__(self, node, topic: Topic, qos: QoSProfile = RELIABLE):
        check_is_valid_msg_type(topic.msg_type)
        with node.handle:
            self.handle = _rclpy.Subscription(node.handle, topic.msg_type, topic.name, qos.get_c_qos_profile())
        self.msg_type, self.context = topic.msg_type, node.context
        self._wait_set = _rclpy.WaitSet(1, 0, 0, 0, 0, 0, node.context.handle)

    def take(self) -> tuple[bytes, int] | None:
        """The next message and when it was sent (its DDS source timestamp: ns of the
        publisher's system clock), or None."""
        with self.handle:
            taken = self.handle.take_message(self.msg_type, True)
        return None if taken is None else (taken[0], taken[1]["source_timestamp"])

    def get_publisher_count(self) -> int:
        """How many publishers are matched with it (as rclpy's Subscription says)."""
        with self.handle:
            return self.handle.get_publisher_count()

    def wait(self, timeout_ns: int) -> None:
        """Return when a message can be taken, or after ``timeout_ns``."""
        with self.context.handle, self.handle:
            self._wait_set.clear_entities()
            self._wait_set.add_subscription(self.handle)
            self._wait_set.wait(timeout_ns)

    def destroy(self) -> None:
        self.handle.destroy_when_not_in_use()


class TakingThread:
    """A :class:`TakenSubscription` of ``node`` to ``topic`` and a thread that takes its messages
    as they arrive and calls ``handler(data, sent_ns)`` for each while holding ``lock``, which the
    node's callbacks on the same state (resets, parameters) hold too. No executor stands between
    DDS and the handler, and the message's source timestamp reaches it (the events executor hands
    out neither). An error in the handler is logged with its traceback and the thread goes on
    with the next message. :meth:`stop` (which destroys the subscription) before the node."""

    #: the thread waits at most this long (ns) for a message before it looks at :meth:`stop`
    WAIT_NS = 100_000_000

    def __init__(self, node, topic: Topic, handler, lock: threading.Lock, qos: QoSProfile = RELIABLE):
        self.node, self.handler, self.lock = node, handler, lock
        self.subscription = TakenSubscription(node, topic, qos)
        self._running = True
        self._thread = threading.Thread(target=self._run, name=f"take {topic.name}", daemon=True)
        self._thread.start()

    def _run(self):
        try:
            while self._running and self.node.context.ok():
                self.subscription.wait(self.WAIT_NS)
                while self._running and (taken := self.subscription.take()) is not None:
                    with self.lock:
                        try:
                            self.handler(*taken)
                        except Exception:  # noqa: BLE001 - one bad message must not stop the node
                            self.node.get_logger().error(f"message not handled:\n{traceback.format_exc()}")
        except Exception:  # noqa: BLE001 - waiting or taking failed
            if self._running and self.node.context.ok():
                raise
            # else the context was shut down under the thread: the process is stopping

    def stop(self) -> None:
        """Stop the thread, then destroy the subscription."""
        self._running = False
        self._thread.join()
        self.subscription.destroy()


PLANT_RESET = service_name(PLANT_NODE, RESET)
CONTROLLER_RESET = service_name(CONTROLLER_NODE, RESET)
#: after controller/reset, wait this long (s) before plant/reset: commands the controller sent
#: before its reset reach the plant before the new trial's sample 0 (later ones the plant passes
#: over as sent before its reset; the wait is also the margin for clocks that disagree)
RESET_SETTLE = 0.05


class LockstepGate:
    """The lockstep rules, in one place (the controller, the search's recorder, the tests).

    After :meth:`reset` a trial starts at stamp 0 (``from_zero``; else at the first
    stamp offered); each stamp is taken once: the last taken stamp offered again (a
    heartbeat republish) is refused. In lockstep (``from_zero``) a message sent before the
    reset is not the trial's either (:meth:`sent_before`, which its users ask first): a
    previous trial's sample at stamp 0 that DDS delivers late (a reliable repair under load)
    would otherwise start the trial and make its real sample 0 "answered already". Sent
    times are DDS source timestamps, the publisher's system clock, compared with this
    machine's: nodes in lockstep on several machines need clocks that agree to well within
    RESET_SETTLE. Plain Python: no DDS.
    """

    def __init__(self, from_zero: bool = True):
        self.from_zero = from_zero
        self.reset()

    def reset(self) -> None:
        """Wait for a new trial."""
        self.origin_ns = None  # stamp of the trial's first sample; None: waiting for it
        self.last_ns = None  # the last stamp taken
        self.since_ns = time.time_ns()  # the system clock at the reset

    def sent_before(self, sent_ns: int) -> bool:
        """Whether a message sent at ``sent_ns`` belongs to before the reset (lockstep only:
        in realtime the trial starts at the first sample that arrives)."""
        return self.from_zero and sent_ns < self.since_ns

    def offer(self, stamp_ns: int) -> int | None:
        """Trial time (ns) of a sample that may be taken, None if it may not. The first
        sample allowed starts the trial; nothing is taken yet (see :meth:`take`)."""
        if stamp_ns == self.last_ns:
            return None
        if self.origin_ns is None:
            if self.from_zero and stamp_ns != 0:
                return None  # after a reset a trial starts at stamp 0: an older sample is stale
            self.origin_ns = stamp_ns
        return stamp_ns - self.origin_ns

    def take(self, stamp_ns: int) -> None:
        """Mark the sample at ``stamp_ns`` answered (or recorded)."""
        self.last_ns = stamp_ns

    def accept(self, stamp_ns: int) -> bool:
        """:meth:`offer` and, if allowed, :meth:`take`: whether the sample is new to the trial."""
        if self.offer(stamp_ns) is None:
            return False
        self.take(stamp_ns)
        return True


def stamp(t_ns: int) -> Time:
    """builtin_interfaces/Time of a time in ns."""
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def stamp_ns(t: Time) -> int:
    """A builtin_interfaces/Time in ns."""
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def cdr_stamp_ns(data: bytes) -> int:
    """The leading stamp (header or clock) of a serialized message of a stamped type, in ns.

    ValueError when ``data`` does not start with a plain CDR encapsulation header.
    """
    if len(data) < 12 or data[0] != 0 or data[1] not in (0, 1):
        raise ValueError("not a CDR message with a leading stamp")
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec * 1_000_000_000 + nanosec


# ------------------------------------------------------------------ parameters
def describe(setting: Setting, default) -> ParameterDescriptor:
    """The ParameterDescriptor of a table entry: the range rcl enforces itself, the choices
    as its ``additional_constraints`` (enforced by :func:`declare_settings`' check)."""
    desc = ParameterDescriptor(description=setting.description, read_only=setting.read_only)
    if setting.choices is not None:
        desc.additional_constraints = f"one of: {', '.join(map(str, setting.choices))}"
    if setting.lo is not None:
        if isinstance(default, int) and not isinstance(default, bool):
            desc.integer_range = [IntegerRange(from_value=int(setting.lo), to_value=int(setting.hi), step=0)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(setting.lo),
                                                            to_value=float(setting.hi), step=0.0)]
    return desc


def _table_check(settings):
    """An on-set-parameters callback refusing what :meth:`Setting.refusal` refuses (choices,
    ranges) for ``settings``; rclpy calls it after rcl's own type, range and read-only checks."""
    by_name = {s.name: s for s in settings}

    def check(params) -> SetParametersResult:
        for p in params:
            reason = by_name[p.name].refusal(p.value) if p.name in by_name else None
            if reason:
                return SetParametersResult(successful=False, reason=reason)
        return SetParametersResult(successful=True)
    return check


def declare_settings(node, table, arm=None) -> dict:
    """Declare every entry of ``table`` not declared yet on ``node`` (arm-dependent defaults
    for ``arm``); returns the node's values of the whole table. A value the table refuses
    (e.g. not one of its choices) is refused at declaration (InvalidParameterValueException:
    a refused configuration) and by every later set_parameters (the reason in the result)."""
    new = [s for s in table if not node.has_parameter(s.name)]
    values = defaults(new, arm)
    node.add_on_set_parameters_callback(_table_check(new))
    for s in new:
        node.declare_parameter(s.name, values[s.name], describe(s, values[s.name]))
    return {s.name: node.get_parameter(s.name).value for s in table}


def _matches(key: str, node_fqn: str) -> bool:
    """Whether a parameters-file key (``plant``, ``/plant``, ``/**``, ``/*/plant``, ``/**/plant``)
    names the node ``node_fqn`` (rcl's rules: ``*`` one name token, ``**`` any number)."""
    key = key if key.startswith("/") else "/" + key
    tokens = [re.escape(t) if t not in ("*", "**") else t for t in key.strip("/").split("/")]
    pattern = "".join("(/[^/]+)*" if t == "**" else "/[^/]+" if t == "*" else "/" + t for t in tokens)
    return re.fullmatch(pattern, node_fqn) is not None


#: parameters rclpy declares on every node itself
NODE_BUILTIN_PARAMETERS = ("use_sim_time",)


def read_params_file(path, declared: dict, namespace: str = "/") -> dict:
    """{node name: {parameter: value}} that a ROS 2 parameters file gives each node of
    ``declared`` ({node name: names of the parameters it declares}; nodes in ``namespace``),
    read with rclpy's parser. As a node does, wildcard sections (``/**``, ``/*/plant``) come
    first and give only declared parameters; the node's own sections follow in file order and
    give every name (an unknown one is left for the settings table to refuse). Nested names
    are flattened (``trajectory.type``); ValueError with the reason for a bad file."""
    try:
        keys = [str(k) for k in (yaml.safe_load(Path(path).read_text()) or {})]
    except (OSError, yaml.YAMLError, TypeError) as exc:
        raise ValueError(f"cannot read parameters file {path}: {exc}") from None
    sections = {}
    for name, names in declared.items():
        fqn = f"{namespace.rstrip('/')}/{name}"
        matching = [k for k in keys if _matches(k, fqn)]
        wildcard = _params_of(path, [k for k in matching if "*" in k])
        own = _params_of(path, [k for k in matching if "*" not in k])
        sections[name] = {**{k: v for k, v in wildcard.items() if k in names or k in NODE_BUILTIN_PARAMETERS},
                          **own}
    return sections


def _params_of(path, keys) -> dict:
    """{name: python value} of the sections ``keys`` of a parameters file (rclpy's parser)."""
    if not keys:
        return {}
    try:
        params = parameter_dict_from_yaml_file(str(path), target_nodes=keys)
    except (RuntimeError, TypeError, ValueError, AttributeError) as exc:
        raise ValueError(f"parameters file {path}: {exc}") from None
    return {n: parameter_value_to_python(p.value) for n, p in params.items()}


# ------------------------------------------------------------------ running a node
#: the discovery range a node takes when ROS_AUTOMATIC_DISCOVERY_RANGE is not set (this machine only)
DEFAULT_DISCOVERY_RANGE = "LOCALHOST"
#: the Fast DDS profile a node loads when no profile file is set (the file says what it changes)
FASTDDS_PROFILE = Path(__file__).with_name("fastdds_profile.xml")
#: the variables naming a Fast DDS profile file (Fast DDS 2, as in Jazzy; Fast DDS 3)
FASTDDS_PROFILE_VARIABLES = ("FASTRTPS_DEFAULT_PROFILES_FILE", "FASTDDS_DEFAULT_PROFILES_FILE")


class _Signals:
    """SIGINT/SIGTERM of a flexarm process: while the main thread spins an executor the signal
    only asks :func:`spin` to return (an exception raised under a callback that the executor's
    C++ code called cannot pass through it); otherwise it raises KeyboardInterrupt there."""

    stop = threading.Event()
    main_thread_spins = False

    @classmethod
    def handle(cls, signum, _frame):
        cls.stop.set()
        if not cls.main_thread_spins:
            raise KeyboardInterrupt(signal.Signals(signum).name)


#: BLAS threads of a node process. The nodes' linear algebra is on matrices of a few rows (a
#: controller or plant rebuilt at a reset), where extra threads gain nothing, and OpenBLAS's idle
#: worker threads spin after each call, taking a core from the lockstep loop.
NODE_BLAS_THREADS = 1


def init(args=None) -> str | None:
    """rclpy.init for a flexarm process; returns a line for the node's log, or None.

    Discovery stays on this machine unless ``ROS_AUTOMATIC_DISCOVERY_RANGE`` says otherwise
    (it is set to LOCALHOST when unset, before rcl reads it); Fast DDS loads
    :data:`FASTDDS_PROFILE` unless a profile file is set. BLAS runs in the calling thread
    only (:data:`NODE_BLAS_THREADS`). rclpy's signal handlers are not
    installed: SIGINT and SIGTERM end :func:`spin` in the main thread, or raise
    KeyboardInterrupt there when it does something else (the search), so that the process stops
    its executor and destroys its node while the context is still valid (rclpy's own handler
    shuts the context down under a running callback: "publisher's context is invalid").
    """
    notes = []
    if not os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE"):
        os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = DEFAULT_DISCOVERY_RANGE
        notes.append(f"ROS_AUTOMATIC_DISCOVERY_RANGE not set: using {DEFAULT_DISCOVERY_RANGE} discovery "
                     "(set it to SUBNET to reach other machines)")
    if not any(os.environ.get(name) for name in FASTDDS_PROFILE_VARIABLES):
        os.environ[FASTDDS_PROFILE_VARIABLES[0]] = str(FASTDDS_PROFILE)
        notes.append(f"{FASTDDS_PROFILE_VARIABLES[0]} not set: using {FASTDDS_PROFILE} "
                     "(Fast DDS's defaults with a shorter participant announcement period)")
    threadpool_limits(NODE_BLAS_THREADS, user_api="blas")
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    for signum in (signal.SIGINT, signal.SIGTERM):
        signal.signal(signum, _Signals.handle)
    return "; ".join(notes) or None


def make_executor():
    """The events executor (more round trips per second than the default one), else single-threaded."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        return rclpy.executors.SingleThreadedExecutor()


def spin(executor) -> None:
    """Spin until shutdown, or in the main thread until SIGINT/SIGTERM (:func:`init`).
    (EventsExecutor.spin() busy-waits and misses signals in this rclpy; a spin_once loop
    sleeps in the middleware and returns at least every 0.2 s.)"""
    main = threading.current_thread() is threading.main_thread()
    if main:
        _Signals.main_thread_spins = True
    try:
        while rclpy.ok() and not (main and _Signals.stop.is_set()):
            executor.spin_once(timeout_sec=0.2)
    except ExternalShutdownException:
        pass
    finally:
        if main:
            _Signals.main_thread_spins = False


def create_node(factory, note: str | None = None):
    """``factory()``, logging ``note`` (from :func:`init`); a refused configuration prints its
    reason and gives None."""
    try:
        node = factory()
    except (ValueError, ParameterException) as exc:
        print(f"[flexarm] refused configuration: {exc}", file=sys.stderr, flush=True)
        return None
    if note:
        node.get_logger().info(note)
    return node


def run_node(factory, args=None) -> int:
    """:func:`init`, build the node (a refused configuration exits with status 2), spin until
    SIGINT/SIGTERM or shutdown, destroy the node, shut down: status 0."""
    note = init(args)
    node = None
    try:
        node = create_node(factory, note)
        if node is None:
            return 2
        executor = make_executor()
        executor.add_node(node)
        spin(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
