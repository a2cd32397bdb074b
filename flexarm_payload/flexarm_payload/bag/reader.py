"""Reading bags through rosbags: :func:`read_bag`, :func:`bag_info`, :func:`is_finished`.

Each MCAP file is read with ``rosbags.rosbag2.Reader``, which checks the magic, the
footer, the summary offsets and every chunk's CRC (when its chunk is read), and takes the
counts and time range from the summary's statistics.  What it does not check, this module
adds: the footer's summary CRC (mcap's ``Writer`` writes one), that the message counts of
``metadata.yaml`` and of the MCAP summaries agree, and that every file named in
``metadata.yaml`` is a file of the bag directory.  The files of a bag are merged in log-time
order (rosbags reads a directory's files one after the other).
"""

from __future__ import annotations

import dataclasses
import heapq
import io
import operator
import struct
import zlib
from pathlib import Path, PurePath
from typing import Any, Dict, Iterator, List, Optional, Tuple

import yaml
from rosbags.rosbag2 import Reader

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
        """Deserialise ``data`` into the rclpy message object (an installed interface type only)."""
        try:
            cls = message_class(self.msg_type)
        except (ImportError, AttributeError, ValueError) as exc:
            raise BagError(None, f'cannot decode {self.topic} ({self.msg_type}): {exc}') from exc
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
    listed = [f.get('path') for f in info.get('files') or [] if isinstance(f, dict)]
    for name in files + listed:
        _inside(bag_dir, name)
    return info


def _inside(bag_dir: Path, name: Any) -> Path:
    """``bag_dir / name`` if ``name`` is a plain file name that stays in ``bag_dir``."""
    if not isinstance(name, str) or not name or PurePath(name).name != name \
            or name in ('.', '..'):
        raise BagError(bag_dir / METADATA_FILE, f'file {name!r} is not a file name in the bag '
                                                'directory (refused)')
    path = bag_dir / name
    if not path.resolve().is_relative_to(bag_dir.resolve()):
        raise BagError(bag_dir / METADATA_FILE, f'file {name!r} resolves to {path.resolve()}, '
                                                'outside the bag directory (refused)')
    return path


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
    if p.suffix != '.mcap':
        raise BagError(p, 'not a bag (a directory, or an MCAP file named *.mcap)')
    return p, [p], None


def _diagnose(path: Path, exc: Exception) -> BagError:
    """A one-line BagError for an MCAP file rosbags refused (or failed on)."""
    try:
        with open(path, 'rb') as fh:
            head = fh.read(len(MCAP_MAGIC))
            size = fh.seek(0, io.SEEK_END)
            fh.seek(max(0, size - len(MCAP_MAGIC)))
            tail = fh.read()
    except OSError as err:
        return BagError(path, f'cannot open: {err.strerror or err}')
    if head != MCAP_MAGIC:
        return BagError(path, 'not an MCAP file (bad magic at start)')
    if tail != MCAP_MAGIC or size < 2 * len(MCAP_MAGIC) + FOOTER_LEN:
        return BagError(path, f'truncated or unfinished MCAP file ({size} bytes, no footer and end '
                              'magic: it was cut or its writer did not finish)')
    return BagError(path, f'corrupt MCAP file ({exc})')


def _check_summary_crc(path: Path) -> None:
    """The footer's summary CRC (neither rosbags nor mcap's reader checks it)."""
    with open(path, 'rb') as fh:
        footer_pos = fh.seek(0, io.SEEK_END) - len(MCAP_MAGIC) - FOOTER_LEN
        fh.seek(footer_pos)
        footer = fh.read(FOOTER_LEN)
        summary_start, _, summary_crc = struct.unpack_from('<QQI', footer, 9)
        if summary_crc:
            fh.seek(summary_start)
            if zlib.crc32(fh.read(footer_pos - summary_start) + footer[:-4]) != summary_crc:
                raise BagError(path, 'corrupt MCAP summary (CRC mismatch)')


def _open(path: Path) -> Reader:
    """A rosbags reader of one finished MCAP file, open."""
    try:
        reader = Reader(path)
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags' ReaderError, or a parse failure
        raise _diagnose(path, exc) from None
    try:
        _check_summary_crc(path)
    except BaseException:
        reader.close()
        raise
    return reader


def bag_files(path: PathLike) -> List[Path]:
    """The MCAP files of a finished bag (directory or bare .mcap), each checked readable.

    Raises :class:`BagError` for a missing, unfinished, truncated or corrupt bag.
    """
    _, files, _ = _resolve(path)
    for f in files:
        _open(f).close()
    return files


def bag_info(path: PathLike) -> Dict[str, Any]:
    """Summary of a finished bag (directory or bare .mcap).

    Returns ``{'path', 'files', 'message_count', 'start_ns', 'end_ns',
    'duration_ns', 'topics': {name: {'type', 'count'}}, 'custom_data'}``;
    start/end are None for a bag without messages.
    """
    root, files, info = _resolve(path)
    topics: Dict[str, Dict[str, Any]] = {}
    count, start, end = 0, None, None
    for f in files:
        reader = _open(f)
        try:
            count += reader.message_count
            if reader.message_count:
                t0, t1 = reader.start_time, reader.end_time - 1  # rosbags: end is exclusive
                start = t0 if start is None else min(start, t0)
                end = t1 if end is None else max(end, t1)
            for conn in reader.connections:
                entry = topics.setdefault(conn.topic, {'type': conn.msgtype, 'count': 0})
                entry['count'] += conn.msgcount
        finally:
            reader.close()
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
    """Iterate over the messages of a finished bag in log-time order (ties in file order).

    The bag (directory or bare .mcap) is checked before the first message is
    returned; :class:`BagError` is raised for a missing, unfinished, truncated
    or corrupt bag (also mid-iteration if a chunk turns out corrupt).
    """
    files = bag_files(path)
    return heapq.merge(*(_messages(f) for f in files), key=operator.attrgetter('t_ns'))


def _messages(path: Path) -> Iterator[BagMessage]:
    reader = _open(path)
    try:
        for conn, t_ns, data in reader.messages():
            yield BagMessage(conn.topic, conn.msgtype, t_ns, bytes(data))
    except Exception as exc:  # noqa: BLE001 - any failure here means corrupt data
        raise BagError(path, f'corrupt MCAP data ({exc})') from None
    finally:
        reader.close()
