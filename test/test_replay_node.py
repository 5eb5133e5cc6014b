"""
``bag_replay`` as a real process over loopback DDS, heard by a subscriber of the test's own.

Every test starts the replay node as a subprocess (same ``ROS_DOMAIN_ID`` as this process,
loopback only) and listens with raw subscriptions in an rclpy context of its own, so what is
compared is the CDR that crossed DDS. Playback that must not start before the listener is
matched starts paused and is resumed by the node's own service.
"""

from __future__ import annotations

import os
import pty
import re
import shutil
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from test_bag_reader import (
    EXPECTED_COUNTS, FIXTURE_BAGS, FIXTURES, QOS_VOLATILE, joint_state, joint_state_bag,
    write_bag)
from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.nodes.processes import ros_env, stop
from tractor_pitch_ros.nodes.replay_node import message_class

pytestmark = pytest.mark.ros

NS = 1_000_000_000
TIMEOUT_S = 20.0


class Listener:
    """Raw subscriptions in this process; records (receive time ns, CDR bytes) per topic."""

    def __init__(self) -> None:
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node('replay_listener', context=self.context,
                                      enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.lock = threading.Lock()
        self.received: dict[str, list[tuple[int, bytes]]] = {}
        self.clock: list[tuple[int, int]] = []
        self._subs = []
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self.executor.spin_once(timeout_sec=0.05)
            except Exception:  # shutting down
                return

    def subscribe(self, topic: str, msgtype: str, *, latched: bool = False) -> None:
        qos = QoSProfile(history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                         durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                                     else DurabilityPolicy.VOLATILE))
        self.received.setdefault(topic, [])

        def callback(raw: bytes) -> None:
            with self.lock:
                self.received[topic].append((time.monotonic_ns(), raw))
        self._subs.append(self.node.create_subscription(
            message_class(msgtype), topic, callback, qos, raw=True))

    def subscribe_clock(self) -> None:
        def callback(msg: Clock) -> None:
            with self.lock:
                self.clock.append((time.monotonic_ns(),
                                   msg.clock.sec * NS + msg.clock.nanosec))
        self._subs.append(self.node.create_subscription(Clock, '/clock', callback, 100))

    def wait(self, condition, timeout_s: float = TIMEOUT_S) -> bool:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            with self.lock:
                if condition():
                    return True
            time.sleep(0.02)
        return False

    def count(self, topic: str) -> int:
        with self.lock:
            return len(self.received[topic])

    def payloads(self, topic: str) -> list[bytes]:
        with self.lock:
            return [raw for _t, raw in self.received[topic]]

    def wait_matched(self, topics, timeout_s: float = TIMEOUT_S) -> None:
        """Wait until our subscriptions on ``topics`` are matched with a publisher."""
        subs = [s for s in self._subs if s.topic_name in topics]
        ok = self.wait(lambda: all(s.get_publisher_count() > 0 for s in subs)
                       and all(self.node.count_publishers(t) > 0 for t in topics), timeout_s)
        assert ok, f'no publisher matched for {topics}'
        time.sleep(0.3)  # the writers' side of the match completes a moment later

    def call(self, service: str, srv_type=Trigger, request=None):
        client = self.node.create_client(srv_type, f'/bag_replay/{service}')
        try:
            assert client.wait_for_service(timeout_sec=TIMEOUT_S), f'no service {service}'
            future = client.call_async(request or srv_type.Request())
            deadline = time.monotonic() + TIMEOUT_S
            while not future.done() and time.monotonic() < deadline:
                time.sleep(0.01)
            assert future.done(), f'{service} did not answer'
            return future.result()
        finally:
            self.node.destroy_client(client)

    def set_rate(self, rate: float) -> bool:
        request = SetParameters.Request(parameters=[ParameterMsg(
            name='rate', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                              double_value=rate))])
        return self.call('set_parameters', SetParameters, request).results[0].successful

    def reset(self) -> None:
        for sub in self._subs:
            self.node.destroy_subscription(sub)
        self._subs.clear()
        with self.lock:
            self.received.clear()
            self.clock.clear()

    def close(self) -> None:
        self.reset()
        self.context.try_shutdown()
        self._thread.join(timeout=5.0)
        self.node.destroy_node()


@pytest.fixture(scope='module')
def env():
    return ros_env()  # this process and every child: loopback, the same own domain


@pytest.fixture(scope='module')
def module_listener(env):
    listener = Listener()
    yield listener
    listener.close()


@pytest.fixture
def listener(module_listener):
    yield module_listener
    module_listener.reset()


