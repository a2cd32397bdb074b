"""CDR bytes of the graph's messages, encoded and decoded in plain Python (no rclpy).

The lockstep nodes publish and take their messages serialized (``publish(bytes)``,
``raw=True`` subscriptions): building a message object, rclpy's conversion of it to C and
Fast CDR's serialization cost more than the period's physics. The bytes are what
rclpy's ``serialize_message`` gives for the same message (XCDR1 little endian: encapsulation
``00 01 00 00``, each field aligned to its size counted from the end of the encapsulation,
sequences as a uint32 count then their elements, strings as a uint32 length counting the
terminating NUL), except that padding bytes are zero (Fast CDR leaves them as they were in
memory). tests/test_cdr.py checks every encoder and decoder against rclpy's serialization.

A node's messages have a fixed shape (its joint and mode names, array sizes): a codec lays the
message out once as a template, fills in the stamp and the values per sample, and decodes a
message of that shape by comparing its constant bytes with the template (any other message
field by field). A codec's template is reused: one thread per codec.
"""

from __future__ import annotations

import struct

import numpy as np

#: CDR little endian (XCDR1), options 0
ENCAPSULATION = b"\x00\x01\x00\x00"
_STAMP = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_NS = 1_000_000_000


def _split_ns(t_ns: int) -> tuple[int, int]:
    """(sec, nanosec) of builtin_interfaces/Time for a time in ns."""
    return t_ns // _NS, t_ns % _NS


class _Layout:
    """A message being laid out: constant bytes, and slots (offset, struct) filled per message."""

    def __init__(self):
        self.buf = bytearray(ENCAPSULATION)
        self.slots = []

    def align(self, size: int) -> None:
        self.buf += bytes(-(len(self.buf) - len(ENCAPSULATION)) % size)

    def u32(self, value: int) -> None:
        self.align(4)
        self.buf += _U32.pack(value)

    def string(self, text: str) -> None:
        data = text.encode() + b"\0"
        self.u32(len(data))
        self.buf += data

    def slot(self, fmt: str, align: int) -> None:
        self.align(align)
        packer = struct.Struct("<" + fmt)
        self.slots.append((len(self.buf), packer))
        self.buf += bytes(packer.size)

    def header(self, frame_id: str) -> None:
        self.slot("iI", 4)  # std_msgs/Header.stamp
        self.string(frame_id)

    def doubles(self, n: int) -> None:
        """sequence<float64> of n values (a slot when n > 0)."""
        self.u32(n)
        if n:
            self.slot(f"{n}d", 8)


class _Codec:
    """A fixed layout: ``_encode(*groups)`` fills its slots in order and gives the message's bytes;
    ``_match(data)`` gives the slots' values of a message with exactly the layout's constant
    bytes (names, sizes, zero padding), else None (decode it field by field)."""

    def __init__(self, layout: _Layout):
        self._template = layout.buf
        self._slots = layout.slots

    def _match(self, data: bytes):
        template = self._template
        if len(data) != len(template):
            return None
        pos, values = 0, []
        for offset, packer in self._slots:
            if data[pos:offset] != template[pos:offset]:
                return None
            values.append(packer.unpack_from(data, offset))
            pos = offset + packer.size
        return values if data[pos:] == template[pos:] else None

    def match_many(self, datas) -> list[np.ndarray] | None:
        """The slots' values of many messages at once, one array per slot with row k from
        message k (a stamp as int64 ns, n doubles as n columns of float64), or None unless every
        message has exactly this layout's constant bytes."""
        template = np.frombuffer(bytes(self._template), np.uint8)
        if not datas or any(len(data) != template.size for data in datas):
            return None
        rows = np.frombuffer(b"".join(datas), np.uint8).reshape(len(datas), template.size)
        constant = np.ones(template.size, bool)
        for offset, packer in self._slots:
            constant[offset:offset + packer.size] = False
        if not np.array_equal(rows[:, constant], np.broadcast_to(template[constant], (len(datas), constant.sum()))):
            return None
        values = []
        for offset, packer in self._slots:
            block = np.ascontiguousarray(rows[:, offset:offset + packer.size])
            if packer.format == _STAMP.format:
                values.append(block[:, :4].copy().view("<i4")[:, 0].astype(np.int64) * _NS
                              + block[:, 4:].copy().view("<u4")[:, 0])
            else:
                values.append(block.view("<f8"))
        return values

    def _encode(self, *groups) -> bytes:
        buf = self._template
        for (offset, packer), values in zip(self._slots, groups):
            packer.pack_into(buf, offset, *(values.tolist() if isinstance(values, np.ndarray) else values))
        return bytes(buf)


