"""Small rclpy helpers shared by the flexarm nodes (the only rclpy code outside nodes)."""

from __future__ import annotations

import sys

import rclpy
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.qos import QoSProfile, ReliabilityPolicy

from builtin_interfaces.msg import Time

#: commands and services' peers: reliable, depth 10 (the ros2_control convention)
RELIABLE = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
#: published state streams: reliable with a 10000-sample history, so that a recorder or
#: monitor that lags the lockstep loop by a whole trial (10 s at 1 kHz) still gets every message
STREAM = QoSProfile(depth=10000, reliability=ReliabilityPolicy.RELIABLE)


def descriptor(description: str, *, lo=None, hi=None, integer=False, read_only=False,
               choices=None) -> ParameterDescriptor:
    """A ParameterDescriptor with an optional range rcl enforces itself."""
    text = description if choices is None else f"{description} One of: {', '.join(choices)}."
    desc = ParameterDescriptor(description=text, read_only=read_only)
    if lo is not None:
        if integer:
            desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=0)]
        else:
            desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    return desc


def stamp(t_ns: int) -> Time:
    return Time(sec=int(t_ns // 1_000_000_000), nanosec=int(t_ns % 1_000_000_000))


def stamp_ns(t: Time) -> int:
    return int(t.sec) * 1_000_000_000 + int(t.nanosec)


def make_executor():
    """The events executor (≈3× the round trips of the default one), else single-threaded."""
    try:
        from rclpy.experimental import EventsExecutor
        return EventsExecutor()
    except ImportError:  # pragma: no cover - older rclpy
        return rclpy.executors.SingleThreadedExecutor()


def spin(executor) -> None:
    """Spin until shutdown. (EventsExecutor.spin() busy-waits and misses SIGINT in this
    rclpy; a spin_once loop sleeps in the middleware and exits on shutdown.)"""
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0.2)
    except ExternalShutdownException:
        pass


def run_node(factory, args=None) -> int:
    """rclpy.init, build the node (a refused configuration exits with status 2), spin, shut down."""
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = factory()
        except (ValueError, ParameterException) as exc:
            print(f"[flexarm] refused configuration: {exc}", file=sys.stderr, flush=True)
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
