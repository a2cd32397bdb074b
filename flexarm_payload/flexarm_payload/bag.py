"""Write and read ROS 2 bags in the rosbag2 MCAP layout (as Jazzy's ``ros2 bag`` does).

A bag is a directory ``<name>/`` holding ``metadata.yaml`` (rosbag2 metadata
version 9) and one MCAP file ``<name>_0.mcap`` (profile ``ros2``, schemas
``pkg/msg/Type`` in ``ros2msg`` encoding, CDR channels carrying the
``offered_qos_profiles`` and ``topic_type_hash`` metadata, and a ``rosbag2``
metadata record with the serialized bag metadata).  ``ros2 bag play``,
``ros2 bag info``, Foxglove, rosbags and mcap-ros2-support read it.

This is a plain library: it creates no ROS node or context.  rclpy is imported
only lazily, for its CDR (de)serialisation in :meth:`BagWriter.write` and
:meth:`BagMessage.decode`.

Crash safety: :class:`BagWriter` writes into ``<name>.partial/`` and only on
:meth:`BagWriter.close` finalises the MCAP summary, writes ``metadata.yaml``
(temp file + ``os.replace``), fsyncs, and renames the directory to ``<name>/``.
So a directory ``<name>/`` always holds a complete bag, and an interrupted
write leaves ``<name>.partial/`` (no ``metadata.yaml``), which
:func:`read_bag` / :func:`bag_info` reject with :class:`UnfinishedBagError`.
Leaving a ``with BagWriter(...)`` block by an exception aborts the same way.

SUMMARY_OFFSET_WITHOUT_GROUP: mcap 1.6.0's ``Writer.finish()`` writes a SummaryOffset for
every enabled index group even when it is empty, so the default ``IndexType.ALL`` points
one at a non-existent AttachmentIndex group (and at ChunkIndex when no message was written);
rosbags' writer skips empty groups.  We use ``index_types=CHUNK|MESSAGE|METADATA`` (we write
no attachments) and write a bag without messages unchunked, with only the groups it has.

CDR: :meth:`BagWriter.write` serialises with ``rclpy.serialization`` and re-encodes the
result with rosbags' serializer: same layout, but rclpy (rmw_fastrtps) leaves padding bytes
uninitialised and sizes the buffer by Fast CDR's estimate (trailing slack after empty
sequences), which makes its bytes irreproducible and rejected by rosbags' size check.  The
re-encoded bytes are the exact payload with zero padding; rclpy decodes them to an equal message.
"""

from __future__ import annotations

import dataclasses
import functools
import importlib
import io
import json
import operator
import os
import re
import shutil
import struct
import sys
import zlib
from pathlib import Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Tuple, Union

import yaml
from mcap.reader import SeekingReader
from mcap.writer import LIBRARY_IDENTIFIER, CompressionType, IndexType, Writer

__all__ = [
    'BagError',
    'BagMessage',
    'BagWriter',
    'PARTIAL_SUFFIX',
    'UnfinishedBagError',
    'bag_info',
    'is_finished',
    'read_bag',
]

PathLike = Union[str, 'os.PathLike[str]']

#: Suffix of the directory a bag is written into until it is closed.
PARTIAL_SUFFIX = '.partial'

METADATA_FILE = 'metadata.yaml'
METADATA_VERSION = 9
ROS_DISTRO = 'jazzy'
LIBRARY = f'flexarm_payload.bag; {LIBRARY_IDENTIFIER}'

_MCAP_MAGIC = b'\x89MCAP0\r\n'
_FOOTER_LEN = 1 + 8 + 8 + 8 + 4  # opcode, record length, summary_start, summary_offset_start, crc
_INT64_MAX = 2**63 - 1
# RMW_DURATION_INFINITE as rosbag2 writes it (sec, nsec).
_INFINITE = {'sec': 9223372036, 'nsec': 854775807}


class BagError(ValueError):
    """A bag is missing, unfinished, truncated or corrupt.

    ``str(err)`` is ``"<path>: <reason>"``; both are also attributes.
    """

    def __init__(self, path: Optional[PathLike], reason: str):
        self.path = None if path is None else str(path)
        self.reason = reason
        super().__init__(reason if path is None else f'{path}: {reason}')


