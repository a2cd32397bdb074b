"""flexarm_sim.cdr against rclpy: what rclpy decodes from our bytes, and the bytes Fast DDS puts on the wire.

rclpy's ``serialize_message`` gives a buffer of Fast CDR's estimated size with uninitialized
padding (trailing bytes after a message that ends in empty sequences); on the wire a message has
its exact length and zero padding. Our encoders must give exactly the wire bytes
(:func:`test_encoders_give_the_bytes_rclpy_publishes`, one publisher and raw subscription per type
in this process) and bytes rclpy decodes to the same message everywhere else.
"""

import math
import struct
import time

import numpy as np
import pytest
from geometry_msgs.msg import PointStamped
from rclpy.serialization import deserialize_message, serialize_message
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from flexarm_sim.cdr import (Float64MultiArrayCodec, JointStateCodec, JointStateDecoder, PointStampedCodec,
                             decode_float64_multi_array, decode_joint_state, decode_point_stamped, encode_clock)
from flexarm_sim.graph import stamp

RNG = np.random.default_rng(7)
STAMPS = (0, 1, 999_999_999, 1_000_000_000, 3_000_000_000, 2 ** 31 * 1_000_000_000 - 1)
NAMES = (("joint1", "joint2"), ("link1_mode1", "link2_mode1"), ("a",), ("abc", "defg", "hijkl", "é"), ())


def _values(n):
    return [float(v) for v in RNG.standard_normal(n) * 10.0 ** RNG.integers(-300, 300, n)]


def _same_bytes_but_padding(ours: bytes, theirs: bytes, msg_type):
    """rclpy decodes ours to the message theirs (serialize_message's) encode, and theirs are as
    long or longer (serialize_message's estimated size)."""
    assert len(theirs) >= len(ours)
    assert deserialize_message(ours, msg_type) == deserialize_message(theirs, msg_type)


@pytest.mark.parametrize("names", NAMES)
@pytest.mark.parametrize("sizes", [(1, 1, 1), (1, 0, 0), (1, 1, 0), (0, 0, 0), (0, 3, 1)])
def test_joint_states_encode_as_rclpy_serializes_them(names, sizes):
    sizes = tuple(len(names) * s for s in sizes)
    encoder = JointStateCodec(names, *sizes, frame_id="base" if len(names) == 1 else "")
    for t_ns in STAMPS:
        arrays = [_values(n) for n in sizes]
        msg = JointState(name=list(names), position=arrays[0], velocity=arrays[1], effort=arrays[2])
        msg.header.stamp = stamp(t_ns)
        msg.header.frame_id = "base" if len(names) == 1 else ""
        ours = encoder.encode(t_ns, *[a for a in arrays if a])
        _same_bytes_but_padding(ours, bytes(serialize_message(msg)), JointState)
        assert decode_joint_state(ours) == (t_ns, names, *map(tuple, arrays))
        assert decode_joint_state(bytes(serialize_message(msg))) == (t_ns, names, *map(tuple, arrays))


def test_an_encoder_takes_numpy_arrays_and_leaves_no_state_between_messages():
    encoder = JointStateCodec(("joint1", "joint2"), 2, 2, 2)
    first = encoder.encode(5, np.array([1.0, 2.0]), np.array([3.0, 4.0]), np.array([5.0, 6.0]))
    second = encoder.encode(6, np.zeros(2), np.zeros(2), np.zeros(2))
    assert decode_joint_state(first) == (5, ("joint1", "joint2"), (1.0, 2.0), (3.0, 4.0), (5.0, 6.0))
    assert decode_joint_state(second)[2:] == ((0.0, 0.0),) * 3


@pytest.mark.parametrize("frame_id", ["base", "", "world_frame"])
def test_points_and_clocks_encode_as_rclpy_serializes_them(frame_id):
    encoder = PointStampedCodec(frame_id)
    for t_ns in STAMPS:
        x, y = _values(2)
        msg = PointStamped()
        msg.header.stamp, msg.header.frame_id = stamp(t_ns), frame_id
        msg.point.x, msg.point.y = x, y
        ours = encoder.encode(t_ns, x, y)
        _same_bytes_but_padding(ours, bytes(serialize_message(msg)), PointStamped)
        assert decode_point_stamped(ours) == (t_ns, x, y, 0.0)
        assert encode_clock(t_ns) == bytes(serialize_message(Clock(clock=stamp(t_ns))))


@pytest.mark.parametrize("n, dims, offset", [(2, (), 0), (0, (), 0), (13, (("s,q_ref", 6, 12), ("joint1,joint2", 2, 2)), 1),
                                             (3, (("x", 3, 3),), 7)])
