"""Tests for flexarm_payload.bag (a plain library: no nodes, no rclpy context).

Bags written by BagWriter are read back with independent readers (rosbags'
rosbag2 Reader, mcap-ros2-support, the mcap package) and checked with
pymcap-cli's doctor when it is installed.
"""

import json
import math
import os
import shutil
import struct
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml

PAYLOAD_PKG = Path(__file__).resolve().parents[1] / 'flexarm_payload'
sys.path.insert(0, str(PAYLOAD_PKG))

from flexarm_payload.bag import (  # noqa: E402
    PARTIAL_SUFFIX,
    BagError,
    BagMessage,
    BagWriter,
    UnfinishedBagError,
    bag_info,
    is_finished,
    read_bag,
)
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import JointState  # noqa: E402
from std_msgs.msg import Float64MultiArray, MultiArrayDimension  # noqa: E402

T0 = 1_700_000_000_123_456_789
N_JOINT = 20
N_PAYLOAD = 10
N_CLOCK = 20
TYPES = {
    '/joint_states': 'sensor_msgs/msg/JointState',
    '/payload_estimate': 'std_msgs/msg/Float64MultiArray',
    '/clock': 'rosgraph_msgs/msg/Clock',
}
QOS = {'/joint_states': 'reliable', '/payload_estimate': 'best_effort',
       '/clock': 'transient_local'}


def _stamp(msg_time, t_ns):
    msg_time.sec, msg_time.nanosec = divmod(t_ns, 1_000_000_000)


def make_messages():
    """(topic, t_ns, msg) in write order, with known timestamps and values."""
    out = []
    for i in range(N_JOINT):
        t = T0 + i * 10_000_000
        js = JointState()
        _stamp(js.header.stamp, t)
        js.header.frame_id = 'base_link'
        js.name = ['shoulder', 'elbow']
        js.position = [0.1 * i, math.sin(i)]
        js.velocity = [1.0, -0.5 * i]
        js.effort = [] if i % 2 == 0 else [2.0 * i, 3.0]  # empty trailing float64[] too
        out.append(('/joint_states', t, js))
    for i in range(N_PAYLOAD):
        t = T0 + 5_000_000 + i * 20_000_000
        fa = Float64MultiArray()
        fa.layout.dim = [MultiArrayDimension(label='mass_com', size=3, stride=3)]
        fa.layout.data_offset = 0
        fa.data = [1.5 + 0.01 * i, 0.02 * i, -0.03]
        out.append(('/payload_estimate', t, fa))
    for i in range(N_CLOCK):
        t = T0 + i * 10_000_000
        c = Clock()
        _stamp(c.clock, t)
        out.append(('/clock', t, c))
    return out


def write_bag(path, messages=None, **kwargs):
    messages = make_messages() if messages is None else messages
    with BagWriter(path, **kwargs) as w:
        for topic, msg_type in TYPES.items():
            w.add_topic(topic, msg_type, qos=QOS[topic])
        for topic, t, msg in messages:
            w.write(topic, msg, t)
    return messages


@pytest.fixture(scope='module')
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp('bags') / 'trial_0001'
    messages = write_bag(path, custom_data={'trial': '1', 'payload_kg': '1.5'})
    return path, messages


def _expected_sorted(messages):
    return sorted(messages, key=lambda m: m[1])  # stable: ties keep write order


def _pymcap_cli():
    exe = Path(sys.executable).with_name('pymcap-cli')
    if exe.exists():
        return str(exe)
    return shutil.which('pymcap-cli')


def _doctor(mcap_file):
    exe = _pymcap_cli()
    if exe is None:
        pytest.skip('pymcap-cli is not installed (pip install pymcap-cli==0.34.0)')
    proc = subprocess.run([exe, 'doctor', '--format', 'jsonl', str(mcap_file)],
                          capture_output=True, text=True, timeout=120)
    lines = [json.loads(line) for line in proc.stdout.splitlines() if line.startswith('{')]
    summary = [x for x in lines if x.get('type') == 'summary']
    assert summary, f'no doctor summary (rc={proc.returncode}): {proc.stdout}\n{proc.stderr}'
    findings = [x for x in lines if x.get('type') == 'finding']
    return proc.returncode, summary[-1], findings