class UnfinishedBagError(BagError):
    """The bag was never closed (``<name>.partial/``, or no ``metadata.yaml``)."""


# --------------------------------------------------------------------------- QoS

_QOS_ENUMS = {
    'history': {'unknown', 'system_default', 'keep_last', 'keep_all'},
    'reliability': {'unknown', 'system_default', 'reliable', 'best_effort', 'best_available'},
    'durability': {'unknown', 'system_default', 'transient_local', 'volatile', 'best_available'},
    'liveliness': {'unknown', 'system_default', 'automatic', 'manual_by_topic', 'best_available'},
}
_QOS_DURATIONS = ('deadline', 'lifespan', 'liveliness_lease_duration')
_QOS_PRESETS = {
    'reliable': {},
    'best_effort': {'reliability': 'best_effort'},
    'transient_local': {'durability': 'transient_local'},
}


def _qos_profile(qos: Union[str, Mapping[str, Any]]) -> Dict[str, Any]:
    """One offered QoS profile in rosbag2 v9 form (what Jazzy's recorder stores)."""
    # Field order and the 'unknown' history / depth 0 / infinite durations match
    # what `ros2 bag record` writes for a publisher seen through the graph.
    prof: Dict[str, Any] = {
        'history': 'unknown',
        'depth': 0,
        'reliability': 'reliable',
        'durability': 'volatile',
        'deadline': dict(_INFINITE),
        'lifespan': dict(_INFINITE),
        'liveliness': 'automatic',
        'liveliness_lease_duration': dict(_INFINITE),
        'avoid_ros_namespace_conventions': False,
    }
    if isinstance(qos, str):
        if qos not in _QOS_PRESETS:
            raise ValueError(f'unknown qos preset {qos!r}; use one of {sorted(_QOS_PRESETS)} '
                             'or a dict of profile fields')
        overrides: Mapping[str, Any] = _QOS_PRESETS[qos]
    elif isinstance(qos, Mapping):
        overrides = qos
    else:
        raise TypeError(f'qos must be a preset name or a dict, not {type(qos).__name__}')
    for key, value in overrides.items():
        if key not in prof:
            raise ValueError(f'unknown QoS field {key!r}; fields are {list(prof)}')
        if key in _QOS_ENUMS:
            if value not in _QOS_ENUMS[key]:
                raise ValueError(f'QoS {key}={value!r}; expected one of {sorted(_QOS_ENUMS[key])}')
        elif key in _QOS_DURATIONS:
            if not (isinstance(value, Mapping) and set(value) == {'sec', 'nsec'}):
                raise ValueError(f'QoS {key} must be {{"sec": int, "nsec": int}}, not {value!r}')
            value = {'sec': operator.index(value['sec']), 'nsec': operator.index(value['nsec'])}
        elif key == 'depth':
            value = operator.index(value)
        else:
            value = bool(value)
        prof[key] = value
    return prof


# ------------------------------------------------------------- YAML like rosbag2


class _YamlDumper(yaml.SafeDumper):
    """Indents block sequences inside mappings, as yaml-cpp (rosbag2) does."""

    def increase_indent(self, flow: bool = False, indentless: bool = False):
        return super().increase_indent(flow, False)


def _dump_yaml(data: Any) -> str:
    return yaml.dump(data, Dumper=_YamlDumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=1000)


# ------------------------------------------------ message types and definitions

_PRIMITIVES = frozenset({
    'bool', 'byte', 'char', 'float32', 'float64', 'int8', 'uint8', 'int16', 'uint16',
    'int32', 'uint32', 'int64', 'uint64', 'string', 'wstring'})
# Same field-type pattern rosbag2's LocalMessageDefinitionSource uses.
_MSG_FIELD_TYPE_RE = re.compile(r'(?:^|\n)\s*([a-zA-Z0-9_/]+)(?:\[[^\]]*\])?\s+')
_NAME = r'[a-zA-Z][a-zA-Z0-9_]*'
_TYPE_RE = re.compile(rf'^({_NAME})/(?:({_NAME})/)?({_NAME})$')