def test_float64_multi_arrays_encode_as_rclpy_serializes_them(n, dims, offset):
    encoder = Float64MultiArrayCodec(n, dims, offset)
    for _ in range(3):
        values = _values(n)
        msg = Float64MultiArray(data=values)
        msg.layout.data_offset = offset
        msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=stride) for label, size, stride in dims]
        ours = encoder.encode(values)
        _same_bytes_but_padding(ours, bytes(serialize_message(msg)), Float64MultiArray)
        assert decode_float64_multi_array(ours) == tuple(values)
        assert decode_float64_multi_array(bytes(serialize_message(msg))) == tuple(values)


def test_special_values_pass_unchanged():
    values = [math.nan, math.inf, -math.inf, -0.0, 5e-324, 1.7976931348623157e308]
    decoded = decode_float64_multi_array(bytes(serialize_message(Float64MultiArray(data=values))))
    assert [struct.pack("<d", v) for v in decoded] == [struct.pack("<d", v) for v in values]


def test_big_endian_messages_decode():
    msg = Float64MultiArray(data=[1.5, -2.0])
    little = bytes(serialize_message(msg))
    big = b"\x00\x00\x00\x00" + struct.pack(">II", 0, 0) + struct.pack(">I", 2) + bytes(4) + struct.pack(">2d", 1.5, -2.0)
    assert decode_float64_multi_array(little) == decode_float64_multi_array(big) == (1.5, -2.0)


@pytest.mark.parametrize("data", [b"", b"\x00\x01", b"\x01\x01\x00\x00" + bytes(12),
                                  b"\x00\x01\x00\x00" + struct.pack("<III", 0, 0, 5) + bytes(8),  # 5 values, 1 there
                                  b"\x00\x01\x00\x00" + struct.pack("<I", 0xFFFFFFFF)])
def test_malformed_bytes_are_a_value_error(data):
    with pytest.raises(ValueError):
        decode_float64_multi_array(data)
    with pytest.raises(ValueError):
        decode_joint_state(data)


def test_truncated_joint_states_are_a_value_error():
    data = JointStateCodec(("joint1", "joint2"), 2, 2).encode(7, [1.0, 2.0], [3.0, 4.0])
    for cut in range(4, len(data)):
        with pytest.raises(ValueError):
            decode_joint_state(data[:cut])


def test_encoders_give_the_bytes_rclpy_publishes():
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from flexarm_sim.graph import RELIABLE

    t_ns, names = 3_001_000_000, ("link1_mode1", "link2_mode1")
    joints = JointState(name=list(names), position=[1.0, -2.0], velocity=[0.5, 1e-9], effort=[3.0, 4.0])
    strain = JointState(name=list(names), position=[1e-3, 2e-3])
    point = PointStamped()
    point.header.frame_id, point.point.x, point.point.y = "base", 0.25, -0.75
    diag = Float64MultiArray(data=[0.5, 1.0, 2.0])
    diag.layout.data_offset = 1
    diag.layout.dim = [MultiArrayDimension(label="s,q_ref", size=1, stride=2), MultiArrayDimension(label="j", size=2, stride=2)]
    for msg in (joints, strain, point):
        msg.header.stamp = stamp(t_ns)
    cases = {"joints": (joints, JointStateCodec(names, 2, 2, 2).encode(t_ns, [1.0, -2.0], [0.5, 1e-9], [3.0, 4.0])),
             "strain": (strain, JointStateCodec(names, 2).encode(t_ns, [1e-3, 2e-3])),
             "point": (point, PointStampedCodec("base").encode(t_ns, 0.25, -0.75)),
             "clock": (Clock(clock=stamp(t_ns)), encode_clock(t_ns)),
             "command": (Float64MultiArray(data=[1.5, -2.5]), Float64MultiArrayCodec(2).encode([1.5, -2.5])),
             "empty": (Float64MultiArray(), Float64MultiArrayCodec(0).encode(())),
             "diag": (diag, Float64MultiArrayCodec(3, (("s,q_ref", 1, 2), ("j", 2, 2)), 1).encode([0.5, 1.0, 2.0]))}
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        node = rclpy.create_node("cdr_wire_check", context=context)
        got, pubs = {}, {}
        for name, (msg, _) in cases.items():
            node.create_subscription(type(msg), f"cdr_check/{name}", lambda data, name=name: got.setdefault(name, data),
                                     RELIABLE, raw=True)
            pubs[name] = node.create_publisher(type(msg), f"cdr_check/{name}", RELIABLE)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        deadline = time.monotonic() + 10.0
        while any(p.get_subscription_count() == 0 for p in pubs.values()) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        for name, (msg, _) in cases.items():
            pubs[name].publish(msg)
        while len(got) < len(cases) and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
        executor.shutdown()
        node.destroy_node()
    finally:
        context.try_shutdown()
    assert {name: bytes(data) for name, data in got.items()} == {name: ours for name, (_, ours) in cases.items()}