# ------------------------------------------------------------------ layout


def test_layout_and_finished(written):
    path, _ = written
    assert sorted(p.name for p in path.iterdir()) == ['metadata.yaml', 'trial_0001_0.mcap']
    assert not path.with_name(path.name + PARTIAL_SUFFIX).exists()
    assert is_finished(path)


def test_metadata_yaml(written):
    path, messages = written
    doc = yaml.safe_load((path / 'metadata.yaml').read_text())
    info = doc['rosbag2_bagfile_information']
    ts = [t for _, t, _ in messages]
    assert info['version'] == 9
    assert info['storage_identifier'] == 'mcap'
    assert info['ros_distro'] == 'jazzy'
    assert info['message_count'] == len(messages) == N_JOINT + N_PAYLOAD + N_CLOCK
    assert info['starting_time'] == {'nanoseconds_since_epoch': min(ts)}
    assert info['duration'] == {'nanoseconds': max(ts) - min(ts)}
    assert info['relative_file_paths'] == ['trial_0001_0.mcap']
    assert info['files'] == [{'path': 'trial_0001_0.mcap',
                              'starting_time': {'nanoseconds_since_epoch': min(ts)},
                              'duration': {'nanoseconds': max(ts) - min(ts)},
                              'message_count': len(messages)}]
    assert info['compression_format'] == '' and info['compression_mode'] == ''
    assert info['custom_data'] == {'trial': '1', 'payload_kg': '1.5'}

    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    counts = {'/joint_states': N_JOINT, '/payload_estimate': N_PAYLOAD, '/clock': N_CLOCK}
    topics = {t['topic_metadata']['name']: t for t in info['topics_with_message_count']}
    assert set(topics) == set(TYPES)
    for name, entry in topics.items():
        tm = entry['topic_metadata']
        assert entry['message_count'] == counts[name]
        assert tm['type'] == TYPES[name]
        assert tm['serialization_format'] == 'cdr'
        assert tm['type_description_hash'] == store.hash_rihs01(TYPES[name])
        (qos,) = tm['offered_qos_profiles']  # v9: a list of profiles, not a string
        assert qos['reliability'] == ('best_effort' if QOS[name] == 'best_effort' else 'reliable')
        assert qos['durability'] == ('transient_local' if QOS[name] == 'transient_local'
                                     else 'volatile')
        assert qos['deadline'] == {'sec': 9223372036, 'nsec': 854775807}


# -------------------------------------------------------- independent readers


def _check_values(topic, got, want):
    """Compare a decoded message (rosbags or mcap_ros2 object) with the rclpy original."""
    if topic == '/joint_states':
        assert list(got.name) == list(want.name)
        assert got.header.frame_id == want.header.frame_id
        assert (got.header.stamp.sec, got.header.stamp.nanosec) == \
            (want.header.stamp.sec, want.header.stamp.nanosec)
        for field in ('position', 'velocity', 'effort'):
            assert list(getattr(got, field)) == pytest.approx(list(getattr(want, field)))
    elif topic == '/payload_estimate':
        assert [(d.label, d.size, d.stride) for d in got.layout.dim] == [('mass_com', 3, 3)]
        assert list(got.data) == pytest.approx(list(want.data))
    else:
        assert (got.clock.sec, got.clock.nanosec) == (want.clock.sec, want.clock.nanosec)


def test_rosbags_reader(written):
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore
    path, messages = written
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(path) as reader:
        assert reader.message_count == len(messages)
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == TYPES
        assert conns['/joint_states'].msgcount == N_JOINT
        assert conns['/payload_estimate'].msgcount == N_PAYLOAD
        assert conns['/clock'].msgcount == N_CLOCK
        assert conns['/payload_estimate'].ext.offered_qos_profiles[0].reliability.name == \
            'BEST_EFFORT'
        got = [(c.topic, t, store.deserialize_cdr(raw, c.msgtype))
               for c, t, raw in reader.messages()]
    want = _expected_sorted(messages)
    assert [(topic, t) for topic, t, _ in got] == [(topic, t) for topic, t, _ in want]
    for (topic, _, g), (_, _, w) in zip(got, want):
        _check_values(topic, g, w)