def _split_type(msg_type: str) -> Tuple[str, str, str]:
    m = _TYPE_RE.match(msg_type) if isinstance(msg_type, str) else None
    if not m:
        raise ValueError(f'bad message type {msg_type!r}; expected "pkg/msg/Type"')
    return m.group(1), m.group(2) or 'msg', m.group(3)


def _normalize_type(msg_type: str) -> str:
    pkg, ns, name = _split_type(msg_type)
    return f'{pkg}/{ns}/{name}'


def _share_dirs() -> List[Path]:
    prefixes = os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep)
    dirs = [Path(p) / 'share' for p in prefixes if p]
    for prefix in (sys.prefix, sys.base_prefix, '/opt/ros/jazzy'):
        d = Path(prefix) / 'share'
        if d not in dirs:
            dirs.append(d)
    return dirs


def _interface_file(msg_type: str, ext: str) -> Optional[Path]:
    pkg, ns, name = _split_type(msg_type)
    for share in _share_dirs():
        f = share / pkg / ns / f'{name}.{ext}'
        if f.is_file():
            return f
    return None


@functools.lru_cache(maxsize=None)
def _local_definition(msg_type: str) -> Optional[str]:
    """Concatenated .msg text exactly as rosbag2 builds it, or None if a file is missing."""
    seen: set = set()

    def expand(type_name: str, depth: int) -> str:
        if depth <= 0:
            raise ValueError(f'message definition of {msg_type} nests too deep')
        f = _interface_file(type_name, 'msg')
        if f is None:
            raise FileNotFoundError(type_name)
        text = f.read_text(encoding='utf-8')
        pkg = _split_type(type_name)[0]
        deps = set()
        for m in _MSG_FIELD_TYPE_RE.finditer(text):
            t = m.group(1)
            if t not in _PRIMITIVES:
                deps.add(t if '/' in t else f'{pkg}/{t}')
        out = text
        for dep in sorted(deps):
            if dep not in seen:
                seen.add(dep)
                out += '\n' + '=' * 80 + f'\nMSG: {dep}\n' + expand(dep, depth - 1)
        return out

    try:
        return expand(msg_type, 50)
    except (FileNotFoundError, ValueError, OSError):
        return None


@functools.lru_cache(maxsize=None)
def _typestore():
    from rosbags.typesys import Stores, get_typestore
    return get_typestore(Stores.ROS2_JAZZY)


def _ensure_in_typestore(msg_type: str, definition: Optional[str]) -> bool:
    ts = _typestore()
    if msg_type in ts.types:
        return True
    if definition is None:
        return False
    from rosbags.typesys import get_types_from_msg
    try:
        ts.register(get_types_from_msg(definition, msg_type))
    except Exception:  # noqa: BLE001 - an unparsable definition just disables the fallback
        return False
    return msg_type in ts.types


@functools.lru_cache(maxsize=None)
def _type_info(msg_type: str) -> Tuple[str, str, bool]:
    """(schema text, RIHS01 type hash, rosbags can re-encode it) for a message type."""
    definition = _local_definition(msg_type)
    known = _ensure_in_typestore(msg_type, definition)
    if definition is None:
        if not known:
            raise ValueError(f'unknown message type {msg_type!r}: no .msg file under '
                             f'{[str(d) for d in _share_dirs()]} and not in rosbags\' '
                             'ros2_jazzy typestore')
        definition = _typestore().generate_msgdef(msg_type, ros_version=2)[0]
    type_hash = ''
    jf = _interface_file(msg_type, 'json')
    if jf is not None:
        try:
            for entry in json.loads(jf.read_text(encoding='utf-8')).get('type_hashes', []):
                if entry.get('type_name') == msg_type:
                    type_hash = entry['hash_string']
                    break
        except (ValueError, KeyError, OSError):
            type_hash = ''
    # Re-encode with rosbags only if its definition is the installed one (same RIHS01).
    canonical = known and (not type_hash or _typestore().hash_rihs01(msg_type) == type_hash)
    if not type_hash and known:
        type_hash = _typestore().hash_rihs01(msg_type)
    return definition, type_hash, canonical


