"""Reading bags: :func:`read_bag`, :func:`bag_info`, :func:`is_finished` (finished bags only)."""

from __future__ import annotations

import dataclasses
import io
import struct
import zlib
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple

import yaml
from mcap.reader import SeekingReader

from .format import (FOOTER_LEN, MCAP_MAGIC, METADATA_FILE, PARTIAL_SUFFIX, BagError, PathLike,
                     UnfinishedBagError, message_class)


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
            cls = message_class(self.msg_type)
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
        head = fh.read(len(MCAP_MAGIC))
        if head != MCAP_MAGIC:
            raise BagError(self.path, 'not an MCAP file (bad magic at start)')
        if size < 2 * len(MCAP_MAGIC) + FOOTER_LEN:
            raise BagError(self.path, f'truncated MCAP file ({size} bytes)')
        fh.seek(size - len(MCAP_MAGIC) - FOOTER_LEN)
        tail = fh.read()
        footer, magic = tail[:FOOTER_LEN], tail[FOOTER_LEN:]
        if magic != MCAP_MAGIC or footer[0] != 0x02 or \
                struct.unpack_from('<Q', footer, 1)[0] != FOOTER_LEN - 9:
            raise BagError(self.path, 'truncated or unfinished MCAP file (no footer and '
                                      'end magic: it was cut or its writer did not finish)')
        summary_start, _, summary_crc = struct.unpack_from('<QQI', footer, 9)
        if summary_start == 0:
            raise BagError(self.path, 'MCAP file has no summary section')
        footer_pos = size - len(MCAP_MAGIC) - FOOTER_LEN
        if not len(MCAP_MAGIC) < summary_start < footer_pos:
            raise BagError(self.path, 'corrupt MCAP footer (summary offset out of range)')
        if summary_crc:
            fh.seek(summary_start)
            crc = zlib.crc32(fh.read(footer_pos - summary_start) + footer[:FOOTER_LEN - 4])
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
