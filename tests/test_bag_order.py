"""Bags in log-time order (issue 10, "Bags"): the writer's reorder buffer and our strict-order check.

The file order is read with mcap's StreamReader (records as they are in the file), independent
of :func:`check_message_order`, which is itself checked on files written out of order on purpose.
"""

import random

import pytest
from mcap.records import Message, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import Writer
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from flexarm_payload.bag import (DEFAULT_REORDER_DEPTH, BagWriter, LogTimeOrderError, bag_info,
                                 check_message_order, read_bag)

MS = 1_000_000
CLOCK_CDR = b'\x00\x01\x00\x00' + bytes(8)


def _file_order(mcap_file):
    """(channel id, log time) of every message in file order, and the message index entries."""
    messages, indexes = [], []
    with open(mcap_file, 'rb') as fh:
        for record in StreamReader(fh).records:
            if isinstance(record, Message):
                messages.append((record.channel_id, record.log_time))
            elif isinstance(record, MessageIndex):
                indexes.append([t for t, _ in record.records])
    return messages, indexes


def _trial_like(n):
    """What the search's recorder hands its writer: per sample k the plant's four topics at k ms,
    then the command and diagnostics answering sample k, which may arrive after the next sample."""
    rows = []
    for k in range(n + 1):
        rows += [(topic, k * MS) for topic in ('/clock', '/strain_gauges', '/tip_position', '/joint_states')]
        if k > 0:  # the answers to sample k - 1 arrive after sample k
            rows += [('/effort_controller/commands', (k - 1) * MS), ('/controller/diagnostics', (k - 1) * MS)]
    return rows


def _write_rows(path, rows, **kwargs):
    with BagWriter(path, chunk_size=2048, **kwargs) as w:
        for topic in dict.fromkeys(t for t, _ in rows):
            w.add_topic(topic, 'rosgraph_msgs/msg/Clock')
        for i, (topic, t) in enumerate(rows):
            c = Clock()
            c.clock.sec, c.clock.nanosec = divmod(i, 10**9)  # the write index, to check ties
            w.write(topic, c, t)
    return path


def test_writer_puts_a_trial_with_late_answers_in_log_time_order(tmp_path):
    rows = _trial_like(300)
    bag = _write_rows(tmp_path / 'trial', rows)
    messages, indexes = _file_order(bag / 'trial_0.mcap')
    times = [t for _, t in messages]
    assert len(times) == len(rows) and times == sorted(times)  # several chunks, in order across them
    assert all(ix == sorted(ix) for ix in indexes) and len(indexes) > 7
    assert check_message_order(bag) == []
    # ties keep the write order; rosbags' reader gives the same order
    got = [(m.topic, m.t_ns, m.decode().clock.nanosec) for m in read_bag(bag)]
    want = sorted(((topic, t, i) for i, (topic, t) in enumerate(rows)), key=lambda r: r[1])
    assert got == want


def test_writer_sorts_shuffled_input_within_the_buffer(tmp_path):
    rng = random.Random(10)
    base = [('/a' if i % 3 else '/b', 1_700_000_000 * 10**9 + i * MS) for i in range(2000)]
    # every message moved by up to 50 ms (50 places): well inside the default buffer
    shuffled = sorted(base, key=lambda r: r[1] + rng.uniform(-50, 50) * MS)
    assert shuffled != base
    bag = _write_rows(tmp_path / 'shuffled', shuffled, compression='zstd')
    messages, indexes = _file_order(bag / 'shuffled_0.mcap')
    assert [t for _, t in messages] == sorted(t for _, t in base)
    assert all(ix == sorted(ix) for ix in indexes)
    assert check_message_order(bag) == []
    info = bag_info(bag)
    assert (info['start_ns'], info['end_ns'], info['message_count']) == (base[0][1], base[-1][1], 2000)