@functools.lru_cache(maxsize=None)
def _message_class(msg_type: str):
    pkg, ns, name = _split_type(msg_type)
    return getattr(importlib.import_module(f'{pkg}.{ns}'), name)


def _type_of_message(msg: Any) -> str:
    cls = type(msg)
    parts = cls.__module__.split('.')
    if len(parts) < 2 or not hasattr(cls, 'get_fields_and_field_types'):
        raise TypeError(f'{cls.__qualname__} is not a ROS 2 message class')
    return f'{parts[0]}/{parts[1]}/{cls.__name__}'


def _canonical_cdr(raw: bytes, msg_type: str) -> bytes:
    """Re-encode rclpy's CDR bytes with zero padding and no trailing slack."""
    ts = _typestore()
    if raw[:4] != b'\x00\x01\x00\x00':
        return raw
    try:
        msgdef = ts.get_msgdef(msg_type)
        obj, _ = msgdef.deserialize_cdr_le(raw[4:], 0, msgdef.cls, ts)
        return bytes(ts.serialize_cdr(obj, msg_type))
    except Exception:  # noqa: BLE001 - rclpy's bytes are valid CDR; keep them verbatim
        return raw


# ------------------------------------------------------------------- writing


def _fsync_dir(path: Path) -> None:
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@dataclasses.dataclass
class _Topic:
    name: str
    msg_type: str
    definition: str
    type_hash: str
    canonical: bool
    qos: List[Dict[str, Any]]
    schema_id: int = 0
    channel_id: int = 0
    count: int = 0

    @property
    def qos_yaml(self) -> str:
        # The channel metadata holds the profiles as a YAML *string*
        # (rosbag2_storage::serialize_rclcpp_qos_vector); metadata.yaml v9 holds a list.
        return _dump_yaml(self.qos).rstrip('\n') if self.qos else '[]'