@pytest.fixture
def replay(env):
    """Start ``bag_replay`` processes; every one still running at the end is stopped."""
    procs: list[subprocess.Popen] = []

    def start(*args: str) -> subprocess.Popen:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'tractor_pitch_ros.nodes.replay_node', *map(str, args)],
            env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        procs.append(proc)
        return proc
    yield start
    for proc in procs:
        stop(proc)


def padded(stored: bytes) -> bytes:
    """
    Return a stored CDR message as DDS delivers it: zero-padded to a multiple of 4 bytes.

    rosbag2 recorded some messages without the encapsulation's trailing alignment; the DDS
    serialized payload always carries it, so the receiver gets up to 3 more zero bytes.
    """
    return stored + bytes(-len(stored) % 4)


def finish(proc: subprocess.Popen, timeout_s: float = TIMEOUT_S) -> tuple[int, str]:
    """Wait for the node to end by itself; its exit status and stderr."""
    _out, err = proc.communicate(timeout=timeout_s)
    return proc.returncode, err


def stored(bag: Path, topics=None) -> dict[str, list[tuple[int, bytes]]]:
    """Return the bag's messages per topic, as the reader yields them."""
    result: dict[str, list[tuple[int, bytes]]] = {}
    with open_bag(bag) as reader:
        for topic, _m, t, raw in reader.messages(topics):
            result.setdefault(topic, []).append((t, raw))
    return result


def start_paused_and_resume(listener, replay, bag, topics, *options):
    """Start paused, wait until ``topics`` are matched, resume; return the process."""
    proc = replay(bag, '--start-paused', *options)
    listener.wait_matched(topics)
    assert listener.call('resume').success
    return proc


@pytest.fixture(scope='module')
def tractor_bag(tmp_path_factory):
    """Write a tractor-like bag here: JointState topics, one of them latched."""
    return joint_state_bag(tmp_path_factory.mktemp('bags') / 'tractor', n=50,
                           period_ns=20_000_000)


def assert_every_message_arrived(listener, messages) -> None:
    """Check that every stored message arrived on its topic, in order, byte-identical."""
    assert listener.wait(lambda: all(len(listener.received[t]) >= len(m)
                                     for t, m in messages.items()), 5.0)
    for topic, expected in messages.items():
        assert listener.payloads(topic) == [padded(raw) for _t, raw in expected], topic


def play_everything_and_compare(listener, replay, bag: Path, *options: str) -> None:
    messages = stored(bag)
    with open_bag(bag) as reader:
        types = {name: info.msgtype for name, info in reader.topics.items()}
    for topic in messages:
        listener.subscribe(topic, types[topic])
    proc = start_paused_and_resume(listener, replay, bag, list(messages), *options)
    rc, err = finish(proc)
    assert rc == 0, err
    assert_every_message_arrived(listener, messages)


def test_wait_for_subscribers_holds_the_playback_until_a_late_subscriber_matched(
        listener, replay, tractor_bag):
    messages = stored(tractor_bag)
    # Without the wait the whole bag (1 s at rate 4) would be over before anyone listens.
    proc = replay(tractor_bag, '--wait-for-subscribers', '30', '--rate', '4')
    time.sleep(1.5)
    for topic in messages:
        listener.subscribe(topic, 'sensor_msgs/msg/JointState', latched=topic == '/config')
    rc, err = finish(proc)
    assert rc == 0, err
    assert_every_message_arrived(listener, messages)


@pytest.mark.parametrize('bag', FIXTURE_BAGS)
def test_every_fixture_message_arrives_in_order_byte_identical(listener, replay, bag):
    assert {t: len(m) for t, m in stored(FIXTURES / bag).items()} == EXPECTED_COUNTS[bag]
    play_everything_and_compare(listener, replay, FIXTURES / bag, '--rate', '10')


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_every_message_of_a_written_tractor_bag_arrives(listener, replay, tmp_path, storage):
    bag = joint_state_bag(tmp_path / 'bag', storage=storage, n=40)
    play_everything_and_compare(listener, replay, bag, '--rate', '4')


def test_every_message_of_a_simulated_tractor_bag_arrives(listener, replay, tmp_path, env):
    simulate = subprocess.run(
        [sys.executable, '-m', 'tractor_pitch_ros.cli', 'simulate', '--out',
         str(tmp_path / 'sim')], env=env, capture_output=True, text=True, timeout=300)
    if 'invalid choice' in simulate.stderr:
        pytest.skip('tractor-pitch simulate is not there yet')
    assert simulate.returncode == 0, simulate.stderr
    bag = tmp_path / 'sim' / 'bag'
    # The simulator offers sensor-data QoS (best effort): to prove every message arrives,
    # play it reliable and keep-all through an override file, as a user of ros2 bag would.
    overrides = tmp_path / 'qos.yaml'
    overrides.write_text(''.join(f'{topic}:\n  reliability: reliable\n  history: keep_all\n'
                                 for topic in stored(bag)))
    play_everything_and_compare(listener, replay, bag, '--rate', '2',
                                '--qos-profile-overrides-path', str(overrides))