class JointStateCodec(_Codec):
    """sensor_msgs/JointState of fixed ``names`` and array sizes (0: an empty array)."""

    def __init__(self, names, n_position: int, n_velocity: int = 0, n_effort: int = 0, frame_id: str = ""):
        self.names, self.sizes = tuple(names), (n_position, n_velocity, n_effort)
        layout = _Layout()
        layout.header(frame_id)
        layout.u32(len(names))
        for name in names:
            layout.string(name)
        for n in (n_position, n_velocity, n_effort):
            layout.doubles(n)
        super().__init__(layout)

    def encode(self, t_ns: int, *arrays) -> bytes:
        """The message stamped ``t_ns`` with the non-empty arrays (position, velocity, effort) in order."""
        return self._encode(_split_ns(t_ns), *arrays)

    def decode(self, data: bytes) -> tuple:
        """(stamp ns, names, position, velocity, effort) of a JointState (any shape: the fixed one
        fast); ValueError if it is malformed."""
        values = self._match(data)
        return decode_joint_state(data) if values is None else self._values(values)

    def _values(self, values) -> tuple:
        (sec, nanosec), *arrays = values
        arrays = iter(arrays)
        return (sec * _NS + nanosec, self.names, *(next(arrays) if n else () for n in self.sizes))

    @classmethod
    def shape_of(cls, data: bytes) -> tuple["JointStateCodec", tuple]:
        """The codec of the shape of JointState ``data``, and the message decoded field by field;
        ValueError if it is malformed."""
        frame_id, decoded = _read_joint_state(data)
        return cls(decoded[1], *map(len, decoded[2:]), frame_id=frame_id), decoded

    @classmethod
    def decode_many(cls, datas) -> tuple:
        """(stamps, position, velocity, effort) of many JointStates of the first one's shape
        as arrays (row k: message k; an empty field: no columns); ValueError if one is
        malformed or of another shape."""
        codec, _ = cls.shape_of(datas[0])
        values = iter(_all_matched(codec, datas))
        stamps = next(values)
        return (stamps, *(next(values) if n else np.empty((len(datas), 0)) for n in codec.sizes))


class JointStateDecoder:
    """Decodes JointStates fast when they keep the shape of the last one (a publisher's are of
    one shape): the shape of a message that does not match is learned from it."""

    def __init__(self):
        self._codec = None

    def decode(self, data: bytes) -> tuple:
        """(stamp ns, names, position, velocity, effort); ValueError if the message is malformed."""
        if self._codec is not None:
            values = self._codec._match(data)
            if values is not None:
                return self._codec._values(values)
        self._codec, decoded = JointStateCodec.shape_of(data)
        return decoded


class PointStampedCodec(_Codec):
    """geometry_msgs/PointStamped in ``frame_id``."""

    def __init__(self, frame_id: str):
        layout = _Layout()
        layout.header(frame_id)
        layout.slot("3d", 8)
        super().__init__(layout)

    def encode(self, t_ns: int, x: float, y: float, z: float = 0.0) -> bytes:
        return self._encode(_split_ns(t_ns), (x, y, z))

    @classmethod
    def decode_many(cls, datas) -> tuple:
        """(stamps, points (rows x, y, z)) of many PointStamped of the first one's frame;
        ValueError if one is malformed or of another frame."""
        reader = _Reader(datas[0])
        reader.stamp_ns()
        return tuple(_all_matched(cls(reader.string()), datas))


class Float64MultiArrayCodec(_Codec):
    """std_msgs/Float64MultiArray of ``n`` values, layout ``dims`` ((label, size, stride), ...)."""

    def __init__(self, n: int, dims=(), data_offset: int = 0):
        layout = _Layout()
        layout.u32(len(dims))
        for label, size, stride in dims:
            layout.string(label)
            layout.u32(size)
            layout.u32(stride)
        layout.u32(data_offset)
        layout.doubles(n)
        super().__init__(layout)

    def encode(self, values) -> bytes:
        return self._encode(values)

    def decode(self, data: bytes) -> tuple:
        """The values of a Float64MultiArray (any layout: the fixed one fast); ValueError if it is malformed."""
        values = self._match(data)
        return decode_float64_multi_array(data) if values is None else (values[0] if values else ())

    @classmethod
    def decode_many(cls, datas) -> np.ndarray:
        """The values of many Float64MultiArrays of the first one's layout, one row each;
        ValueError if one is malformed or of another layout."""
        reader = _Reader(datas[0])
        dims = [(reader.string(), reader.u32(), reader.u32()) for _ in range(reader.count())]
        data_offset = reader.u32()
        n = reader.count()
        values = _all_matched(cls(n, dims, data_offset), datas)
        return values[0] if n else np.empty((len(datas), 0))