class BagWriter:
    """Writes one bag directory; use as a context manager.

    ``BagWriter(path)`` creates ``<path>.partial/`` at once and raises
    ``FileExistsError`` if ``path`` or ``<path>.partial`` exists, unless
    ``overwrite=True`` (the old bag is then replaced on close).  ``custom_data``
    (str -> str) goes into ``metadata.yaml``; ``compression`` is ``None``,
    ``'zstd'`` or ``'lz4'`` (MCAP chunk compression).  Not thread-safe.
    """

    def __init__(self, path: PathLike, *, overwrite: bool = False,
                 custom_data: Optional[Mapping[str, str]] = None,
                 compression: Optional[str] = None, chunk_size: int = 1 << 20):
        self.path = Path(path)
        if not self.path.name or self.path.name.endswith(PARTIAL_SUFFIX):
            raise ValueError(f'bad bag path {str(path)!r}')
        self.partial_path = self.path.with_name(self.path.name + PARTIAL_SUFFIX)
        self.custom_data = dict(custom_data or {})
        for k, v in self.custom_data.items():
            if not isinstance(k, str) or not isinstance(v, str):
                raise TypeError(f'custom_data must map str to str, got {k!r}: {v!r}')
        comp = {None: CompressionType.NONE, 'none': CompressionType.NONE,
                'zstd': CompressionType.ZSTD, 'lz4': CompressionType.LZ4}
        if compression not in comp:
            raise ValueError(f'compression must be None, "zstd" or "lz4", not {compression!r}')
        self._compression = comp[compression]
        self._chunk_size = int(chunk_size)
        self._overwrite = overwrite
        if not overwrite:
            for p in (self.path, self.partial_path):
                if os.path.lexists(p):
                    raise FileExistsError(f'{p} exists (pass overwrite=True to replace it)')
        elif self.partial_path.is_dir():
            shutil.rmtree(self.partial_path)
        elif os.path.lexists(self.partial_path):
            self.partial_path.unlink()
        self.path.parent.mkdir(parents=True, exist_ok=True)
        os.mkdir(self.partial_path)
        self.mcap_name = f'{self.path.name}_0.mcap'
        self._topics: Dict[str, _Topic] = {}
        self._schemas: Dict[str, int] = {}
        self._start = _INT64_MAX
        self._end = 0
        self._count = 0
        self._state = 'open'
        self._fh = open(self.partial_path / self.mcap_name, 'xb')
        self._writer = self._new_writer(self._fh, chunked=True, have_topics=True)

    # -- context manager
    def __enter__(self) -> 'BagWriter':
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()

    @property
    def closed(self) -> bool:
        """True after :meth:`close` or :meth:`abort`."""
        return self._state != 'open'

    def _new_writer(self, fh, *, chunked: bool, have_topics: bool) -> Writer:
        index = IndexType.CHUNK | IndexType.MESSAGE | IndexType.METADATA
        if not chunked:
            index = IndexType.METADATA
        w = Writer(fh, chunk_size=self._chunk_size, compression=self._compression,
                   index_types=index, use_chunking=chunked,
                   repeat_schemas=have_topics, repeat_channels=have_topics)
        w.start(profile='ros2', library=LIBRARY)
        return w

    def _register(self, writer: Writer, topic: _Topic, schemas: Dict[str, int]) -> None:
        if topic.msg_type not in schemas:
            schemas[topic.msg_type] = writer.register_schema(
                topic.msg_type, 'ros2msg', topic.definition.encode('utf-8'))
        topic.schema_id = schemas[topic.msg_type]
        topic.channel_id = writer.register_channel(
            topic.name, 'cdr', topic.schema_id,
            {'offered_qos_profiles': topic.qos_yaml, 'topic_type_hash': topic.type_hash})

    def _check_open(self) -> None:
        if self._state != 'open':
            raise RuntimeError(f'bag writer for {self.path} is {self._state}')

    def add_topic(self, name: str, msg_type: str,
                  qos: Union[str, Mapping[str, Any]] = 'reliable') -> None:
        """Declare a topic: ``msg_type`` like ``'sensor_msgs/msg/JointState'``.

        ``qos`` is ``'reliable'``, ``'best_effort'``, ``'transient_local'`` or a
        dict overriding fields of the offered profile (``reliability``,
        ``durability``, ``history``, ``depth``, ``deadline`` ...).
        """
        self._check_open()
        if not isinstance(name, str) or not name.startswith('/') or len(name) < 2:
            raise ValueError(f'topic name must be absolute ("/name"), not {name!r}')
        if name in self._topics:
            raise ValueError(f'topic {name} already added')
        msg_type = _normalize_type(msg_type)
        definition, type_hash, canonical = _type_info(msg_type)
        topic = _Topic(name, msg_type, definition, type_hash, canonical, [_qos_profile(qos)])
        self._register(self._writer, topic, self._schemas)
        self._topics[name] = topic

    def _topic(self, name: str) -> _Topic:
        self._check_open()
        try:
            return self._topics[name]
        except KeyError:
            raise KeyError(f'unknown topic {name!r}: call add_topic() first') from None

    def write(self, topic: str, msg: Any, t_ns: int) -> None:
        """Serialise an rclpy message object and write it at log time ``t_ns``."""
        top = self._topic(topic)
        got = _type_of_message(msg)
        if got != top.msg_type:
            raise TypeError(f'topic {topic} has type {top.msg_type}, got a {got}')
        from rclpy.serialization import serialize_message
        data = bytes(serialize_message(msg))
        self._write(top, _canonical_cdr(data, top.msg_type) if top.canonical else data, t_ns)

    def write_serialized(self, topic: str, data: bytes, t_ns: int) -> None:
        """Write already CDR-serialised bytes (stored verbatim) at log time ``t_ns``."""
        top = self._topic(topic)
        data = bytes(data)
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError('data is not CDR (no CDR encapsulation header)')
        self._write(top, data, t_ns)

    def _write(self, top: _Topic, data: bytes, t_ns: int) -> None:
        t = operator.index(t_ns)
        if not 0 <= t <= _INT64_MAX:
            raise ValueError(f't_ns={t} is outside [0, 2**63)')
        top.count += 1
        self._writer.add_message(top.channel_id, log_time=t, data=data, publish_time=t,
                                 sequence=top.count & 0xFFFFFFFF)
        self._count += 1
        self._start = min(self._start, t)
        self._end = max(self._end, t)

    def _metadata(self) -> Dict[str, Any]:
        start = self._start if self._count else _INT64_MAX
        duration = self._end - self._start if self._count else 0
        return {
            'version': METADATA_VERSION,
            'storage_identifier': 'mcap',
            'duration': {'nanoseconds': duration},
            'starting_time': {'nanoseconds_since_epoch': start},
            'message_count': self._count,
            'topics_with_message_count': [
                {'topic_metadata': {'name': t.name, 'type': t.msg_type,
                                    'serialization_format': 'cdr',
                                    'offered_qos_profiles': t.qos,
                                    'type_description_hash': t.type_hash},
                 'message_count': t.count}
                for t in self._topics.values()],
            'compression_format': '',
            'compression_mode': '',
            'relative_file_paths': [self.mcap_name],
            'files': [{'path': self.mcap_name,
                       'starting_time': {'nanoseconds_since_epoch': start},
                       'duration': {'nanoseconds': duration},
                       'message_count': self._count}],
            'custom_data': self.custom_data or None,
            'ros_distro': ROS_DISTRO,
        }

    def close(self) -> Path:
        """Finish the MCAP file, write metadata.yaml, and move the bag to its final name."""
        if self._state == 'closed':
            return self.path
        self._check_open()
        self._state = 'closing'
        try:
            if self._count == 0:
                # Nothing in a chunk: rewrite the (header-only) file unchunked so that
                # no empty ChunkIndex/Schema/Channel groups get SummaryOffsets.
                self._fh.seek(0)
                self._fh.truncate()
                self._writer = self._new_writer(self._fh, chunked=False,
                                                have_topics=bool(self._topics))
                schemas: Dict[str, int] = {}
                for t in self._topics.values():
                    self._register(self._writer, t, schemas)
            meta = self._metadata()
            self._writer.add_metadata('rosbag2', {'serialized_metadata': _dump_yaml(meta)})
            self._writer.finish()
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            tmp = self.partial_path / (METADATA_FILE + '.tmp')
            with open(tmp, 'w', encoding='utf-8') as f:
                f.write(_dump_yaml({'rosbag2_bagfile_information': meta}))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.partial_path / METADATA_FILE)
            _fsync_dir(self.partial_path)
            if self._overwrite and os.path.lexists(self.path):
                if self.path.is_dir() and not self.path.is_symlink():
                    shutil.rmtree(self.path)
                else:
                    self.path.unlink()
            os.rename(self.partial_path, self.path)
            _fsync_dir(self.path.parent)
        except BaseException:
            self._state = 'aborted'
            self._fh.close()
            raise
        self._state = 'closed'
        return self.path

    def abort(self) -> None:
        """Stop without finishing: ``<name>.partial/`` stays as an unfinished bag."""
        if self._state in ('closed', 'aborted'):
            return
        self._state = 'aborted'
        self._fh.close()