def test_rate_two_halves_the_wall_duration(listener, replay, tractor_bag):
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, tractor_bag, ['/wheel_torque'],
                                   '--rate', '2', '--realtime-priority', '10')
    assert finish(proc)[0] == 0
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) == 50)
    arrivals = np.array([t for t, _raw in listener.received['/wheel_torque']])
    recorded = np.array([t for t, _raw in stored(tractor_bag)['/wheel_torque']])
    wall = (arrivals[-1] - arrivals[0]) / NS
    bag = (recorded[-1] - recorded[0]) / NS
    assert wall == pytest.approx(bag / 2.0, rel=0.15)


def test_loop_repeats_the_bag(listener, replay, tractor_bag):
    expected = [padded(raw) for _t, raw in stored(tractor_bag)['/brake_torque']]
    listener.subscribe('/brake_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, tractor_bag, ['/brake_torque'],
                                   '--loop', '--rate', '5')
    assert listener.wait(lambda: len(listener.received['/brake_torque']) >= 2 * len(expected))
    assert proc.poll() is None  # still playing
    assert stop(proc) == 0
    got = listener.payloads('/brake_torque')
    assert got[:2 * len(expected)] == expected * 2


def test_start_offset_skips_the_start_of_the_bag(listener, replay, tractor_bag):
    messages = stored(tractor_bag)['/wheel_torque']
    start = min(m[0] for ms in stored(tractor_bag).values() for m in ms)
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, tractor_bag, ['/wheel_torque'],
                                   '--start-offset', '0.5', '--rate', '4')
    assert finish(proc)[0] == 0
    expected = [padded(raw) for t, raw in messages if t >= start + NS // 2]
    assert 0 < len(expected) < len(messages)
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) >= len(expected), 5)
    assert listener.payloads('/wheel_torque') == expected


def test_playback_duration_stops_playback(listener, replay, tractor_bag):
    messages = stored(tractor_bag)['/wheel_torque']
    start = min(m[0] for ms in stored(tractor_bag).values() for m in ms)
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, tractor_bag, ['/wheel_torque'],
                                   '--playback-duration', '0.3', '--rate', '4')
    assert finish(proc)[0] == 0
    expected = [padded(raw) for t, raw in messages if t < start + int(0.3 * NS)]
    assert 0 < len(expected) < len(messages)
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) >= len(expected), 5)
    time.sleep(0.2)
    assert listener.payloads('/wheel_torque') == expected


def test_delay_delays_the_first_message(listener, replay, tractor_bag):
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = replay(tractor_bag, '--delay', '2.5', '--rate', '4')
    rc, err = finish(proc)
    assert rc == 0, err
    # The node logs "playing" (system time) just before the delay begins.
    (started,) = re.findall(r'\[INFO\] \[(\d+)\.(\d+)\] \[bag_replay\]: playing', err)
    started_ns = int(started[0]) * NS + int(started[1])
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) > 0, 5)
    first = listener.received['/wheel_torque'][0][0] + time.time_ns() - time.monotonic_ns()
    assert (first - started_ns) / NS >= 2.5


def test_clock_follows_the_bag_time(listener, replay, tractor_bag):
    messages = stored(tractor_bag)
    start = min(m[0] for ms in messages.values() for m in ms)
    end = max(m[0] for ms in messages.values() for m in ms)
    listener.subscribe_clock()
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, tractor_bag, ['/clock', '/wheel_torque'],
                                   '--clock', '100')
    assert finish(proc)[0] == 0
    with listener.lock:
        clock = np.array(listener.clock)
        arrivals = list(listener.received['/wheel_torque'])
    assert len(clock) > 20
    stamps = clock[:, 1]
    assert np.all(np.diff(stamps) >= 0)
    assert stamps.min() >= start and stamps.max() <= end + NS // 10
    playing = clock[stamps > start]
    # While playing, /clock advances at the rate (1) against the wall clock.
    slope = np.polyfit((playing[:, 0] - playing[0, 0]) / NS,
                       (playing[:, 1] - playing[0, 1]) / NS, 1)[0]
    assert slope == pytest.approx(1.0, abs=0.15)
    # Each message arrives when /clock shows (about) its recorded time.
    recorded = [t for t, _raw in messages['/wheel_torque']]
    for (arrival, _raw), t in zip(arrivals[5:45:8], recorded[5:45:8]):
        shown = np.interp(arrival, clock[:, 0], clock[:, 1])
        assert abs(shown - t) / NS < 0.05