def _all_matched(codec: _Codec, datas) -> list[np.ndarray]:
    """codec.match_many(datas); ValueError if a message is not of the codec's shape."""
    values = codec.match_many(datas)
    if values is None:
        raise ValueError("messages of different shapes on one topic")
    return values


def encode_clock(t_ns: int) -> bytes:
    """rosgraph_msgs/Clock at ``t_ns``."""
    return ENCAPSULATION + _STAMP.pack(*_split_ns(t_ns))


# ------------------------------------------------------------------ decoding
_BODY = len(ENCAPSULATION)
_STRUCTS = {}


def _struct(fmt: str) -> struct.Struct:
    packer = _STRUCTS.get(fmt)
    if packer is None:
        packer = _STRUCTS[fmt] = struct.Struct(fmt)
    return packer


class _Reader:
    """Reads a CDR message (either byte order) field by field; ValueError when it is malformed."""

    __slots__ = ("data", "pos", "order")

    def __init__(self, data: bytes):
        if len(data) < _BODY or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError("not a plain CDR message")
        self.data, self.pos, self.order = data, _BODY, "<" if data[1] == 1 else ">"

    def _unpack(self, fmt: str, size: int, count: int = 1):
        pos = self.pos + (-(self.pos - _BODY) % size)
        try:
            values = _struct(f"{self.order}{count}{fmt}").unpack_from(self.data, pos)
        except struct.error:
            raise ValueError("truncated CDR message") from None
        self.pos = pos + size * count
        return values

    def u32(self) -> int:
        pos = self.pos + (-(self.pos - _BODY) % 4)
        if pos + 4 > len(self.data):
            raise ValueError("truncated CDR message")
        self.pos = pos + 4
        return int.from_bytes(self.data[pos:pos + 4], "little" if self.order == "<" else "big")

    def stamp_ns(self) -> int:
        sec = self._unpack("i", 4)[0]
        return sec * _NS + self.u32()

    def string(self) -> str:
        n = self.u32()
        end = self.pos + n
        if n == 0 or end > len(self.data) or self.data[end - 1] != 0:
            raise ValueError("malformed CDR string")
        raw = self.data[self.pos:end - 1]
        self.pos = end
        try:
            return raw.decode()
        except UnicodeDecodeError:
            raise ValueError("CDR string is not UTF-8") from None

    def count(self) -> int:
        """A sequence's length (one that cannot fit in the message is malformed)."""
        n = self.u32()
        if n > len(self.data):
            raise ValueError("CDR sequence longer than its message")
        return n

    def doubles(self) -> tuple:
        n = self.count()
        return self._unpack("d", 8, n) if n else ()


def decode_float64_multi_array(data: bytes) -> tuple:
    """The values (``data``) of a std_msgs/Float64MultiArray; ValueError if it is malformed."""
    reader = _Reader(data)
    for _ in range(reader.count()):  # layout.dim: label, size, stride
        reader.string()
        reader.u32()
        reader.u32()
    reader.u32()  # data_offset
    return reader.doubles()


def decode_joint_state(data: bytes) -> tuple:
    """(stamp ns, names, position, velocity, effort) of a sensor_msgs/JointState; ValueError if
    it is malformed."""
    return _read_joint_state(data)[1]


def _read_joint_state(data: bytes) -> tuple:
    """(frame_id, (stamp ns, names, position, velocity, effort))."""
    reader = _Reader(data)
    t_ns = reader.stamp_ns()
    frame_id = reader.string()
    names = tuple(reader.string() for _ in range(reader.count()))
    return frame_id, (t_ns, names, reader.doubles(), reader.doubles(), reader.doubles())


def decode_point_stamped(data: bytes) -> tuple:
    """(stamp ns, x, y, z) of a geometry_msgs/PointStamped; ValueError if it is malformed."""
    reader = _Reader(data)
    t_ns = reader.stamp_ns()
    reader.string()  # frame_id
    return (t_ns, *reader._unpack("d", 8, 3))
