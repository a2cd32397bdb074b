"""Writing bags: :class:`BagWriter` (crash-safe: ``<name>.partial/`` until closed, in log-time order)."""

from __future__ import annotations

import dataclasses
import functools
import heapq
import json
import operator
import os
import shutil
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Union

from mcap.writer import CompressionType, IndexType, Writer

from .format import (INT64_MAX, LIBRARY, METADATA_FILE, METADATA_VERSION, PARTIAL_SUFFIX, ROS_DISTRO,
                     PathLike, canonical_cdr, dump_yaml, normalize_type, qos_profile, type_info,
                     type_of_message)

#: how many messages the reorder buffer holds (see BagWriter)
DEFAULT_REORDER_DEPTH = 10_000


class LogTimeOrderError(ValueError):
    """A message came later than the writer's reorder buffer allows: its log time is older
    than a message already written to the file."""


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
        return _yaml_of_json(json.dumps(self.qos)).rstrip('\n') if self.qos else '[]'


@functools.lru_cache(maxsize=64)
def _yaml_of_json(text: str) -> str:
    """dump_yaml of the value of JSON ``text``, cached: a bag's channels share a few QoS
    profiles, and a YAML dump costs milliseconds per channel (a trial's bag is made in its
    critical path)."""
    return dump_yaml(json.loads(text))


class BagWriter:
    """Writes one bag directory; use as a context manager.

    ``BagWriter(path)`` creates ``<path>.partial/`` at once and raises
    ``FileExistsError`` if ``path`` or ``<path>.partial`` exists, unless
    ``overwrite=True`` (the old bag is then replaced on close).  ``custom_data``
    (str -> str) goes into ``metadata.yaml``; ``compression`` is ``None``,
    ``'zstd'`` or ``'lz4'`` (MCAP chunk compression).  Not thread-safe.

    Log-time order: the file holds its messages in non-decreasing log time (what
    ``mcap doctor --strict-message-order`` and ``ros2 bag play`` expect), ties in write
    order, whatever small disorder the caller has.  Written messages are held in a
    reorder buffer of ``reorder_depth`` messages; when it is full, the oldest (by log time,
    ties in write order) goes to the file, and :meth:`close` writes the rest.  So a message
    is accepted if fewer than ``reorder_depth`` of the messages written before it have a
    later log time, whatever their log times are (a stray far-future log time takes one
    place in the buffer, it does not flush it).  A message older than one already in the
    file raises :class:`LogTimeOrderError`, and nothing is written out of order.
    """

    def __init__(self, path: PathLike, *, overwrite: bool = False,
                 custom_data: Optional[Mapping[str, str]] = None,
                 compression: Optional[str] = None, chunk_size: int = 1 << 20,
                 reorder_depth: int = DEFAULT_REORDER_DEPTH):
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
        self._depth = operator.index(reorder_depth)
        if self._depth < 0:
            raise ValueError(f'reorder_depth must be >= 0, not {self._depth}')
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
        self._start = INT64_MAX
        self._end = 0
        self._count = 0
        # the reorder buffer of (log time, write index, channel id, data, sequence): a list in
        # write order until it first overflows, a heap from then on (a buffer that holds the
        # whole bag is sorted once when it is closed)
        self._held: List[tuple] = []
        self._heap = False
        self._flushed = -1  # log time of the last message written to the file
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
        msg_type = normalize_type(msg_type)
        definition, type_hash, canonical = type_info(msg_type)
        topic = _Topic(name, msg_type, definition, type_hash, canonical, [qos_profile(qos)])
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
        got = type_of_message(msg)
        if got != top.msg_type:
            raise TypeError(f'topic {topic} has type {top.msg_type}, got a {got}')
        from rclpy.serialization import serialize_message
        data = bytes(serialize_message(msg))
        self._write(top, canonical_cdr(data, top.msg_type) if top.canonical else data, t_ns)

    def write_serialized(self, topic: str, data: bytes, t_ns: int) -> None:
        """Write already CDR-serialised bytes (stored verbatim) at log time ``t_ns``."""
        top = self._topic(topic)
        data = bytes(data)
        if len(data) < 4 or data[0] != 0 or data[1] not in (0, 1):
            raise ValueError('data is not CDR (no CDR encapsulation header)')
        self._write(top, data, t_ns)

    def _write(self, top: _Topic, data: bytes, t_ns: int) -> None:
        t = operator.index(t_ns)
        if not 0 <= t <= INT64_MAX:
            raise ValueError(f't_ns={t} is outside [0, 2**63)')
        if t < self._flushed:
            raise LogTimeOrderError(
                f'{top.name}: log time {t} is older than {self._flushed}, already written to '
                f'{self.path}: {self._depth} or more messages with later log times came before '
                f'it (reorder_depth={self._depth})')
        top.count += 1
        entry = (t, self._count, top.channel_id, data, top.count & 0xFFFFFFFF)
        if self._heap:
            heapq.heappush(self._held, entry)
        else:
            self._held.append(entry)
        self._count += 1
        if t < self._start:
            self._start = t
        if t > self._end:
            self._end = t
        if len(self._held) > self._depth:
            self._flush(self._depth)

    def _flush(self, keep: int) -> None:
        """Write the oldest held messages to the file until ``keep`` are left."""
        held, add = self._held, self._writer.add_message
        if not keep:  # all of them: one sort, list or heap (ties stay in write order: the write index)
            held.sort()
            for t, _, channel_id, data, sequence in held:
                add(channel_id, t, data, t, sequence)
            if held:
                self._flushed = held[-1][0]
            held.clear()
            return
        if not self._heap:
            heapq.heapify(held)
            self._heap = True
        while len(held) > keep:
            t, _, channel_id, data, sequence = heapq.heappop(held)
            add(channel_id, t, data, t, sequence)
            self._flushed = t

    def _metadata(self) -> Dict[str, Any]:
        start = self._start if self._count else INT64_MAX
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
            self._flush(0)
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
            self._writer.add_metadata('rosbag2', {'serialized_metadata': dump_yaml(meta)})
            self._writer.finish()
            self._fh.flush()
            os.fsync(self._fh.fileno())
            self._fh.close()
            tmp = self.partial_path / (METADATA_FILE + '.tmp')
            with open(tmp, 'w', encoding='utf-8') as f:
                f.write(dump_yaml({'rosbag2_bagfile_information': meta}))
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