def test_pause_resume_step_and_set_rate_behave(listener, replay, tractor_bag):
    expected = [padded(raw) for _t, raw in stored(tractor_bag)['/wheel_torque']]
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = replay(tractor_bag, '--start-paused', '--topics', '/wheel_torque')
    listener.wait_matched(['/wheel_torque'])
    assert listener.call('is_paused').success
    for _ in range(3):
        assert listener.call('play_next').success
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) == 3, 5)
    time.sleep(0.3)
    assert listener.count('/wheel_torque') == 3  # paused: nothing more
    assert listener.set_rate(0.25)
    assert not listener.set_rate(-1.0)
    assert listener.call('toggle_paused').message == 'playing'
    assert not listener.call('play_next').success  # stepping works only while paused
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) >= 6, 5)
    assert listener.call('pause').message == 'paused'
    time.sleep(0.3)
    paused_at = listener.count('/wheel_torque')
    time.sleep(0.4)
    assert listener.count('/wheel_torque') == paused_at
    assert listener.set_rate(10.0)
    resumed = time.monotonic_ns()
    assert listener.call('resume').success
    rc, err = finish(proc)
    assert rc == 0, err
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) == 50, 5)
    assert listener.payloads('/wheel_torque') == expected
    # At rate 10 the rest of the 1 s bag takes well under its 0.25-rate time.
    last = listener.received['/wheel_torque'][-1][0]
    assert (last - resumed) / NS < (50 - paused_at) * 0.02 / 0.25 / 2


def test_latched_topic_reaches_a_late_subscriber(listener, replay, tractor_bag):
    (config,) = [padded(raw) for _t, raw in stored(tractor_bag)['/config']]
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, tractor_bag, ['/wheel_torque'],
                                   '--rate', '4', '--linger', '-1')
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) >= 40)
    time.sleep(0.5)  # playback is over; the node lingers
    listener.subscribe('/config', 'sensor_msgs/msg/JointState', latched=True)
    assert listener.wait(lambda: len(listener.received['/config']) >= 1, 10)
    assert listener.payloads('/config') == [config]
    assert stop(proc) == 0


def test_remap_and_filters_select_what_they_say(listener, replay, tractor_bag):
    messages = stored(tractor_bag)
    for topic in ('/renamed', '/wheel_torque', '/brake_torque', '/config'):
        listener.subscribe(topic, 'sensor_msgs/msg/JointState')
    proc = replay(tractor_bag, '--start-paused', '--topics', '/wheel_torque', '/config',
                  '--regex', 'brake', '--exclude-regex', 'conf', '--exclude-topics',
                  '/brake_torque', '--remap', '/wheel_torque:=/renamed', '--rate', '4')
    listener.wait_matched(['/renamed'])
    assert listener.node.count_publishers('/config') == 0
    assert listener.node.count_publishers('/brake_torque') == 0
    assert listener.call('resume').success
    assert finish(proc)[0] == 0
    assert listener.wait(lambda: len(listener.received['/renamed']) == 50, 5)
    assert listener.payloads('/renamed') == [padded(raw) for _t, raw in messages['/wheel_torque']]
    assert listener.count('/wheel_torque') == listener.count('/config') == 0
    assert listener.count('/brake_torque') == 0


def test_regex_selects_topics(listener, replay, tractor_bag):
    messages = stored(tractor_bag)
    listener.subscribe('/brake_torque', 'sensor_msgs/msg/JointState')
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, tractor_bag, ['/brake_torque'],
                                   '-e', '^/brake', '--rate', '4')
    assert listener.node.count_publishers('/wheel_torque') == 0
    assert finish(proc)[0] == 0
    assert listener.wait(lambda: len(listener.received['/brake_torque']) == 25, 5)
    assert listener.payloads('/brake_torque') == [padded(r) for _t, r in messages['/brake_torque']]
    assert listener.count('/wheel_torque') == 0