# ------------------------------------------------------------------- reading


@dataclasses.dataclass(frozen=True)
class BagMessage:
    """One message: ``topic``, ``msg_type``, log time ``t_ns`` and CDR ``data``."""

    topic: str
    msg_type: str
    t_ns: int
    data: bytes

    def decode(self) -> Any:
        """Deserialise ``data`` into the rclpy message object."""
        try:
            cls = _message_class(self.msg_type)
        except (ImportError, AttributeError, ValueError) as exc:
            raise BagError(None, f'cannot decode {self.topic} ({self.msg_type}): message '
                                 f'class not importable: {exc}') from exc
        from rclpy.serialization import deserialize_message
        try:
            return deserialize_message(self.data, cls)
        except Exception as exc:  # noqa: BLE001
            raise BagError(None, f'cannot decode {self.topic} at t={self.t_ns} as '
                                 f'{self.msg_type}: {exc}') from exc


def is_finished(path: PathLike) -> bool:
    """True if ``path`` is a bag directory that was closed (has metadata.yaml)."""
    p = Path(path)
    return (p.is_dir() and not p.name.endswith(PARTIAL_SUFFIX)
            and (p / METADATA_FILE).is_file())


def _load_metadata(bag_dir: Path) -> Dict[str, Any]:
    meta_path = bag_dir / METADATA_FILE
    try:
        doc = yaml.safe_load(meta_path.read_text(encoding='utf-8'))
    except (OSError, UnicodeDecodeError, yaml.YAMLError) as exc:
        raise BagError(meta_path, f'unreadable metadata: {exc}') from None
    info = doc.get('rosbag2_bagfile_information') if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(meta_path, 'no rosbag2_bagfile_information mapping')
    storage = info.get('storage_identifier')
    if storage != 'mcap':
        raise BagError(bag_dir, f'storage {storage!r} is not supported (only mcap)')
    if info.get('compression_mode') or info.get('compression_format'):
        raise BagError(bag_dir, 'file/message compressed bags are not supported')
    files = info.get('relative_file_paths')
    if not isinstance(files, list) or not files or not all(isinstance(f, str) for f in files):
        raise BagError(meta_path, 'relative_file_paths is missing or empty')
    return info


