# Copyright 2026 The multiagent_ptc Authors
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""
MCAP bags in the rosbag2 Jazzy layout (multiagent_ptc.bag).

Definitions, writer, reader, recovery, CLI.

Messages are compared by value (rosbags' deserialize_cdr), never by serialized bytes.
"""

import argparse
import dataclasses
import json
import os
from pathlib import Path
import random
import signal
import subprocess
import sys
import textwrap
import time

from mcap.reader import make_reader
from multiagent_ptc.bag import (
    bag_info,
    BagError,
    BagWriter,
    message_definition,
    qos_profile_yaml,
    read_bag,
    recover,
    type_description_hash,
)
from multiagent_ptc.bag.metadata import read_metadata, write_metadata
from multiagent_ptc.cli import bag as bag_commands
import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.rosbag2 import Reader as Rosbag2Reader
from rosbags.typesys import get_types_from_msg, get_typestore, Stores
import yaml

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
TS = get_typestore(Stores.ROS2_JAZZY)
SEP = '=' * 80
DEF_TYPES = [
    'sensor_msgs/msg/JointState',
    'std_msgs/msg/Float64MultiArray',
    'diagnostic_msgs/msg/DiagnosticArray',
    'rosgraph_msgs/msg/Clock',
]
CLOSURES = {
    'sensor_msgs/msg/JointState': {'std_msgs/msg/Header', 'builtin_interfaces/msg/Time'},
    'std_msgs/msg/Float64MultiArray': {
        'std_msgs/msg/MultiArrayLayout',
        'std_msgs/msg/MultiArrayDimension',
    },
    'diagnostic_msgs/msg/DiagnosticArray': {
        'diagnostic_msgs/msg/DiagnosticStatus',
        'diagnostic_msgs/msg/KeyValue',
        'std_msgs/msg/Header',
        'builtin_interfaces/msg/Time',
    },
    'rosgraph_msgs/msg/Clock': {'builtin_interfaces/msg/Time'},
}
ROS_ENV = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'ROS_DOMAIN_ID': '91'}


# -- helpers --------------------------------------------------------------------------------------
def plain(obj):
    """Turn a rosbags message (dataclass, numpy arrays) -> dicts, lists and scalars."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if dataclasses.is_dataclass(obj):
        names = [name for name, _desc in TS.fielddefs[obj.__msgtype__][1]]  # fields, not constants
        return {name: plain(getattr(obj, name)) for name in names}
    if isinstance(obj, (list, tuple)):
        return [plain(x) for x in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    return obj


def stamp(ns):
    return {'sec': ns // 1_000_000_000, 'nanosec': ns % 1_000_000_000}


def joint_state(ns, arm, k):
    rng = random.Random(arm * 100_003 + k)
    return {
        'header': {'stamp': stamp(ns), 'frame_id': f'arm{arm}'},
        'name': ['shoulder', 'elbow'],
        'position': [rng.uniform(-3, 3), rng.uniform(-3, 3)],
        'velocity': [rng.uniform(-1, 1), 0.5 * k],
        'effort': [] if k % 3 else [1.25, -2.5],
    }


def diagnostic(ns, k):
    return {
        'header': {'stamp': stamp(ns), 'frame_id': ''},
        'status': [
            {
                'level': k % 3,
                'name': f'agent{i}',
                'message': f'events {k * i}',
                'hardware_id': 'sim',
                'values': [
                    {'key': 'theta', 'value': f'{0.1 * k:.3f}'},
                    {'key': 'i', 'value': str(i)},
                ],
            }
            for i in range(1 + k % 3)
        ],
    }


def multiarray(k):
    return {
        'layout': {
            'dim': [
                {'label': 'agent', 'size': 2, 'stride': 4},
                {'label': 'joint', 'size': 2, 'stride': 2},
            ],
            'data_offset': 0,
        },
        'data': [0.5 * k, -0.25 * k, 1e-3 * k, float(k)],
    }


def rosbags_msg(type_name, value):
    """Return a rosbags message object of ``type_name`` built from plain values."""
    cls = TS.types[type_name]
    _consts, fields = TS.fielddefs[type_name]
    kwargs = {}
    for name, (node, desc) in fields:
        v = value[name]
        if node == 2:  # nested message
            kwargs[name] = rosbags_msg(desc, v)
        elif node in (3, 4):  # array / sequence
            sub_node, sub = desc[0]
            if sub_node == 2:
                kwargs[name] = [rosbags_msg(sub, x) for x in v]
            elif sub[0] == 'string':
                kwargs[name] = list(v)
            else:
                kwargs[name] = np.array(
                    v, dtype={'float64': np.float64, 'float32': np.float32}.get(sub[0], np.int64)
                )
        else:
            kwargs[name] = v
    return cls(**kwargs)


def ser_rosbags(type_name, value):
    return bytes(TS.serialize_cdr(rosbags_msg(type_name, value), type_name))


@pytest.fixture(scope='module')
def ser_rclpy():
    """
    serialize(type_name, plain value) with rclpy (no context, no node.

    Nothing goes on the network).
    """
    saved = {k: os.environ.get(k) for k in ROS_ENV}
    os.environ.update(ROS_ENV)
    try:
        from builtin_interfaces.msg import Time
        from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
        from rclpy.serialization import serialize_message
        from rosgraph_msgs.msg import Clock
        from sensor_msgs.msg import JointState
        from std_msgs.msg import Float64MultiArray, Header, MultiArrayDimension, MultiArrayLayout
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v

    def header(h):
        return Header(stamp=Time(**h['stamp']), frame_id=h['frame_id'])

    def build(type_name, v):
        if type_name == 'sensor_msgs/msg/JointState':
            return JointState(
                header=header(v['header']),
                name=v['name'],
                position=v['position'],
                velocity=v['velocity'],
                effort=v['effort'],
            )
        if type_name == 'diagnostic_msgs/msg/DiagnosticArray':
            return DiagnosticArray(
                header=header(v['header']),
                status=[
                    DiagnosticStatus(
                        level=bytes([s['level']]),
                        name=s['name'],
                        message=s['message'],
                        hardware_id=s['hardware_id'],
                        values=[KeyValue(**kv) for kv in s['values']],
                    )
                    for s in v['status']
                ],
            )
        if type_name == 'std_msgs/msg/Float64MultiArray':
            return Float64MultiArray(
                layout=MultiArrayLayout(
                    dim=[MultiArrayDimension(**d) for d in v['layout']['dim']],
                    data_offset=v['layout']['data_offset'],
                ),
                data=v['data'],
            )
        if type_name == 'rosgraph_msgs/msg/Clock':
            return Clock(clock=Time(**v['clock']))
        raise KeyError(type_name)

    return lambda type_name, value: bytes(serialize_message(build(type_name, value)))


# -- definitions ----------------------------------------------------------------------------------
@pytest.mark.parametrize('type_name', DEF_TYPES)
def test_definition_matches_rosbags_typestore(type_name):
    text = message_definition(type_name)
    parsed = get_types_from_msg(text, type_name)
    assert set(parsed) == {type_name} | CLOSURES[type_name]
    for name, (consts, fields) in parsed.items():
        ref_consts, ref_fields = TS.fielddefs[name]
        assert fields == ref_fields, name
        assert consts == ref_consts, name
    # every nested type exactly once, after the separator and an MSG: header without /msg/
    headers = [line for line in text.splitlines() if line.startswith('MSG: ')]
    expected = sorted(n.replace('/msg/', '/') for n in CLOSURES[type_name])
    assert sorted(h[5:] for h in headers) == expected
    assert text.count(f'\n{SEP}\nMSG: ') == len(CLOSURES[type_name])
    # the main type's own .msg text comes first, unchanged (comments included)
    pkg, _, name = type_name.split('/')
    with open(
        os.path.join(sys.prefix, 'share', pkg, 'msg', name + '.msg'), encoding='utf-8', newline=''
    ) as f:
        assert text.startswith(f.read())


def test_definition_order_is_rosbag2s():
    # dependencies sorted per file, depth first: DiagnosticStatus (and its KeyValue) before
    # std_msgs/Header
    text = message_definition('diagnostic_msgs/msg/DiagnosticArray')
    headers = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert headers == [
        'diagnostic_msgs/DiagnosticStatus',
        'diagnostic_msgs/KeyValue',
        'std_msgs/Header',
        'builtin_interfaces/Time',
    ]
    assert message_definition('sensor_msgs/JointState') == message_definition(
        'sensor_msgs/msg/JointState'
    )


def test_definition_field_syntax(tmp_path):
    """Arrays, bounded strings, fixed arrays, same-package short names, constants, comments."""
    share = tmp_path / 'share'
    (share / 'demo_msgs' / 'msg').mkdir(parents=True)
    (share / 'std_msgs' / 'msg').mkdir(parents=True)
    (share / 'builtin_interfaces' / 'msg').mkdir(parents=True)
    for pkg, name in [('std_msgs', 'Header'), ('builtin_interfaces', 'Time')]:
        src = os.path.join(sys.prefix, 'share', pkg, 'msg', name + '.msg')
        (share / pkg / 'msg' / (name + '.msg')).write_text(open(src, encoding='utf-8').read())
    (share / 'demo_msgs' / 'msg' / 'Inner.msg').write_text(
        'int8 LOW=-1  # a constant\nstring<=10 label\n'
    )
    (share / 'demo_msgs' / 'msg' / 'Outer.msg').write_text(
        textwrap.dedent("""\
        # comment line
        std_msgs/Header header
        Inner[3] fixed   # fixed array of a same-package type
        Inner[] many
        Inner[<=4] few
        float64[] values
        bool flag true
        byte b
        char c
        wstring w
        uint64[2] pair
        string GREETING="hi # not a comment"
        """)
    )
    text = message_definition('demo_msgs/msg/Outer', [str(share)])
    headers = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert headers == ['demo_msgs/Inner', 'std_msgs/Header', 'builtin_interfaces/Time']
    parsed = get_types_from_msg(text, 'demo_msgs/msg/Outer')
    assert set(parsed) == {
        'demo_msgs/msg/Outer',
        'demo_msgs/msg/Inner',
        'std_msgs/msg/Header',
        'builtin_interfaces/msg/Time',
    }
    with pytest.raises(ValueError, match='demo_msgs/msg/Missing'):
        message_definition('demo_msgs/msg/Missing', [str(share)])
    (share / 'demo_msgs' / 'msg' / 'Broken.msg').write_text('Nowhere thing\n')
    with pytest.raises(ValueError, match='demo_msgs/Nowhere.*needed by demo_msgs/msg/Broken'):
        message_definition('demo_msgs/msg/Broken', [str(share)])
    with pytest.raises(ValueError, match='not of the form'):
        message_definition('JointState')


def test_type_hash_matches_rosbags():
    for t in DEF_TYPES:
        assert type_description_hash(t) == TS.hash_rihs01(t)


def test_qos_yaml():
    text = qos_profile_yaml(
        [
            {},
            {
                'history': 'KEEP_ALL',
                'reliability': 2,
                'durability': 'transient_local',
                'deadline': 1_500_000_000,
            },
        ]
    )
    profiles = yaml.safe_load(text)
    assert isinstance(profiles, list) and len(profiles) == 2
    assert profiles[0] == {
        'history': 'keep_last',
        'depth': 1000,
        'reliability': 'reliable',
        'durability': 'volatile',
        'deadline': {'sec': 9223372036, 'nsec': 854775807},
        'lifespan': {'sec': 9223372036, 'nsec': 854775807},
        'liveliness': 'automatic',
        'liveliness_lease_duration': {'sec': 9223372036, 'nsec': 854775807},
        'avoid_ros_namespace_conventions': False,
    }
    assert profiles[1]['history'] == 'keep_all' and profiles[1]['reliability'] == 'best_effort'
    assert profiles[1]['deadline'] == {'sec': 1, 'nsec': 500_000_000}
    assert text.startswith('- history: keep_last\n  depth: 1000\n') and not text.endswith('\n')
    assert qos_profile_yaml([]) == '[]'
    with pytest.raises(ValueError, match='reliability'):
        qos_profile_yaml([{'reliability': 'sometimes'}])
    with pytest.raises(ValueError, match='unknown keys'):
        qos_profile_yaml([{'depht': 3}])


# -- a bag with several topics and out-of-order receive stamps ------------------------------------
T0 = 1_700_000_000_000_000_000


def make_events(duration_s=1.5):
    """
    Return (publish_ns, log_ns, topic, type, value, serializer) in publish order.

    log = publish + 0..4 ms.
    """
    rng = random.Random(7)
    events = []
    for arm in (1, 2, 3):
        for k in range(int(duration_s * 100)):
            pub = T0 + k * 10_000_000 + arm * 1_000_000
            ser = {1: 'rclpy', 2: 'rosbags', 3: 'rclpy' if k % 2 else 'rosbags'}[arm]
            events.append(
                (
                    pub,
                    f'/arm{arm}/joint_states',
                    'sensor_msgs/msg/JointState',
                    joint_state(pub, arm, k),
                    ser,
                )
            )
    for k in range(int(duration_s * 100)):
        pub = T0 + k * 10_000_000
        events.append((pub, '/clock', 'rosgraph_msgs/msg/Clock', {'clock': stamp(pub)}, 'rosbags'))
    for k in range(int(duration_s * 10)):
        pub = T0 + k * 100_000_000 + 500_000
        events.append(
            (
                pub,
                '/diagnostics',
                'diagnostic_msgs/msg/DiagnosticArray',
                diagnostic(pub, k),
                'rclpy',
            )
        )
        events.append(
            (pub + 1, '/consensus', 'std_msgs/msg/Float64MultiArray', multiarray(k), 'rclpy')
        )
    events.sort(key=lambda e: e[0])
    return [
        (pub, pub + rng.randrange(0, 4_000_000), topic, typ, value, ser)
        for pub, topic, typ, value, ser in events
    ]


@pytest.fixture(scope='module')
def written_bag(tmp_path_factory, ser_rclpy):
    bag_dir = str(tmp_path_factory.mktemp('bags') / 'run1')
    events = make_events()
    types = {}
    with BagWriter(bag_dir, chunk_size=8 * 1024) as w:
        for i, (pub, log, topic, typ, value, ser) in enumerate(events):
            if topic not in types:
                qos = (
                    [{'durability': 'transient_local', 'depth': 1}] if topic == '/clock' else None
                )
                w.add_topic(topic, typ, qos)
                types[topic] = typ
            data = ser_rclpy(typ, value) if ser == 'rclpy' else ser_rosbags(typ, value)
            w.write(topic, data, log, publish_time_ns=pub, sequence=i)
            if i % 200 == 199:
                w.flush()
    return bag_dir, events


def expected_by_topic(events):
    out = {}
    for pub, log, topic, typ, value, ser in events:
        out.setdefault(topic, []).append((log, value))
    return {t: sorted(v, key=lambda x: x[0]) for t, v in out.items()}


def test_written_bag_has_out_of_order_log_times(written_bag):
    _bag, events = written_bag
    logs = [e[1] for e in events]
    assert any(b < a for a, b in zip(logs, logs[1:]))
    assert len(events) > 600


def test_anyreader_reads_every_value(written_bag):
    bag_dir, events = written_bag
    expected = expected_by_topic(events)
    got = {}
    with AnyReader([Path(bag_dir)]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {t: len(v) for t, v in expected.items()}
        last = -1
        for conn, timestamp, raw in reader.messages():
            assert timestamp >= last  # log-time order across chunks
            last = timestamp
            got.setdefault(conn.topic, []).append(
                (timestamp, plain(reader.deserialize(raw, conn.msgtype)))
            )
    assert set(got) == set(expected)
    for topic in expected:
        # equal log times keep no defined order: compare sorted by (time, repr)
        assert sorted(got[topic], key=repr) == sorted(expected[topic], key=repr), topic


def test_rosbag2_reader_and_metadata(written_bag):
    bag_dir, events = written_bag
    expected = expected_by_topic(events)
    with Rosbag2Reader(bag_dir) as reader:
        assert reader.message_count == len(events)
        assert {c.topic: c.msgcount for c in reader.connections} == {
            t: len(v) for t, v in expected.items()
        }
        assert {c.topic: c.msgtype for c in reader.connections}[
            '/clock'
        ] == 'rosgraph_msgs/msg/Clock'
        assert reader.start_time == min(e[1] for e in events)
        n = 0
        for conn, _ts, raw in reader.messages():
            TS.deserialize_cdr(raw, conn.msgtype)
            n += 1
        assert n == len(events)
        clock = next(c for c in reader.connections if c.topic == '/clock')
        assert clock.ext.offered_qos_profiles[0].depth == 1
    with open(os.path.join(bag_dir, 'metadata.yaml'), encoding='utf-8') as f:
        meta = yaml.safe_load(f)['rosbag2_bagfile_information']
    assert (
        meta['version'] == 9
        and meta['storage_identifier'] == 'mcap'
        and meta['ros_distro'] == 'jazzy'
    )
    assert meta['message_count'] == len(events)
    assert meta['relative_file_paths'] == ['run1_0.mcap']
    assert meta['files'][0]['path'] == 'run1_0.mcap' and meta['files'][0]['message_count'] == len(
        events
    )
    logs = [e[1] for e in events]
    assert meta['starting_time']['nanoseconds_since_epoch'] == min(logs)
    assert meta['duration']['nanoseconds'] == max(logs) - min(logs)
    topics = {t['topic_metadata']['name']: t for t in meta['topics_with_message_count']}
    assert {n: t['message_count'] for n, t in topics.items()} == {
        t: len(v) for t, v in expected.items()
    }
    js = topics['/arm1/joint_states']['topic_metadata']
    assert js['type'] == 'sensor_msgs/msg/JointState' and js['serialization_format'] == 'cdr'
    assert js['type_description_hash'] == TS.hash_rihs01('sensor_msgs/msg/JointState')
    assert js['offered_qos_profiles'][0]['reliability'] == 'reliable'
    assert (
        topics['/clock']['topic_metadata']['offered_qos_profiles'][0]['durability']
        == 'transient_local'
    )


def test_mcap_records(written_bag):
    bag_dir, events = written_bag
    with open(os.path.join(bag_dir, 'run1_0.mcap'), 'rb') as f:
        reader = make_reader(f)
        header = reader.get_header()
        assert header.profile == 'ros2' and header.library.startswith('multiagent_ptc/')
        summary = reader.get_summary()
        assert summary.statistics.message_count == len(events)
        assert (
            summary.statistics.chunk_count > 3
            and len(summary.chunk_indexes) == summary.statistics.chunk_count
        )
        assert all(
            ci.message_index_length > 0 and ci.compression == 'zstd'
            for ci in summary.chunk_indexes
        )
        assert len(summary.schemas) == 4  # one per type, although three topics share JointState
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == message_definition(schema.name)
        for ch in summary.channels.values():
            assert ch.message_encoding == 'cdr'
            profiles = yaml.safe_load(ch.metadata['offered_qos_profiles'])
            assert isinstance(profiles, list) and profiles[0]['history'] == 'keep_last'
            assert ch.metadata['topic_type_hash'].startswith('RIHS01_')
        stored = [m for m in reader.iter_metadata() if m.name == 'rosbag2']
        assert yaml.safe_load(stored[0].metadata['serialized_metadata'])['version'] == 9


def test_unchunked_out_of_order_is_what_rosbags_rejects(tmp_path, written_bag):
    """Why the writer chunks: rosbags refuses unindexed MCAP messages out of log-time order."""
    from mcap.writer import Writer
    from rosbags.rosbag2 import ReaderError

    _bag, events = written_bag
    path = tmp_path / 'flat.mcap'
    with open(path, 'wb') as f:
        w = Writer(f, use_chunking=False)
        w.start(profile='ros2', library='test')
        schemas, channels = {}, {}
        for _pub, log, topic, typ, value, _ser in events:
            if typ not in schemas:
                schemas[typ] = w.register_schema(typ, 'ros2msg', message_definition(typ).encode())
            if topic not in channels:
                channels[topic] = w.register_channel(
                    topic, 'cdr', schemas[typ], {'offered_qos_profiles': qos_profile_yaml([{}])}
                )
            w.add_message(channels[topic], log, ser_rosbags(typ, value), log)
        w.finish()
    with Rosbag2Reader(path) as reader, pytest.raises(ReaderError, match='not in timestamp order'):
        list(reader.messages())


def test_read_bag_and_info(written_bag):
    bag_dir, events = written_bag
    msgs = list(read_bag(bag_dir))
    assert len(msgs) == len(events)
    assert [m[2] for m in msgs] == sorted(m[2] for m in msgs)
    topic, typ, log, data = next(m for m in msgs if m[0] == '/diagnostics')
    assert typ == 'diagnostic_msgs/msg/DiagnosticArray'
    assert plain(TS.deserialize_cdr(data, typ)) == expected_by_topic(events)['/diagnostics'][0][1]
    assert len(list(read_bag(bag_dir, topics=['/clock']))) == 150
    info = bag_info(bag_dir)
    assert info['complete'] and info['metadata'] and info['version'] == 9 and not info['warnings']
    assert info['message_count'] == len(events)
    assert {t['name']: t['count'] for t in info['topics']}['/arm2/joint_states'] == 150
    assert info['duration_ns'] == max(e[1] for e in events) - min(e[1] for e in events)


def test_rclpy_padding_is_trimmed(tmp_path, ser_rclpy):
    """
    Check that rclpy leaves uninitialised bytes after an empty trailing float64[].

    Rosbags refuses them.
    """
    value = joint_state(T0, 1, 1)  # k=1: empty effort
    assert value['effort'] == []
    raw = ser_rclpy('sensor_msgs/msg/JointState', value)
    exact = ser_rosbags('sensor_msgs/msg/JointState', value)
    assert len(raw) > len(exact) + 3
    with pytest.raises(Exception, match='size mismatch'):
        TS.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
    for trim, bag in ((True, tmp_path / 'trimmed'), (False, tmp_path / 'raw')):
        with BagWriter(str(bag), trim_cdr=trim) as w:
            w.add_topic('/j', 'sensor_msgs/msg/JointState')
            w.write('/j', raw, T0)
        ((_topic, _typ, _log, data),) = read_bag(str(bag))
        if trim:
            assert len(data) <= len(exact) + 3 and len(data) % 4 == 0
            assert plain(TS.deserialize_cdr(data, 'sensor_msgs/msg/JointState')) == value
        else:
            assert data == raw


def test_cdr_trimmer_keeps_every_layout():
    """Trimming never cuts into a message: random values of several types survive unchanged."""
    from multiagent_ptc.bag.cdr import CdrTrimmer

    rng = random.Random(3)
    for k in range(60):
        for typ, value in (
            ('sensor_msgs/msg/JointState', joint_state(T0 + k, 2, k)),
            ('diagnostic_msgs/msg/DiagnosticArray', diagnostic(T0 + k, k)),
            ('std_msgs/msg/Float64MultiArray', multiarray(k)),
            ('rosgraph_msgs/msg/Clock', {'clock': stamp(T0 + rng.randrange(10**12))}),
        ):
            data = ser_rosbags(typ, value) + bytes(rng.randrange(9))
            trimmed = CdrTrimmer(message_definition(typ), typ).trim(data)
            assert len(trimmed) <= len(data) and data.startswith(trimmed)
            assert plain(TS.deserialize_cdr(trimmed, typ)) == value


def test_writer_rejects_misuse(tmp_path):
    with BagWriter(str(tmp_path / 'b')) as w:
        w.add_topic('/a', 'rosgraph_msgs/msg/Clock')
        assert w.add_topic('/a', 'rosgraph_msgs/Clock') == 1
        with pytest.raises(ValueError, match='was added as'):
            w.add_topic('/a', 'sensor_msgs/msg/JointState')
        with pytest.raises(KeyError):
            w.write('/b', b'', 1)
        with pytest.raises(ValueError, match='no .msg definition for nope_msgs/msg/X'):
            w.add_topic('/c', 'nope_msgs/msg/X')
    with pytest.raises(BagError, match='already holds a bag'):
        BagWriter(str(tmp_path / 'b'))
    empty = bag_info(str(tmp_path / 'b'))
    assert empty['message_count'] == 0 and empty['topics'][0]['count'] == 0
    with Rosbag2Reader(str(tmp_path / 'b')) as reader:
        assert reader.message_count == 0


# -- recovery -------------------------------------------------------------------------------------
def _clock_values(log_ns):
    return {'clock': stamp(log_ns)}


def test_recover_truncated_file(tmp_path):
    """A bag cut at any point keeps every chunk before the cut; the partial chunk is dropped."""
    src = tmp_path / 'src'
    with BagWriter(str(src), chunk_size=2048) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        w.add_topic('/joints', 'sensor_msgs/msg/JointState')
        w.add_metadata('scenario', {'name': 'paper', 'agents': '4'})
        w.add_attachment('paper.yaml', 'application/yaml', b'agents: 4\n', T0)
        for k in range(400):
            t = T0 + k * 1_000_000
            w.write('/clock', ser_rosbags('rosgraph_msgs/msg/Clock', _clock_values(t)), t)
            w.write(
                '/joints', ser_rosbags('sensor_msgs/msg/JointState', joint_state(t, 1, k)), t + 1
            )
    raw = (src / 'src_0.mcap').read_bytes()
    with open(src / 'src_0.mcap', 'rb') as f:
        chunks = sorted(
            make_reader(f).get_summary().chunk_indexes, key=lambda c: c.chunk_start_offset
        )
    cut_chunk = chunks[len(chunks) // 2]
    cut = cut_chunk.chunk_start_offset + cut_chunk.chunk_length // 2  # in the middle of a chunk
    bag = tmp_path / 'cut'
    bag.mkdir()
    (bag / 'cut_0.mcap').write_bytes(raw[:cut])
    before = bag_info(str(bag))
    assert not before['complete'] and not before['metadata']
    with pytest.raises(BagError, match='recover'):
        next(read_bag(str(bag)))
    res = recover(str(bag))
    kept = sum(
        1 for c in chunks if c.chunk_start_offset + c.chunk_length <= cut_chunk.chunk_start_offset
    )
    assert res['action'] == 'rewritten' and res['original'] == str(tmp_path / 'cut.orig')
    assert (tmp_path / 'cut.orig' / 'cut_0.mcap').read_bytes() == raw[:cut]
    assert sorted(os.listdir(bag)) == ['cut_0.mcap', 'metadata.yaml']  # exactly the bag
    assert (
        res['dropped']['bytes'] == cut - cut_chunk.chunk_start_offset
        and 'cut short' in res['dropped']['reason']
    )
    # every message of the chunks before the cut (log times grow monotonically in this bag)
    with open(src / 'src_0.mcap', 'rb') as f:
        all_msgs = list(make_reader(f).iter_messages(log_time_order=False))
    n_before = sum(1 for _s, _c, m in all_msgs if m.log_time <= chunks[kept - 1].message_end_time)
    assert 0 < n_before < len(all_msgs)
    assert res['message_count'] == n_before
    with AnyReader([bag]) as reader:
        assert sum(c.msgcount for c in reader.connections) == n_before
        for conn, _ts, raw_msg in reader.messages():
            reader.deserialize(raw_msg, conn.msgtype)
    with open(bag / 'cut_0.mcap', 'rb') as f:
        reader = make_reader(f)
        assert {m.name: m.metadata for m in reader.iter_metadata()}['scenario'] == {
            'name': 'paper',
            'agents': '4',
        }
        assert [a.data for a in reader.iter_attachments()] == [b'agents: 4\n']
    assert recover(str(bag))['action'] == 'none'
    assert bag_info(str(bag))['complete']


def test_recover_refuses_what_is_not_mcap(tmp_path, capsys):
    bag = tmp_path / 'tiny'
    bag.mkdir()
    (bag / 'tiny_0.mcap').write_bytes(b'\x89MCA')  # killed before the magic was out
    with pytest.raises(BagError, match='nothing to recover'):
        recover(str(bag))
    (bag / 'tiny_0.mcap').write_bytes(b'not an mcap file at all')
    with pytest.raises(BagError, match='not an MCAP file'):
        recover(str(bag))
    assert sorted(os.listdir(bag)) == ['tiny_0.mcap']  # nothing renamed, nothing written
    assert _run(['bag', 'info', str(bag)]) == 2
    assert len(capsys.readouterr().err.splitlines()) == 1


def test_recover_complete_file_without_metadata(tmp_path):
    bag = tmp_path / 'b'
    with BagWriter(str(bag)) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for k in range(10):
            w.write(
                '/clock', ser_rosbags('rosgraph_msgs/msg/Clock', _clock_values(T0 + k)), T0 + k
            )
    os.unlink(bag / 'metadata.yaml')
    res = recover(str(bag))
    assert res['action'] == 'metadata' and res['message_count'] == 10 and res['original'] is None
    with Rosbag2Reader(str(bag)) as reader:
        assert reader.message_count == 10


def _custom_bag(path, messages=300, chunk_size=1024):
    """
    Write a complete bag with custom_data, a metadata record and an attachment.

    Return its MCAP bytes.
    """
    with BagWriter(str(path), chunk_size=chunk_size, custom_data={'run': '{"agents": 3}'}) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        w.add_metadata('scenario', {'name': 'paper'})
        for k in range(messages):
            w.write(
                '/clock', ser_rosbags('rosgraph_msgs/msg/Clock', _clock_values(T0 + k)), T0 + k
            )
    return (path / f'{path.name}_0.mcap').read_bytes()


def test_recover_truncated_file_with_its_metadata_yaml(tmp_path):
    """
    A bag cut short whose metadata.yaml is still there (it describes more than the file holds).

    The repaired bag replaces both, custom_data comes back, the originals are kept outside the bag.
    """
    bag = tmp_path / 't'
    raw = _custom_bag(bag)
    meta = (bag / 'metadata.yaml').read_bytes()
    (bag / 't_0.mcap').write_bytes(raw[: len(raw) // 2])
    res = recover(str(bag))
    assert res['action'] == 'rewritten' and 0 < res['message_count'] < 300
    assert sorted(os.listdir(bag)) == ['metadata.yaml', 't_0.mcap']
    assert (tmp_path / 't.orig' / 't_0.mcap').read_bytes() == raw[: len(raw) // 2]
    assert (tmp_path / 't.orig' / 'metadata.yaml').read_bytes() == meta
    info = read_metadata(str(bag))
    assert (
        info['custom_data'] == {'run': '{"agents": 3}'}
        and info['message_count'] == res['message_count']
    )
    with Rosbag2Reader(str(bag)) as reader:
        assert reader.message_count == res['message_count']
    assert recover(str(bag))['action'] == 'none'
    assert not [p for p in os.listdir(tmp_path) if '.recover-' in p]  # no work folder left


def test_recover_restores_custom_data_of_a_bag_without_metadata_yaml(tmp_path):
    """
    A killed writer leaves no metadata.yaml.

    Its custom_data comes from the record stored at open.
    """
    bag = tmp_path / 'k'
    raw = _custom_bag(bag)
    os.unlink(bag / 'metadata.yaml')
    (bag / 'k_0.mcap').write_bytes(raw[: len(raw) * 2 // 3])
    recover(str(bag))
    assert read_metadata(str(bag))['custom_data'] == {'run': '{"agents": 3}'}
    with open(bag / 'k_0.mcap', 'rb') as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    assert records['scenario'] == {'name': 'paper'} and records['rosbag2.custom_data'] == {
        'run': '{"agents": 3}'
    }


def test_a_failed_recovery_leaves_the_bag_as_it_was(tmp_path, monkeypatch):
    bag = tmp_path / 'f'
    raw = _custom_bag(bag)
    (bag / 'f_0.mcap').write_bytes(raw[: len(raw) // 2])
    before = {p: (bag / p).read_bytes() for p in os.listdir(bag)}

    def broken(*_args, **_kwargs):
        raise OSError('disk full')

    monkeypatch.setattr(BagWriter, 'write', broken)
    with pytest.raises(OSError, match='disk full'):
        recover(str(bag))
    assert {p: (bag / p).read_bytes() for p in os.listdir(bag)} == before
    assert sorted(os.listdir(tmp_path)) == ['f']  # no backup, no work folder
    monkeypatch.undo()
    assert recover(str(bag))['action'] == 'rewritten'


def test_recover_moves_an_earlier_versions_orig_file_out_of_the_bag(tmp_path):
    """
    Earlier versions kept ``<name>.mcap.orig`` inside the bag.

    And may have been interrupted with only that file there: it becomes the source, and the bag
    folder ends holding exactly the bag.
    """
    bag = tmp_path / 'o'
    raw = _custom_bag(bag)
    os.unlink(bag / 'o_0.mcap')
    os.unlink(bag / 'metadata.yaml')
    (bag / 'o_0.mcap.orig').write_bytes(raw[: len(raw) // 2])
    res = recover(str(bag))
    assert res['action'] == 'rewritten' and sorted(os.listdir(bag)) == [
        'metadata.yaml',
        'o_0.mcap',
    ]
    assert (tmp_path / 'o.orig' / 'o_0.mcap').read_bytes() == raw[: len(raw) // 2]
    complete = tmp_path / 'c'
    _custom_bag(complete)
    (complete / 'c_0.mcap.orig').write_bytes(b'old')
    res = recover(str(complete))
    assert res['action'] == 'none' and sorted(os.listdir(complete)) == [
        'c_0.mcap',
        'metadata.yaml',
    ]
    assert (tmp_path / 'c.orig' / 'c_0.mcap').read_bytes() == b'old'


def test_recover_rewrites_a_metadata_yaml_that_does_not_match_a_complete_file(tmp_path):
    bag = tmp_path / 'm'
    _custom_bag(bag, messages=20)
    info = read_metadata(str(bag))
    info['message_count'] = 999
    write_metadata(str(bag), info)
    res = recover(str(bag))
    assert res['action'] == 'metadata' and res['message_count'] == 20
    assert read_metadata(str(bag))['custom_data'] == {'run': '{"agents": 3}'}


WRITER_SCRIPT = """
import sys, time
from rosbags.typesys import Stores, get_typestore
from multiagent_ptc.bag import BagWriter
ts = get_typestore(Stores.ROS2_JAZZY)
Time = ts.types["builtin_interfaces/msg/Time"]
Clock = ts.types["rosgraph_msgs/msg/Clock"]
T0 = 1_700_000_000_000_000_000
w = BagWriter(sys.argv[1], chunk_size=4096)
w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
w.add_topic("/pad", "std_msgs/msg/String")
String = ts.types["std_msgs/msg/String"]
k = 0
while True:
    for _ in range(50):
        t = T0 + k * 1_000_000
        clock = Clock(clock=Time(sec=t // 10**9, nanosec=t % 10**9))
        # receive stamps a little out of order
        cdr = bytes(ts.serialize_cdr(clock, "rosgraph_msgs/msg/Clock"))
        w.write("/clock", cdr, t + (k % 3) * 500_000)
        cdr = bytes(ts.serialize_cdr(String(data=str(k) * 40), "std_msgs/msg/String"))
        w.write("/pad", cdr, t)
        k += 1
    w.flush(fsync=False)
    print(k, flush=True)
    time.sleep(0.002)
"""


def test_recover_after_sigkill(tmp_path):
    bag = tmp_path / 'killed'
    script = tmp_path / 'writer.py'
    script.write_text(WRITER_SCRIPT)
    env = dict(os.environ)
    env.pop('LD_LIBRARY_PATH', None)
    env['PYTHONPATH'] = REPO
    env.update(ROS_ENV)
    proc = subprocess.Popen(
        [sys.executable, str(script), str(bag)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    flushed = []
    try:
        deadline = time.monotonic() + 60
        while len(flushed) < 6 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            flushed.append(int(line))
        time.sleep(0.005)  # let it get into the next batch
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
        stderr = proc.stderr.read()
        proc.stdout.close()
        proc.stderr.close()
    assert len(flushed) == 6, stderr
    assert proc.returncode == -signal.SIGKILL
    assert not (bag / 'metadata.yaml').exists()
    last_flushed = flushed[-1]  # messages per topic on disk before the kill

    res = recover(str(bag))
    assert res['action'] == 'rewritten'
    assert res['topics']['/clock']['count'] >= last_flushed
    assert res['topics']['/pad']['count'] >= last_flushed
    assert (tmp_path / 'killed.orig' / 'killed_0.mcap').exists()
    assert sorted(os.listdir(bag)) == ['killed_0.mcap', 'metadata.yaml']
    with AnyReader([bag]) as reader:
        got = {}
        for conn, ts, raw in reader.messages():
            got.setdefault(conn.topic, []).append(plain(reader.deserialize(raw, conn.msgtype)))
    assert len(got['/clock']) == res['topics']['/clock']['count']
    clock_ns = sorted(v['clock']['sec'] * 10**9 + v['clock']['nanosec'] for v in got['/clock'])
    assert clock_ns[:last_flushed] == [T0 + k * 1_000_000 for k in range(last_flushed)]
    pad = sorted(int(v['data'][: len(v['data']) // 40]) for v in got['/pad'])
    assert pad[:last_flushed] == list(range(last_flushed))


# -- command line ---------------------------------------------------------------------------------
def _parser():
    p = argparse.ArgumentParser(prog='multiagent-ptc')
    sub = p.add_subparsers(dest='command', required=True)
    bag_commands.register(sub)
    return p


def _run(argv):
    args = _parser().parse_args(argv)
    return args.func(args)


def test_cli_info_and_recover(written_bag, tmp_path, capsys):
    bag_dir, events = written_bag
    assert _run(['bag', 'info', bag_dir]) == 0
    out = capsys.readouterr().out
    assert (
        '/arm1/joint_states' in out
        and 'sensor_msgs/msg/JointState' in out
        and str(len(events)) in out
    )
    assert 'duration:' in out
    assert _run(['bag', 'info', '--json', bag_dir]) == 0
    assert json.loads(capsys.readouterr().out)['message_count'] == len(events)
    assert _run(['bag', 'recover', bag_dir]) == 0
    assert 'nothing to do' in capsys.readouterr().out

    broken = tmp_path / 'broken'
    with BagWriter(str(broken), chunk_size=1024) as w:
        w.add_topic('/clock', 'rosgraph_msgs/msg/Clock')
        for k in range(200):
            w.write(
                '/clock', ser_rosbags('rosgraph_msgs/msg/Clock', _clock_values(T0 + k)), T0 + k
            )
    data = (broken / 'broken_0.mcap').read_bytes()
    (broken / 'broken_0.mcap').write_bytes(data[: len(data) * 2 // 3])
    os.unlink(broken / 'metadata.yaml')
    assert _run(['bag', 'info', str(broken)]) == 0
    assert 'INCOMPLETE' in capsys.readouterr().out
    assert _run(['bag', 'recover', str(broken)]) == 0
    out = capsys.readouterr().out
    assert 'recovered' in out and str(tmp_path / 'broken.orig') in out and 'dropped:' in out


@pytest.mark.parametrize('command', ['info', 'recover'])
def test_cli_missing_directory(tmp_path, capsys, command):
    assert _run(['bag', command, str(tmp_path / 'nope')]) == 2
    captured = capsys.readouterr()
    assert captured.out == ''
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: ') and 'nope' in lines[0]