def test_unknown_types_are_named_once_and_the_rest_plays(listener, replay, tmp_path):
    torque = [(10**9 + i * 10**7, joint_state(10**9 + i * 10**7, [i] * 4)) for i in range(5)]
    bag = write_bag(tmp_path / 'bag', {
        '/mystery': ('my_pkg/msg/Mystery', [(10**9 + 5, bytes(8))], QOS_VOLATILE),
        '/wheel_torque': ('sensor_msgs/msg/JointState', torque, QOS_VOLATILE),
    }, msgdef={'my_pkg/msg/Mystery': 'int32 x'})
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState')
    proc = start_paused_and_resume(listener, replay, bag, ['/wheel_torque'])
    rc, err = finish(proc)
    assert rc == 0, err
    lines = [line for line in err.splitlines() if 'my_pkg/msg/Mystery' in line]
    assert len(lines) == 1 and '/mystery' in lines[0]
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) == 5, 5)
    assert listener.payloads('/wheel_torque') == [padded(raw) for _t, raw in torque]


def truncated_copy(tmp_path: Path) -> Path:
    target = tmp_path / 'truncated'
    shutil.copytree(FIXTURES / 'sqlite3_talker', target)
    db = target / 'talker.db3'
    db.chmod(0o644)
    db.write_bytes(db.read_bytes()[:10000])
    return target


@pytest.mark.parametrize('make_args, message', [
    (lambda tmp: [tmp / 'missing'], 'missing: no such file or directory'),
    (lambda tmp: [truncated_copy(tmp)], 'truncated or corrupt'),
    (lambda tmp: [tmp], 'folder has no metadata.yaml'),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--topics', '/none'], 'no playable topic'),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--rate', '0'], 'rate must be a finite number'),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--start-offset', '5'], 'beyond the end'),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--realtime-priority', '100'], 'in 1-99'),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--rate', 'fast'], "invalid float value: 'fast'"),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--remap', 'nothing'], 'not of the form FROM:=TO'),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--qos-profile-overrides-path', tmp / 'no.yaml'],
     'QoS overrides .*no.yaml: cannot be read'),
    (lambda tmp: [FIXTURES / 'mcap_talker', '--ros-args', '-p', 'rate:=-2.0'],
     'rate must be a finite number'),
    (lambda tmp: [], 'no bag given'),
])
def test_bad_input_is_one_line_and_a_nonzero_exit(replay, tmp_path, make_args, message):
    rc, err = finish(replay(*make_args(tmp_path)))
    assert rc == 2
    assert len(err.strip().splitlines()) == 1, err
    assert 'Traceback' not in err
    assert re.search(message, err), err


def test_qos_override_file_changes_the_published_profile(
        listener, replay, tractor_bag, tmp_path):
    overrides = tmp_path / 'qos.yaml'
    overrides.write_text('/wheel_torque:\n  durability: transient_local\n  history: keep_all\n')
    # A late, latched subscriber gets every message: the override made the topic
    # transient-local with a keep-all history (recorded: volatile, depth 10).
    listener.subscribe('/wheel_torque', 'sensor_msgs/msg/JointState', latched=True)
    proc = replay(tractor_bag, '--qos-profile-overrides-path', overrides, '--rate', '4',
                  '--linger', '-1', '--topics', '/wheel_torque')
    assert listener.wait(lambda: len(listener.received['/wheel_torque']) == 50)
    infos = listener.node.get_publishers_info_by_topic('/wheel_torque')
    assert [i.qos_profile.durability for i in infos] == [DurabilityPolicy.TRANSIENT_LOCAL]
    assert stop(proc) == 0


def test_progress_line_is_drawn_on_a_terminal_only(env, tractor_bag):
    main, child = pty.openpty()
    try:
        proc = subprocess.Popen(
            [sys.executable, '-m', 'tractor_pitch_ros.nodes.replay_node', str(tractor_bag),
             '--rate', '0.5'], env=env, stdout=subprocess.DEVNULL, stderr=child)
        os.close(child)
        output = b''
        while True:
            try:
                chunk = os.read(main, 4096)
            except OSError:  # the child closed the terminal
                break
            if not chunk:
                break
            output += chunk
        assert proc.wait(timeout=TIMEOUT_S) == 0
    finally:
        os.close(main)
    lines = output.decode().split('\r')
    progress = [line for line in lines if 'msgs' in line]
    assert len(progress) >= 4  # 2 s of playback, four lines a second
    assert re.search(r'\[done\]\s+0\.98\d / 0\.98\d s  rate 0\.5  76 msgs', progress[-1])
    # The same run with stderr piped has no progress line.
    piped = subprocess.run(
        [sys.executable, '-m', 'tractor_pitch_ros.nodes.replay_node', str(tractor_bag),
         '--rate', '8'], env=env, capture_output=True, text=True, timeout=TIMEOUT_S)
    assert piped.returncode == 0 and 'msgs' not in piped.stderr