def test_mcap_ros2_reader(written):
    from mcap_ros2.reader import read_ros2_messages
    path, messages = written
    got = [(m.channel.topic, m.log_time_ns, m.ros_msg)
           for m in read_ros2_messages(str(path / 'trial_0001_0.mcap'))]
    want = _expected_sorted(messages)
    assert [(topic, t) for topic, t, _ in got] == [(topic, t) for topic, t, _ in want]
    for (topic, _, g), (_, _, w) in zip(got, want):
        _check_values(topic, g, w)


def test_mcap_records_follow_rosbag2(written):
    from mcap.reader import make_reader
    path, _ = written
    meta = yaml.safe_load((path / 'metadata.yaml').read_text())
    meta_inner = meta['rosbag2_bagfile_information']
    with open(path / 'trial_0001_0.mcap', 'rb') as f:
        reader = make_reader(f, validate_crcs=True)
        assert reader.get_header().profile == 'ros2'
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        for ch in summary.channels.values():
            schema = schemas[ch.schema_id]
            assert schema.name == TYPES[ch.topic]
            assert schema.encoding == 'ros2msg'
            assert ch.message_encoding == 'cdr'
            assert set(ch.metadata) == {'offered_qos_profiles', 'topic_type_hash'}
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
            assert isinstance(yaml.safe_load(ch.metadata['offered_qos_profiles']), list)
        js = next(s for s in schemas.values() if s.name == 'sensor_msgs/msg/JointState')
        text = js.data.decode()
        assert 'std_msgs/Header header' in text
        assert '\n' + '=' * 80 + '\nMSG: std_msgs/Header\n' in text
        assert '\n' + '=' * 80 + '\nMSG: builtin_interfaces/Time\n' in text
        records = list(reader.iter_metadata())
    assert [r.name for r in records] == ['rosbag2']
    assert yaml.safe_load(records[0].metadata['serialized_metadata']) == meta_inner


# ------------------------------------------------------------- our reader


def test_read_bag_roundtrip(written):
    path, messages = written
    want = _expected_sorted(messages)
    for source in (path, path / 'trial_0001_0.mcap', str(path)):
        got = list(read_bag(source))
        assert [(m.topic, m.t_ns, m.msg_type) for m in got] == \
            [(topic, t, TYPES[topic]) for topic, t, _ in want]
        for m, (_, _, msg) in zip(got, want):
            assert m.decode() == msg


def test_bag_info(written):
    path, messages = written
    ts = [t for _, t, _ in messages]
    for source in (path, path / 'trial_0001_0.mcap'):
        info = bag_info(source)
        assert info['message_count'] == len(messages)
        assert info['start_ns'] == min(ts) and info['end_ns'] == max(ts)
        assert info['duration_ns'] == max(ts) - min(ts)
        assert info['topics'] == {
            '/joint_states': {'type': TYPES['/joint_states'], 'count': N_JOINT},
            '/payload_estimate': {'type': TYPES['/payload_estimate'], 'count': N_PAYLOAD},
            '/clock': {'type': TYPES['/clock'], 'count': N_CLOCK},
        }
    assert bag_info(path)['custom_data'] == {'trial': '1', 'payload_kg': '1.5'}


def test_cdr_is_canonical_and_reproducible(written, tmp_path):
    """Stored CDR passes rosbags' strict size check and re-encodes to itself."""
    from rosbags.typesys import Stores, get_typestore
    store = get_typestore(Stores.ROS2_JAZZY)
    path, _ = written
    for m in read_bag(path):
        obj = store.deserialize_cdr(m.data, m.msg_type)
        assert bytes(store.serialize_cdr(obj, m.msg_type)) == m.data
    # The same content gives byte-identical files (rclpy's raw padding is not stable).
    write_bag(tmp_path / 'a' / 'trial')
    write_bag(tmp_path / 'b' / 'trial')
    for name in ('trial_0.mcap', 'metadata.yaml'):
        assert (tmp_path / 'a' / 'trial' / name).read_bytes() == \
            (tmp_path / 'b' / 'trial' / name).read_bytes()


def test_write_serialized_verbatim(tmp_path):
    from rclpy.serialization import serialize_message
    c = Clock()
    _stamp(c.clock, T0)
    raw = bytes(serialize_message(c))
    with BagWriter(tmp_path / 'raw') as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        w.write_serialized('/clock', raw, T0)
    (m,) = read_bag(tmp_path / 'raw')
    assert m.data == raw and m.t_ns == T0 and m.decode() == c