def test_a_message_older_than_one_already_written_is_refused(tmp_path):
    with BagWriter(tmp_path / 'late', reorder_depth=2) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for t in (100, 95, 200, 190):  # the buffer holds two: 95 and 100 go to the file
            w.write_serialized('/clock', CLOCK_CDR, t * MS)
        with pytest.raises(LogTimeOrderError, match=r'/clock: log time 99000000 is older than 100000000'):
            w.write_serialized('/clock', CLOCK_CDR, 99 * MS)  # three later ones came before it
        w.write_serialized('/clock', CLOCK_CDR, 100 * MS)  # a tie with the last one written is fine
    assert [m.t_ns for m in read_bag(tmp_path / 'late')] == [95 * MS, 100 * MS, 100 * MS, 190 * MS, 200 * MS]
    assert bag_info(tmp_path / 'late')['message_count'] == 5  # the refused one is not counted
    assert check_message_order(tmp_path / 'late') == []


def test_a_stray_far_future_log_time_does_not_flush_the_buffer(tmp_path):
    """E.g. a command logged at the previous trial's last /clock (the demo's trial_006 on main):
    it takes one place in the buffer, the messages after it are still put in order."""
    stray = 3_000 * MS
    with BagWriter(tmp_path / 'stray', reorder_depth=3) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for t in (stray, 1, 3, 2, 5, 4, 6):
            w.write_serialized('/clock', CLOCK_CDR, t)
    assert [m.t_ns for m in read_bag(tmp_path / 'stray')] == [1, 2, 3, 4, 5, 6, stray]
    assert check_message_order(tmp_path / 'stray') == []


def test_depth_zero_writes_at_once_and_refuses_any_disorder(tmp_path):
    with BagWriter(tmp_path / 'strict', reorder_depth=0) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        w.write_serialized('/clock', CLOCK_CDR, 2)
        with pytest.raises(LogTimeOrderError):
            w.write_serialized('/clock', CLOCK_CDR, 1)
    with pytest.raises(ValueError, match='reorder_depth'):
        BagWriter(tmp_path / 'negative', reorder_depth=-1)
    assert DEFAULT_REORDER_DEPTH == 10_000


def test_the_writer_still_types_checks_and_sorts_rclpy_messages(tmp_path):
    with BagWriter(tmp_path / 'typed') as w:
        w.add_topic('/effort_controller/commands', 'std_msgs/msg/Float64MultiArray')
        for t in (3, 1, 2):
            w.write('/effort_controller/commands', Float64MultiArray(data=[float(t)]), t * MS)
    assert [m.decode().data.tolist() for m in read_bag(tmp_path / 'typed')] == [[1.0], [2.0], [3.0]]


# ----------------------------------------------------------------- the check itself


def _raw_mcap(path, log_times, chunk_size=1 << 20):
    """An MCAP file with messages in the given order, written by mcap's Writer as it is."""
    with open(path, 'wb') as fh:
        w = Writer(fh, chunk_size=chunk_size)
        w.start(profile='ros2', library='test')
        sid = w.register_schema('rosgraph_msgs/msg/Clock', 'ros2msg', b'builtin_interfaces/Time clock')
        cid = w.register_channel('/clock', 'cdr', sid)
        for t in log_times:
            w.add_message(cid, log_time=t, data=CLOCK_CDR, publish_time=t)
        w.finish()
    return path


def test_check_finds_messages_out_of_order_in_a_chunk_and_an_unsorted_index(tmp_path):
    problems = check_message_order(_raw_mcap(tmp_path / 'one_chunk.mcap', [1, 3, 2, 4]))
    assert any('/clock: log time 2 is older than an earlier message\'s 3' in p for p in problems), problems
    assert any('message index of /clock is not sorted' in p for p in problems), problems
    assert all(p.startswith('one_chunk.mcap: ') for p in problems)


def test_check_finds_overlapping_chunks(tmp_path):
    # chunks of about two messages each: [10, 20] then [15, 30]
    problems = check_message_order(_raw_mcap(tmp_path / 'chunks.mcap', [10, 20, 15, 30], chunk_size=200))
    assert any('overlaps the previous chunk, which ends at 20' in p for p in problems), problems
    assert any('log time 15 is older' in p for p in problems), problems


def test_check_passes_a_file_in_order(tmp_path):
    assert check_message_order(_raw_mcap(tmp_path / 'ok.mcap', [1, 1, 2, 5, 9], chunk_size=60)) == []