def _resolve(path: PathLike) -> Tuple[Path, List[Path], Optional[Dict[str, Any]]]:
    p = Path(path)
    if not p.exists():
        partial = p.with_name(p.name + PARTIAL_SUFFIX)
        if p.name and partial.is_dir():
            raise UnfinishedBagError(p, f'bag is unfinished: only {partial.name}/ exists '
                                        '(its writer was not closed)')
        raise BagError(p, 'no such bag (file or directory does not exist)')
    if p.is_dir():
        if p.name.endswith(PARTIAL_SUFFIX):
            raise UnfinishedBagError(p, 'bag is unfinished (.partial directory: its writer '
                                        'was not closed)')
        if not (p / METADATA_FILE).is_file():
            if any(p.glob('*.mcap')):
                raise UnfinishedBagError(p, 'bag is unfinished: .mcap present but no '
                                            'metadata.yaml (recording was not closed)')
            raise BagError(p, 'not a bag directory (no metadata.yaml)')
        info = _load_metadata(p)
        return p, [p / f for f in info['relative_file_paths']], info
    return p, [p], None


class _McapFile:
    """An MCAP file whose framing and summary were checked."""

    def __init__(self, path: Path):
        self.path = path
        try:
            self.fh = open(path, 'rb')
        except OSError as exc:
            raise BagError(path, f'cannot open: {exc.strerror or exc}') from None
        try:
            self._check()
            self.fh.seek(0)
            self.reader = SeekingReader(self.fh, validate_crcs=True)
            self.header = self.reader.get_header()
            self.summary = self.reader.get_summary()
        except BagError:
            self.fh.close()
            raise
        except Exception as exc:  # noqa: BLE001 - any parse failure means a corrupt file
            self.fh.close()
            raise BagError(path, f'corrupt MCAP file ({type(exc).__name__}: {exc})') from None
        if self.summary is None or self.summary.statistics is None:
            self.fh.close()
            raise BagError(path, 'MCAP file has no summary/statistics (not finalised)')

    def _check(self) -> None:
        fh = self.fh
        size = fh.seek(0, io.SEEK_END)
        fh.seek(0)
        head = fh.read(len(_MCAP_MAGIC))
        if head != _MCAP_MAGIC:
            raise BagError(self.path, 'not an MCAP file (bad magic at start)')
        if size < 2 * len(_MCAP_MAGIC) + _FOOTER_LEN:
            raise BagError(self.path, f'truncated MCAP file ({size} bytes)')
        fh.seek(size - len(_MCAP_MAGIC) - _FOOTER_LEN)
        tail = fh.read()
        footer, magic = tail[:_FOOTER_LEN], tail[_FOOTER_LEN:]
        if magic != _MCAP_MAGIC or footer[0] != 0x02 or \
                struct.unpack_from('<Q', footer, 1)[0] != _FOOTER_LEN - 9:
            raise BagError(self.path, 'truncated or unfinished MCAP file (no footer and '
                                      'end magic: it was cut or its writer did not finish)')
        summary_start, _, summary_crc = struct.unpack_from('<QQI', footer, 9)
        if summary_start == 0:
            raise BagError(self.path, 'MCAP file has no summary section')
        footer_pos = size - len(_MCAP_MAGIC) - _FOOTER_LEN
        if not len(_MCAP_MAGIC) < summary_start < footer_pos:
            raise BagError(self.path, 'corrupt MCAP footer (summary offset out of range)')
        if summary_crc:
            fh.seek(summary_start)
            crc = zlib.crc32(fh.read(footer_pos - summary_start) + footer[:_FOOTER_LEN - 4])
            if crc != summary_crc:
                raise BagError(self.path, 'corrupt MCAP summary (CRC mismatch)')

    def topics(self) -> Dict[str, Tuple[str, int]]:
        """topic -> (type, message count) from the summary."""
        s = self.summary
        out: Dict[str, Tuple[str, int]] = {}
        for cid, ch in s.channels.items():
            schema = s.schemas.get(ch.schema_id)
            msg_type = schema.name if schema is not None else ''
            n = s.statistics.channel_message_counts.get(cid, 0)
            prev = out.get(ch.topic)
            out[ch.topic] = (msg_type, n + (prev[1] if prev else 0))
        return out

    def close(self) -> None:
        self.fh.close()


