"""The strict message-order check of a bag, as ``mcap doctor --strict-message-order`` makes it."""

from __future__ import annotations

from collections import defaultdict
from typing import Dict, List

from mcap.records import Channel, Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk

from .format import PathLike
from .reader import bag_files


def check_message_order(path: PathLike) -> List[str]:
    """The order problems of a finished bag (directory or bare .mcap): ``[]`` if none.

    Checks what Foxglove's ``mcap doctor --strict-message-order`` checks, file by file in
    record order: every Message record, in a chunk or not, has a log time no older than
    any message before it in the file; a chunk's ``message_start_time`` /
    ``message_end_time`` are the earliest / latest log time it holds and it starts no
    earlier than the previous chunk ends; and (what pymcap-cli's doctor adds) the entries
    of every MessageIndex are sorted by log time and list the log times of its channel's
    messages in the chunk before it.  Raises :class:`~flexarm_payload.bag.BagError` for a
    bag that cannot be read.
    """
    problems: List[str] = []
    for f in bag_files(path):
        problems += [f'{f.name}: {p}' for p in _check_file(f)]
    return problems


def _check_file(path) -> List[str]:
    problems: List[str] = []
    topics: Dict[int, str] = {}
    latest = -1  # the newest log time so far in file order
    previous_chunk_end = -1
    in_chunk: Dict[int, List[int]] = defaultdict(list)  # channel -> log times in the last chunk
    with open(path, 'rb') as fh:
        for record in StreamReader(fh, emit_chunks=True, validate_crcs=True).records:
            if isinstance(record, Channel):
                topics[record.id] = record.topic
            elif isinstance(record, Message):
                latest = _check_message(record, latest, topics, problems)
            elif isinstance(record, Chunk):
                in_chunk.clear()
                times = []
                for inner in breakup_chunk(record, validate_crc=True):
                    if isinstance(inner, Channel):
                        topics[inner.id] = inner.topic
                    elif isinstance(inner, Message):
                        latest = _check_message(inner, latest, topics, problems)
                        in_chunk[inner.channel_id].append(inner.log_time)
                        times.append(inner.log_time)
                if times:
                    span = (min(times), max(times))
                    if (record.message_start_time, record.message_end_time) != span:
                        problems.append(f'chunk time range [{record.message_start_time}, '
                                        f'{record.message_end_time}] is not its messages\' {list(span)}')
                    if record.message_start_time < previous_chunk_end:
                        problems.append(f'chunk starting at {record.message_start_time} overlaps the '
                                        f'previous chunk, which ends at {previous_chunk_end}')
                    previous_chunk_end = max(previous_chunk_end, record.message_end_time)
            elif isinstance(record, MessageIndex):
                times = [t for t, _ in record.records]
                topic = topics.get(record.channel_id, record.channel_id)
                if times != sorted(times):
                    problems.append(f'message index of {topic} is not sorted by log time')
                if sorted(times) != sorted(in_chunk.get(record.channel_id, [])):
                    problems.append(f'message index of {topic} does not list the log times of its chunk')
    return problems


def _check_message(message: Message, latest: int, topics: Dict[int, str], problems: List[str]) -> int:
    if message.log_time < latest:
        problems.append(f'message on {topics.get(message.channel_id, message.channel_id)}: log time '
                        f'{message.log_time} is older than an earlier message\'s {latest}')
    return max(latest, message.log_time)