def test_empty_bags_are_valid(tmp_path):
    from rosbags.rosbag2 import Reader
    with BagWriter(tmp_path / 'no_msgs') as w:
        w.add_topic('/joint_states', 'sensor_msgs/msg/JointState')
    with BagWriter(tmp_path / 'no_topics'):
        pass
    for name, topics in (('no_msgs', {'/joint_states'}), ('no_topics', set())):
        info = bag_info(tmp_path / name)
        assert info['message_count'] == 0 and info['start_ns'] is None
        assert set(info['topics']) == topics
        assert list(read_bag(tmp_path / name)) == []
        with Reader(tmp_path / name) as reader:
            assert reader.message_count == 0
            assert {c.topic for c in reader.connections} == topics


# ----------------------------------------------------------- MCAP validator


def test_doctor_passes(written, tmp_path):
    path, _ = written
    with BagWriter(tmp_path / 'no_msgs') as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    with BagWriter(tmp_path / 'no_topics'):
        pass
    for f in (path / 'trial_0001_0.mcap', tmp_path / 'no_msgs' / 'no_msgs_0.mcap',
              tmp_path / 'no_topics' / 'no_topics_0.mcap'):
        rc, summary, findings = _doctor(f)
        bad = [x for x in findings if x['severity'] in ('error', 'warning')]
        assert rc == 0 and summary['errors'] == 0 and summary['warnings'] == 0, bad


def test_doctor_flags_default_mcap_writer(tmp_path):
    """Root cause: mcap's default IndexType.ALL gives an offset to an empty AttachmentIndex."""
    from mcap.writer import Writer
    f = tmp_path / 'default.mcap'
    with open(f, 'wb') as fh:
        w = Writer(fh)
        w.start(profile='ros2', library='default-options')
        sid = w.register_schema('rosgraph_msgs/msg/Clock', 'ros2msg',
                                b'builtin_interfaces/Time clock')
        cid = w.register_channel('/clock', 'cdr', sid)
        w.add_message(cid, log_time=1, data=b'\x00\x01\x00\x00' + bytes(8), publish_time=1)
        w.finish()
    rc, _, findings = _doctor(f)
    codes = {(x['code'], x['message'].rsplit(' ', 1)[-1]) for x in findings
             if x['severity'] == 'error'}
    assert ('SUMMARY_OFFSET_WITHOUT_GROUP', 'AttachmentIndex') in codes
    assert rc != 0


# ---------------------------------------------------- broken and missing bags