def _open_all(files: List[Path]) -> List[_McapFile]:
    opened: List[_McapFile] = []
    try:
        for f in files:
            opened.append(_McapFile(f))
    except BaseException:
        for o in opened:
            o.close()
        raise
    return opened


def bag_info(path: PathLike) -> Dict[str, Any]:
    """Summary of a finished bag (directory or bare .mcap).

    Returns ``{'path', 'files', 'message_count', 'start_ns', 'end_ns',
    'duration_ns', 'topics': {name: {'type', 'count'}}, 'custom_data'}``;
    start/end are None for a bag without messages.
    """
    root, files, info = _resolve(path)
    opened = _open_all(files)
    try:
        topics: Dict[str, Dict[str, Any]] = {}
        count, start, end = 0, None, None
        for f in opened:
            st = f.summary.statistics
            count += st.message_count
            if st.message_count:
                t0, t1 = st.message_start_time, st.message_end_time
                start = t0 if start is None else min(start, t0)
                end = t1 if end is None else max(end, t1)
            for name, (msg_type, n) in f.topics().items():
                entry = topics.setdefault(name, {'type': msg_type, 'count': 0})
                entry['count'] += n
    finally:
        for f in opened:
            f.close()
    custom: Dict[str, str] = {}
    if info is not None:
        if info.get('message_count') != count:
            raise BagError(root, f"metadata.yaml says {info.get('message_count')} messages but "
                                 f'the MCAP summary counts {count}')
        for t in info.get('topics_with_message_count') or []:
            tm = t.get('topic_metadata', {}) if isinstance(t, dict) else {}
            name = tm.get('name')
            if name not in topics:
                topics[name] = {'type': tm.get('type', ''), 'count': 0}
        custom = dict(info.get('custom_data') or {})
    return {
        'path': str(root),
        'files': [str(f) for f in files],
        'message_count': count,
        'start_ns': start,
        'end_ns': end,
        'duration_ns': (end - start) if count else 0,
        'topics': topics,
        'custom_data': custom,
    }


def read_bag(path: PathLike) -> Iterator[BagMessage]:
    """Iterate over the messages of a finished bag in log-time order.

    The bag (directory or bare .mcap) is checked before the first message is
    returned; :class:`BagError` is raised for a missing, unfinished, truncated
    or corrupt bag (also mid-iteration if a chunk turns out corrupt).
    """
    _, files, _ = _resolve(path)
    for f in _open_all(files):
        f.close()
    return _iter_messages(files)


def _iter_messages(files: List[Path]) -> Iterator[BagMessage]:
    for path in files:
        f = _McapFile(path)
        try:
            for schema, channel, message in f.reader.iter_messages(log_time_order=True):
                yield BagMessage(channel.topic, schema.name if schema else '',
                                 message.log_time, bytes(message.data))
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 - any failure here means corrupt data
            raise BagError(path, f'corrupt MCAP data ({type(exc).__name__}: {exc})') from None
        finally:
            f.close()