def test_a_codec_decodes_its_own_shape_and_any_other():
    codec = JointStateCodec(("joint1", "joint2"), 2, 2, 0)
    own = codec.encode(9, [1.0, 2.0], [3.0, 4.0])
    other_order = JointStateCodec(("joint2", "joint1"), 2, 2, 0).encode(9, [2.0, 1.0], [4.0, 3.0])
    longer = JointStateCodec(("joint1", "joint2", "joint3"), 3, 3, 3).encode(9, [1.0] * 3, [2.0] * 3, [3.0] * 3)
    for data in (own, other_order, longer, bytes(serialize_message(JointState(name=["joint1", "joint2"],
                                                                              position=[1.0, 2.0], velocity=[3.0, 4.0])))):
        assert codec.decode(data) == decode_joint_state(data)
    assert codec.decode(own) == (9, ("joint1", "joint2"), (1.0, 2.0), (3.0, 4.0), ())
    command = Float64MultiArrayCodec(2)
    for data in (command.encode([1.0, 2.0]), Float64MultiArrayCodec(3).encode([1.0, 2.0, 3.0]),
                 Float64MultiArrayCodec(2, (("x", 2, 2),), 1).encode([5.0, 6.0])):
        assert command.decode(data) == decode_float64_multi_array(data)
    with pytest.raises(ValueError):
        command.decode(b"\x00\x01\x00\x00\x01")


def test_a_decoder_learns_the_shape_of_what_it_decodes():
    decoder = JointStateDecoder()
    messages = [JointStateCodec(("link1_mode1", "link1_mode2"), 2, frame_id="arm").encode(t, [t * 1.0, 2.0])
                for t in range(3)]
    messages.append(JointStateCodec(("joint1",), 1, 1, 1).encode(3, [1.0], [2.0], [3.0]))
    messages.append(bytes(serialize_message(JointState(name=["joint1"], position=[4.0]))))
    for data in messages * 2:
        assert decoder.decode(data) == decode_joint_state(data)
    with pytest.raises(ValueError):
        decoder.decode(messages[0][:-3])


def test_many_messages_of_one_shape_decode_at_once_as_they_do_one_by_one():
    """decode_many (the search's verdict) gives the values decode gives per message, bit for bit."""
    rng = np.random.default_rng(4)
    joints = JointStateCodec(["joint1", "joint2"], 2, 2, 2, frame_id="base")
    data = [joints.encode(k * 1_000_000 + 3 * 10**9 * (k % 2), *rng.standard_normal((3, 2))) for k in range(5)]
    stamps, *fields = JointStateCodec.decode_many(data)
    for k, message in enumerate(data):
        t_ns, _, *one = joints.decode(message)
        assert stamps[k] == t_ns and all(np.array_equal(f[k], v) for f, v in zip(fields, one))
    truth = JointStateCodec(["joint1", "m1", "m2"], 3, 3)  # no effort: an empty field
    assert JointStateCodec.decode_many([truth.encode(0, [1.0, 2, 3], [4.0, 5, 6])])[3].shape == (1, 0)
    points = [PointStampedCodec("base").encode(k, *rng.standard_normal(3)) for k in range(4)]
    stamps, xyz = PointStampedCodec.decode_many(points)
    assert stamps.tolist() == [0, 1, 2, 3]
    assert all(tuple(xyz[k]) == decode_point_stamped(p)[1:] for k, p in enumerate(points))
    arrays = Float64MultiArrayCodec(4, (("a,b", 2, 4), ("x,y", 2, 2)), data_offset=1)
    rows = [arrays.encode(rng.standard_normal(4)) for _ in range(3)]
    assert np.array_equal(Float64MultiArrayCodec.decode_many(rows), [arrays.decode(r) for r in rows])


def test_many_messages_of_different_shapes_are_a_value_error():
    a, b = JointStateCodec(["joint1"], 1), JointStateCodec(["joint9"], 1)  # same size, other name
    with pytest.raises(ValueError, match="different shapes"):
        JointStateCodec.decode_many([a.encode(0, [1.0]), b.encode(1, [1.0])])
    with pytest.raises(ValueError, match="different shapes"):
        PointStampedCodec.decode_many([PointStampedCodec("base").encode(0, 0, 0), PointStampedCodec("tip").encode(0, 0, 0)])