def test_truncated_mcap(written, tmp_path):
    path, _ = written
    data = (path / 'trial_0001_0.mcap').read_bytes()
    bare = tmp_path / 'half.mcap'
    bare.write_bytes(data[:len(data) // 2])
    in_dir = tmp_path / 'half_bag'
    shutil.copytree(path, in_dir)
    (in_dir / 'trial_0001_0.mcap').write_bytes(data[:len(data) // 2])
    for p in (bare, in_dir):
        with pytest.raises(BagError, match='truncated') as e1:
            list(read_bag(p))
        with pytest.raises(BagError, match='truncated') as e2:
            bag_info(p)
        assert 'half' in str(e1.value) and 'half' in str(e2.value)  # names the file


@pytest.mark.parametrize('content', [b'', b'garbage' * 100, os.urandom(4096),
                                     b'\x89MCAP0\r\n' + b'\x00' * 100])
def test_garbage_file(tmp_path, content):
    f = tmp_path / 'garbage.mcap'
    f.write_bytes(content)
    with pytest.raises(BagError) as e1:
        list(read_bag(f))
    with pytest.raises(BagError) as e2:
        bag_info(f)
    for e in (e1, e2):
        assert str(f) in str(e.value)
        assert any(w in e.value.reason for w in ('not an MCAP', 'truncated', 'corrupt'))


def test_corrupt_chunk_detected(written, tmp_path):
    path, _ = written
    shutil.copytree(path, tmp_path / 'bad')
    f = tmp_path / 'bad' / 'trial_0001_0.mcap'
    data = bytearray(f.read_bytes())
    pos = data.find(struct.pack('<d', 1.5 + 0.01 * 3))  # a payload sample, in a chunk
    assert pos > 0
    data[pos] ^= 0xFF
    f.write_bytes(bytes(data))
    with pytest.raises(BagError, match='corrupt'):
        list(read_bag(tmp_path / 'bad'))


def test_bad_metadata_and_missing(tmp_path, written):
    path, _ = written
    with pytest.raises(BagError, match='no such bag'):
        bag_info(tmp_path / 'nope')
    with pytest.raises(BagError, match='no such bag'):
        read_bag(tmp_path / 'nope')
    shutil.copytree(path, tmp_path / 'badmeta')
    (tmp_path / 'badmeta' / 'metadata.yaml').write_text('{{{ not: yaml')
    with pytest.raises(BagError, match='metadata'):
        bag_info(tmp_path / 'badmeta')
    (tmp_path / 'empty_dir').mkdir()
    with pytest.raises(BagError, match='not a bag directory'):
        read_bag(tmp_path / 'empty_dir')


# ------------------------------------------------------------ unfinished bags


CRASH_SCRIPT = textwrap.dedent('''
    import os, sys
    sys.path.insert(0, {pkg!r})
    from flexarm_payload.bag import BagWriter
    from rosgraph_msgs.msg import Clock
    out = sys.argv[1]
    with BagWriter(os.path.join(out, 'trial_1')) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for i in range(50):
            w.write('/clock', Clock(), 1000 + i)
    w = BagWriter(os.path.join(out, 'trial_2'))
    w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    for i in range(50):
        w.write('/clock', Clock(), 2000 + i)
    os._exit(3)  # simulated crash: no close, no finally, no atexit
''')


def test_crash_leaves_unfinished_bag_recognisable(tmp_path, ros_env):
    script = tmp_path / 'crash.py'
    script.write_text(CRASH_SCRIPT.format(pkg=str(PAYLOAD_PKG)))
    proc = subprocess.run([sys.executable, str(script), str(tmp_path)], env=ros_env,
                          capture_output=True, text=True, timeout=120)
    assert proc.returncode == 3, proc.stderr
    # The finished trial is complete and readable.
    assert is_finished(tmp_path / 'trial_1')
    assert bag_info(tmp_path / 'trial_1')['message_count'] == 50
    assert len(list(read_bag(tmp_path / 'trial_1'))) == 50
    # The crashed one never got its final name nor a metadata.yaml.
    partial = tmp_path / ('trial_2' + PARTIAL_SUFFIX)
    assert not (tmp_path / 'trial_2').exists()
    assert partial.is_dir() and not (partial / 'metadata.yaml').exists()
    assert not is_finished(partial)
    for p in (tmp_path / 'trial_2', partial):
        with pytest.raises(UnfinishedBagError, match='unfinished'):
            read_bag(p)
        with pytest.raises(UnfinishedBagError, match='unfinished'):
            bag_info(p)
    with pytest.raises(BagError, match='truncated|unfinished'):
        bag_info(partial / 'trial_2_0.mcap')
    from rosbags.rosbag2 import Reader
    with pytest.raises(Exception):  # other tools do not take it for a bag either
        Reader(partial).open()


def test_exception_in_with_block_aborts(tmp_path):
    with pytest.raises(RuntimeError, match='trial failed'):
        with BagWriter(tmp_path / 'trial') as w:
            w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            w.write('/clock', Clock(), 1)
            raise RuntimeError('trial failed')
    assert w.closed
    assert not (tmp_path / 'trial').exists()
    with pytest.raises(UnfinishedBagError):
        list(read_bag(tmp_path / 'trial'))


def test_exists_and_overwrite(tmp_path):
    write_bag(tmp_path / 'b', make_messages()[:3])
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'b')
    w = BagWriter(tmp_path / 'b', overwrite=True)
    assert bag_info(tmp_path / 'b')['message_count'] == 3  # old bag kept until close
    w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
    w.write('/clock', Clock(), 5)
    w.close()
    info = bag_info(tmp_path / 'b')
    assert info['message_count'] == 1 and set(info['topics']) == {'/clock'}
    assert not (tmp_path / ('b' + PARTIAL_SUFFIX)).exists()
    # A stale .partial blocks a new writer unless overwrite=True.
    BagWriter(tmp_path / 'c').abort()
    with pytest.raises(FileExistsError):
        BagWriter(tmp_path / 'c')
    with BagWriter(tmp_path / 'c', overwrite=True):
        pass
    assert is_finished(tmp_path / 'c')


def test_writer_rejects_misuse(tmp_path):
    with BagWriter(tmp_path / 'm') as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        with pytest.raises(ValueError):
            w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        with pytest.raises(ValueError):
            w.add_topic('no_slash', 'rosgraph_msgs/msg/Clock')
        with pytest.raises(ValueError):
            w.add_topic('/x', 'not a type')
        with pytest.raises(ValueError):
            w.add_topic('/x', 'nonexistent_msgs/msg/Nothing')
        with pytest.raises(ValueError):
            w.add_topic('/x', 'std_msgs/msg/Float64MultiArray', qos='sometimes')
        with pytest.raises(KeyError):
            w.write('/unknown', Clock(), 1)
        with pytest.raises(TypeError):
            w.write('/clock', JointState(), 1)
        with pytest.raises(ValueError):
            w.write('/clock', Clock(), -1)
        with pytest.raises(ValueError):
            w.write_serialized('/clock', b'\xff\xff', 1)
    with pytest.raises(RuntimeError):
        w.write('/clock', Clock(), 2)


def test_qos_dict_and_short_type_name(tmp_path):
    with BagWriter(tmp_path / 'q') as w:
        w.add_topic('/payload_estimate', 'std_msgs/Float64MultiArray',
                    qos={'reliability': 'best_effort', 'history': 'keep_last', 'depth': 5})
    info = yaml.safe_load((tmp_path / 'q' / 'metadata.yaml').read_text())
    (tm,) = [t['topic_metadata'] for t in info['rosbag2_bagfile_information']
             ['topics_with_message_count']]
    assert tm['type'] == 'std_msgs/msg/Float64MultiArray'
    (qos,) = tm['offered_qos_profiles']
    assert (qos['reliability'], qos['history'], qos['depth']) == ('best_effort', 'keep_last', 5)


def test_library_created_no_ros_context(tmp_path):
    """Writing and reading a bag creates no ROS context (in a fresh process: under xdist an earlier
    test file of this worker may have initialised rclpy)."""
    code = ("import rclpy, sys\n"
            "from flexarm_payload.bag import BagWriter, read_bag\n"
            "with BagWriter(sys.argv[1]) as w:\n"
            "    w.add_topic('/x', 'std_msgs/msg/Float64MultiArray')\n"
            "list(read_bag(sys.argv[1]))\n"
            "assert not rclpy.ok()\n")
    proc = subprocess.run([sys.executable, '-c', code, str(tmp_path / 'b')], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr


# ------------------------------------------- what the reader adds to rosbags


def test_corrupt_summary_detected(written, tmp_path):
    """rosbags does not check the footer's summary CRC: the reader does."""
    path, _ = written
    shutil.copytree(path, tmp_path / 'bad')
    f = tmp_path / 'bad' / 'trial_0001_0.mcap'
    data = bytearray(f.read_bytes())
    summary_start = struct.unpack_from('<Q', data, len(data) - 8 - 29 + 9)[0]
    pos = data.index(b'/payload_estimate', summary_start)  # a channel record of the summary
    data[pos + 1] ^= 0x01  # '/qayload_estimate'
    f.write_bytes(bytes(data))
    for call in (bag_info, lambda p: list(read_bag(p))):
        with pytest.raises(BagError, match=r'corrupt MCAP summary \(CRC mismatch\)'):
            call(tmp_path / 'bad')


def test_metadata_count_must_match_the_mcap_summary(written, tmp_path):
    path, messages = written
    shutil.copytree(path, tmp_path / 'bad')
    meta = tmp_path / 'bad' / 'metadata.yaml'
    meta.write_text(meta.read_text().replace(f'message_count: {len(messages)}\n',
                                             f'message_count: {len(messages) + 1}\n', 1))
    with pytest.raises(BagError, match=f'metadata.yaml says {len(messages) + 1} messages but the MCAP '
                                       f'summary counts {len(messages)}'):
        bag_info(tmp_path / 'bad')


def test_files_of_a_bag_are_merged_in_log_time_order(tmp_path):
    """A bag of two MCAP files whose times interleave reads as one log-time ordered stream."""
    def clock(t):
        c = Clock()
        _stamp(c.clock, t)
        return c
    for name, times in (('a', [1, 4, 5]), ('b', [2, 3, 6])):
        with BagWriter(tmp_path / name) as w:
            w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
            for t in times:
                w.write('/clock', clock(t), t)
    bag = tmp_path / 'split'
    shutil.copytree(tmp_path / 'a', bag)
    shutil.copy(tmp_path / 'b' / 'b_0.mcap', bag / 'b_0.mcap')
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    info = meta['rosbag2_bagfile_information']
    info['relative_file_paths'] = ['a_0.mcap', 'b_0.mcap']
    info['message_count'] = 6
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    assert [m.t_ns for m in read_bag(bag)] == [1, 2, 3, 4, 5, 6]
    assert [m.decode().clock.nanosec for m in read_bag(bag)] == [1, 2, 3, 4, 5, 6]
    got = bag_info(bag)
    assert (got['message_count'], got['start_ns'], got['end_ns']) == (6, 1, 6)
    assert got['topics'] == {'/clock': {'type': 'rosgraph_msgs/msg/Clock', 'count': 6}}


def _point_metadata_at(bag, name):
    meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
    meta['rosbag2_bagfile_information']['relative_file_paths'] = [name]
    (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))


@pytest.mark.parametrize('kind', ['dotdot', 'absolute', 'subdir', 'symlink_out', 'files_entry'])
def test_file_names_outside_the_bag_directory_are_refused(written, tmp_path, kind):
    path, _ = written
    outside = tmp_path / 'outside_0.mcap'
    shutil.copy(path / 'trial_0001_0.mcap', outside)
    bag = tmp_path / 'deep' / 'er' / 'bag'
    shutil.copytree(path, bag)
    if kind == 'dotdot':
        _point_metadata_at(bag, '../../../outside_0.mcap')
    elif kind == 'absolute':
        _point_metadata_at(bag, str(outside))
    elif kind == 'subdir':
        _point_metadata_at(bag, 'sub/trial_0001_0.mcap')
    elif kind == 'symlink_out':
        (bag / 'trial_0001_0.mcap').unlink()
        (bag / 'trial_0001_0.mcap').symlink_to(outside)
    else:  # the files: list names a path outside too
        meta = yaml.safe_load((bag / 'metadata.yaml').read_text())
        meta['rosbag2_bagfile_information']['files'][0]['path'] = '../outside_0.mcap'
        (bag / 'metadata.yaml').write_text(yaml.safe_dump(meta))
    for call in (bag_info, read_bag):
        with pytest.raises(BagError, match=r'(outside the bag directory|not a file name in the bag '
                                           r'directory) \(refused\)') as err:
            call(bag)
        assert str(bag / 'metadata.yaml') in str(err.value)


@pytest.mark.parametrize('msg_type', ['this/msg/Zen', 'os/msg/system', 'antigravity/msg/Fly',
                                      'std_msgs/msg/NoSuchType', 'std_srvs/srv/Trigger'])
def test_message_class_imports_only_installed_interfaces(msg_type):
    from flexarm_payload.bag import message_class
    module = msg_type.split('/')[0]
    before = module in sys.modules
    with pytest.raises(ValueError, match='not a message type of an installed interface package'):
        message_class(msg_type)
    assert (module in sys.modules) == before  # nothing imported
    with pytest.raises(BagError, match='refused, nothing imported'):
        BagMessage('/x', msg_type, 0, b'\x00\x01\x00\x00').decode()
    assert message_class('std_msgs/msg/Float64MultiArray') is Float64MultiArray


def test_a_bare_file_must_be_an_mcap_file(written, tmp_path):
    path, _ = written
    for name in ('trial.db3', 'trial.bin'):  # rosbags would open a .db3 with its sqlite3 reader
        shutil.copy(path / 'trial_0001_0.mcap', tmp_path / name)
        with pytest.raises(BagError, match=r'not a bag \(a directory, or an MCAP file named \*.mcap\)'):
            bag_info(tmp_path / name)
