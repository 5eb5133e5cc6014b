"""The bag reader on the real recorder bags of the fixtures and on bags written here."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Iterable

import numpy as np
import pytest
from rosbags.interfaces import (
    Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime)
from rosbags.rosbag2 import CompressionFormat, CompressionMode, StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag.contract import decoder
from tractor_pitch_ros.bag.reader import VIEWS, open_bag
from tractor_pitch_ros.bag.writer import write_bag as write_sim_bag
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.errors import BagError, InputError
from tractor_pitch_ros.sim.manoeuvres import Manoeuvre
from tractor_pitch_ros.sim.run import run_scenario

FIXTURES = Path(__file__).resolve().parents[2] / 'shared' / 'fixtures' / 'rosbag2'
if not FIXTURES.is_dir():  # the work tree's sibling, or the shared folder of this machine
    FIXTURES = Path('/work/shared/fixtures/rosbag2')

FIXTURE_BAGS = ('mcap_talker', 'sqlite3_talker', 'mcap_cdr_test', 'sqlite3_cdr_test',
                'mcap_bag_with_topics_and_service_events')
"""Every fixture bag; the README beside them lists their topics."""

EXPECTED_COUNTS = {
    'mcap_talker': {'/topic': 10, '/rosout': 10},
    'sqlite3_talker': {'/topic': 10, '/rosout': 10},
    'mcap_cdr_test': {'/array_topic': 4, '/test_topic': 3},
    'sqlite3_cdr_test': {'/array_topic': 4, '/test_topic': 3},
    'mcap_bag_with_topics_and_service_events': {
        '/test_topic1': 1, '/test_topic2': 1, '/test_service1/_service_event': 4,
        '/test_service2/_service_event': 4},
}

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
QOS_VOLATILE = Qos(QosHistory.KEEP_LAST, 10, QosReliability.RELIABLE, QosDurability.VOLATILE,
                   QosTime(0, 0), QosTime(0, 0), QosLiveliness.AUTOMATIC, QosTime(0, 0), False)
QOS_LATCHED = QOS_VOLATILE._replace(durability=QosDurability.TRANSIENT_LOCAL, depth=1)


def storage_file(bag: str) -> Path:
    """Return the one storage file of a fixture bag folder."""
    return next(p for p in (FIXTURES / bag).iterdir() if p.suffix in ('.mcap', '.db3'))


def joint_state(stamp_ns: int, effort: Iterable[float]) -> bytes:
    """CDR of a sensor_msgs/JointState with four wheel efforts."""
    msg_types = TYPESTORE.types
    effort = np.asarray(list(effort), dtype=np.float64)
    msg = msg_types['sensor_msgs/msg/JointState'](
        header=msg_types['std_msgs/msg/Header'](
            stamp=msg_types['builtin_interfaces/msg/Time'](
                sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000),
            frame_id='base_link'),
        name=['front_left_wheel_joint', 'front_right_wheel_joint', 'rear_left_wheel_joint',
              'rear_right_wheel_joint'],
        position=np.zeros(0), velocity=np.zeros(0), effort=effort)
    return bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def write_bag(path: Path, topics: dict[str, tuple[str, list[tuple[int, bytes]], Qos]], *,
              storage: str = 'mcap', msgdef: dict[str, str] | None = None,
              compression: bool = False) -> Path:
    """
    Write a rosbag2 bag: ``topics`` maps a name to (type, [(t_ns, cdr)], offered QoS).

    Types missing from the Jazzy typestore are written with the definition in ``msgdef``.
    """
    plugin = StoragePlugin.MCAP if storage == 'mcap' else StoragePlugin.SQLITE3
    writer = Writer(path, version=9, storage_plugin=plugin)
    if compression:
        writer.set_compression(CompressionMode.MESSAGE, CompressionFormat.ZSTD)
    with writer:
        conns = {}
        for name, (msgtype, _messages, qos) in topics.items():
            if msgtype in TYPESTORE.fielddefs:
                conns[name] = writer.add_connection(name, msgtype, typestore=TYPESTORE,
                                                    offered_qos_profiles=[qos])
            else:
                conns[name] = writer.add_connection(name, msgtype,
                                                    msgdef=(msgdef or {}).get(msgtype, ''),
                                                    rihs01='RIHS01_' + '0' * 64,
                                                    offered_qos_profiles=[qos])
        merged = sorted((t, name, data) for name, (_m, messages, _q) in topics.items()
                        for t, data in messages)
        for t, name, data in merged:
            writer.write(conns[name], t, data)
    return path


def joint_state_bag(path: Path, *, storage: str = 'mcap', n: int = 50, period_ns: int = 10**7,
                    t0_ns: int = 1_700_000_000 * 10**9, compression: bool = False) -> Path:
    """Write a small tractor-like bag: two JointState topics, one latched, seeded efforts."""
    rng = np.random.default_rng(5)
    torque = [(t0_ns + i * period_ns, joint_state(t0_ns + i * period_ns, rng.normal(0, 100, 4)))
              for i in range(n)]
    brake = [(t0_ns + i * 2 * period_ns + 3, joint_state(t0_ns + i * 2 * period_ns,
                                                         rng.uniform(0, 900, 4)))
             for i in range(n // 2)]
    config = [(t0_ns + 1, joint_state(t0_ns, [1.0, 2.0, 3.0, 4.0]))]
    return write_bag(path, {
        '/wheel_torque': ('sensor_msgs/msg/JointState', torque, QOS_VOLATILE),
        '/brake_torque': ('sensor_msgs/msg/JointState', brake, QOS_VOLATILE),
        '/config': ('sensor_msgs/msg/JointState', config, QOS_LATCHED),
    }, storage=storage, compression=compression)


@pytest.mark.parametrize('bag', FIXTURE_BAGS)
def test_every_fixture_message_is_read_from_folder_and_file_alike(bag):
    expected = EXPECTED_COUNTS[bag]
    seen = {}
    for path in (FIXTURES / bag, storage_file(bag)):
        with open_bag(path) as reader:
            messages = list(reader.messages())
            counts = {}
            for topic, _msgtype, _t, _raw in messages:
                counts[topic] = counts.get(topic, 0) + 1
            assert counts == expected
            assert {n: t.count for n, t in reader.topics.items() if t.count} == expected
            stamps = [t for _topic, _m, t, _raw in messages]
            assert stamps == sorted(stamps)
            assert reader.start_ns == stamps[0] and reader.end_ns == stamps[-1]
            assert reader.duration_ns == stamps[-1] - stamps[0]
            seen[path] = messages
    folder, single = seen.values()
    assert folder == single


@pytest.mark.parametrize('bag', FIXTURE_BAGS)
def test_every_fixture_message_decodes_with_the_types_the_bag_carries(bag):
    with open_bag(FIXTURES / bag) as reader:
        assert reader.unknown_types == {}
        decoded = [reader.deserialize(raw, msgtype)
                   for _t, msgtype, _s, raw in reader.messages()]
    assert len(decoded) == sum(EXPECTED_COUNTS[bag].values())


@pytest.mark.parametrize('bag', ['mcap_talker', 'sqlite3_talker'])
def test_talker_folder_yields_the_chatter_in_order(bag):
    with open_bag(FIXTURES / bag) as reader:
        texts = [reader.deserialize(raw, m).data
                 for _t, m, _s, raw in reader.messages(topics=['/topic'])]
    assert texts == [f'Hello, world! {i}' for i in range(10)]


@pytest.mark.parametrize('path', [FIXTURES / 'mcap_talker', storage_file('mcap_talker'),
                                  FIXTURES / 'sqlite3_talker', storage_file('sqlite3_talker')])
def test_both_spellings_of_infinite_qos_durations_read_as_none(path):
    with open_bag(path) as reader:
        rosout, topic = reader.topics['/rosout'], reader.topics['/topic']
    assert rosout.transient_local and not topic.transient_local
    assert topic.qos[0].reliability == 'reliable'
    assert topic.qos[0].deadline_ns is None and topic.qos[0].lifespan_ns is None
    assert rosout.qos[0].lifespan_ns == 10 * 10**9


def test_service_events_decode_from_the_carried_service_definition():
    with open_bag(FIXTURES / 'mcap_bag_with_topics_and_service_events') as reader:
        events = [reader.deserialize(raw, m) for _t, m, _s, raw in
                  reader.messages(topics=['/test_service1/_service_event'])]
    assert [e.info.event_type for e in events] == [0, 3, 0, 3]  # request/response sent
    assert all(len(e.request) + len(e.response) == 1 for e in events)


def test_topic_filter_and_time_window_select_messages():
    with open_bag(FIXTURES / 'mcap_talker') as reader:
        stamps = [t for _n, _m, t, _r in reader.messages(topics=['/topic'])]
        window = list(reader.messages(topics=['/topic'], start_ns=stamps[3],
                                      stop_ns=stamps[6]))
        assert list(reader.messages(topics=['/not_there'])) == []
    assert [t for _n, _m, t, _r in window] == stamps[3:6]


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
@pytest.mark.parametrize('compression', [False, True])
def test_written_bags_round_trip_byte_for_byte(tmp_path, storage, compression):
    path = joint_state_bag(tmp_path / 'bag', storage=storage, compression=compression)
    with open_bag(path) as reader:
        messages = list(reader.messages())
        assert reader.storage == storage
        assert reader.topics['/config'].transient_local
        msg = reader.deserialize(messages[-1][3], messages[-1][1])
    assert len(messages) == 50 + 25 + 1
    assert msg.name[0] == 'front_left_wheel_joint'
    rng = np.random.default_rng(5)
    first = rng.normal(0, 100, 4)
    torque = [raw for topic, _m, _t, raw in messages if topic == '/wheel_torque']
    with open_bag(path) as reader:
        np.testing.assert_allclose(
            reader.deserialize(torque[0], 'sensor_msgs/msg/JointState').effort, first)


def test_unknown_types_are_reported_once_and_still_read(tmp_path, caplog):
    path = write_bag(tmp_path / 'bag', {
        '/mystery': ('my_pkg/msg/Mystery', [(10, b'\x00\x01\x00\x00\x2a\x00\x00\x00')],
                     QOS_VOLATILE),
        '/wheel_torque': ('sensor_msgs/msg/JointState', [(20, joint_state(20, [0] * 4))],
                          QOS_VOLATILE),
    }, msgdef={'my_pkg/msg/Mystery': 'hash1'})
    with caplog.at_level(logging.WARNING, logger='tractor_pitch_ros.bag'):
        with open_bag(path) as reader:
            topics = [m[0] for m in reader.messages()]
            assert reader.unknown_types == {'/mystery': 'my_pkg/msg/Mystery'}
            with pytest.raises(BagError, match='my_pkg/msg/Mystery is unknown'):
                reader.deserialize(b'\x00\x01\x00\x00', 'my_pkg/msg/Mystery')
    assert topics == ['/mystery', '/wheel_torque']
    warnings = [r.getMessage() for r in caplog.records]
    assert len(warnings) == 1
    assert '/mystery (my_pkg/msg/Mystery)' in warnings[0]


def test_types_defined_in_the_bag_are_registered(tmp_path):
    path = write_bag(tmp_path / 'bag', {
        '/custom': ('my_pkg/msg/Custom', [(10, bytes([0, 1, 0, 0, 42, 0, 0, 0]))],
                    QOS_VOLATILE),
    }, msgdef={'my_pkg/msg/Custom': 'int32 answer'})
    with open_bag(path) as reader:
        (_topic, msgtype, _t, raw), = reader.messages()
        assert reader.deserialize(raw, msgtype).answer == 42


@pytest.mark.parametrize('name', ['garbage.mcap', 'garbage.db3'])
def test_garbage_storage_is_a_bag_error(tmp_path, name):
    path = tmp_path / name
    path.write_bytes(np.random.default_rng(1).bytes(4096))
    with pytest.raises(BagError, match=f'{name}: cannot be read'):
        open_bag(path)


def test_missing_path_is_a_bag_error(tmp_path):
    with pytest.raises(BagError, match='no_bag: no such file or directory'):
        open_bag(tmp_path / 'no_bag')


def test_a_folder_without_metadata_nor_storage_file_is_a_bag_error(tmp_path):
    with pytest.raises(BagError, match='no metadata.yaml and no .mcap or .db3'):
        open_bag(tmp_path)


def test_other_files_are_a_bag_error(tmp_path):
    (tmp_path / 'notes.txt').write_text('not a bag')
    with pytest.raises(BagError, match='not a rosbag2 bag'):
        open_bag(tmp_path / 'notes.txt')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_without_messages_is_a_bag_error(tmp_path, storage):
    path = write_bag(tmp_path / 'bag', {
        '/wheel_torque': ('sensor_msgs/msg/JointState', [], QOS_VOLATILE)}, storage=storage)
    with pytest.raises(BagError, match='contains no messages'):
        open_bag(path)


def same_fields(view, message, path='msg'):
    """Assert that a view has every field of a rosbags message, bit for bit."""
    if hasattr(view, '_fields'):
        assert list(view._fields) == [f for f in message.__dataclass_fields__
                                      if f != '__msgtype__'], path
        for field in view._fields:
            same_fields(getattr(view, field), getattr(message, field), f'{path}.{field}')
    elif isinstance(message, np.ndarray):
        assert np.asarray(view, dtype=float).tobytes() == message.tobytes(), path
    else:
        assert list(view) == message if isinstance(view, tuple) else view == message, path
        assert not isinstance(view, tuple) or all(isinstance(v, str) for v in view), path


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_the_contract_types_decode_to_views_equal_to_rosbags_messages(tmp_path, storage):
    short = Manoeuvre(name='short', initial_speed_m_s=8.0, duration_s=0.3, stop_speed_m_s=1.0,
                      time_s=(0.0, 0.1, 0.2, 0.3), front_brake_nm=(0.0, 0.0, 250.0, 250.0),
                      rear_brake_nm=(0.0, 0.0, 500.0, 500.0), drive_nm=(0.0,) * 4)
    result = run_scenario(load_params(), short, sensor_set='instrumented', seed=2)
    write_sim_bag(tmp_path / 'bag', result.sensors, storage)
    seen = set()
    with open_bag(tmp_path / 'bag') as reader:
        decoders = {m: reader.decoder(m) for m in VIEWS}
        for topic, msgtype, _t, raw in reader.messages():
            view, message = decoders[msgtype](raw), reader.deserialize(raw, msgtype)
            assert isinstance(view, tuple)  # the fast path, not rosbags' fallback
            same_fields(view, message)
            # The contract decodes both to the same sample, bit for bit (or the same reason).
            assert decoded(topic, view) == decoded(topic, message)
            seen.add(msgtype)
    assert seen == set(VIEWS)


def decoded(role: str, message) -> tuple:
    """Sample type and field bytes the contract decodes ``message`` to, or its reason."""
    try:
        sample = decoder(role)(message)
    except InputError as err:
        return ('rejected', err.reason)
    return (type(sample).__name__,) + tuple(np.asarray(v, dtype=float).tobytes()
                                            for v in vars(sample).values())


def test_changing_joint_names_are_decoded_afresh():
    names = [['a', 'bb'], ['a', 'bb'], ['a', 'bc'], ['a'], [], ['é', 'bb']]
    js = TYPESTORE.types['sensor_msgs/msg/JointState']
    header = TYPESTORE.types['std_msgs/msg/Header'](
        stamp=TYPESTORE.types['builtin_interfaces/msg/Time'](sec=1, nanosec=2), frame_id='')
    with open_bag(FIXTURES / 'mcap_talker') as reader:
        decode = reader.decoder('sensor_msgs/msg/JointState')
        for name in names:
            msg = js(header=header, name=name, position=np.ones(len(name)),
                     velocity=np.zeros(0), effort=np.arange(len(name), dtype=float))
            raw = bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))
            same_fields(decode(raw), msg)


def test_irregular_cdr_falls_back_to_rosbags_and_its_errors():
    raw = joint_state(1_500_000_000, [1.0, 2.0, 3.0, 4.0])
    msg = TYPESTORE.deserialize_cdr(raw, 'sensor_msgs/msg/JointState')
    big = bytes(TYPESTORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState',
                                        little_endian=False))
    with open_bag(FIXTURES / 'mcap_talker') as reader:
        decode = reader.decoder('sensor_msgs/msg/JointState')
        from_big = decode(big)
        assert not isinstance(from_big, tuple)  # rosbags decoded it
        np.testing.assert_array_equal(from_big.effort, msg.effort)
        for broken in (raw[:len(raw) - 9], raw + bytes(8), raw[:20], b'\x00\x01'):
            with pytest.raises(BagError, match='does not decode'):
                reader.deserialize(broken, 'sensor_msgs/msg/JointState')
            with pytest.raises(BagError, match='does not decode'):
                decode(broken)
        assert reader.decoder('std_msgs/msg/String')(
            bytes(TYPESTORE.serialize_cdr(TYPESTORE.types['std_msgs/msg/String'](data='hi'),
                                          'std_msgs/msg/String'))).data == 'hi'


def test_a_stream_decoder_rereads_messages_whose_layout_changes():
    js = TYPESTORE.types['sensor_msgs/msg/JointState']
    time_type, header_type = (TYPESTORE.types['builtin_interfaces/msg/Time'],
                              TYPESTORE.types['std_msgs/msg/Header'])
    names = ['a', 'b', 'c', 'd']
    four, none = np.arange(4.0) - 1.5, np.zeros(0)
    # Same length, same names: only the counts tell position-only from effort-only.
    messages = [js(header=header_type(stamp=time_type(sec=i, nanosec=7 * i), frame_id=frame),
                   name=names, position=position, velocity=none, effort=effort)
                for i, (frame, position, effort) in enumerate(
                    [('base', four, none), ('base', none, four), ('base', none, four + 1),
                     ('bass', none, four), ('base', four, none)])]
    raws = [bytes(TYPESTORE.serialize_cdr(m, 'sensor_msgs/msg/JointState')) for m in messages]
    assert len(set(map(len, raws))) == 1
    with open_bag(FIXTURES / 'mcap_talker') as reader:
        decode = reader.decoder('sensor_msgs/msg/JointState')
        for msg, raw in zip(messages, raws):
            same_fields(decode(raw), msg)
        garbled = bytearray(raws[-1])
        garbled[-8:-4] = (1000).to_bytes(4, 'little')  # the velocity count (effort's is last)
        with pytest.raises(BagError, match='does not decode'):
            decode(bytes(garbled))
        same_fields(decode(raws[0]), messages[0])
