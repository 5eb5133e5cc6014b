"""The ROS-free playback core (schedule, rate, loop, offset, delay, duration, controls, QoS)."""

from __future__ import annotations

import heapq
import itertools
import math
import os
import threading
from dataclasses import replace

import numpy as np
import pytest

from tractor_pitch_ros.bag.player import (
    NS, PlaybackClock, Player, PlayOptions, parse_remap, set_realtime_priority)
from tractor_pitch_ros.bag.qos import load_qos_overrides, playback_qos
from tractor_pitch_ros.bag.reader import QosOffer, TopicInfo
from tractor_pitch_ros.core.errors import ParameterError

T0 = 1_700_000_000 * NS
"""Bag start: bag time is epoch nanoseconds, far from the fake wall clock's zero."""


class FakeTime:
    """A wall clock that advances only when the player waits, with scheduled actions."""

    def __init__(self) -> None:
        self.t = 0
        self._events: list[tuple[int, int, object]] = []
        self._order = itertools.count()

    def now(self) -> int:
        return self.t

    def at(self, wall_s: float, action) -> None:
        heapq.heappush(self._events, (round(wall_s * NS), next(self._order), action))

    def wait(self, _cond, timeout: float | None) -> None:
        target = None if timeout is None else self.t + max(1, round(timeout * NS))
        if self._events and (target is None or self._events[0][0] <= target):
            when, _, action = heapq.heappop(self._events)
            self.t = max(self.t, when)
            action()
            return
        if target is None:
            raise AssertionError('the player would wait forever')
        self.t = target


def messages(stamps_s, topic='/a'):
    """Messages at bag times T0 + stamps (s), the payload naming their index."""
    return [(topic, 'pkg/msg/T', T0 + round(s * NS), f'{topic}:{i}'.encode())
            for i, s in enumerate(stamps_s)]


def make_player(msgs, fake=None, **options):
    """Make a player over ``msgs`` on a fake clock; return it, the clock and the publish log."""
    fake = fake or FakeTime()
    log: list[tuple[str, int, bytes]] = []
    msgs = sorted(msgs, key=lambda m: m[2])

    def source(start, stop):
        return iter([m for m in msgs if m[2] >= start and (stop is None or m[2] < stop)])

    def publish(topic, data):
        log.append((topic, fake.now(), data))

    player = Player(source, publish, PlayOptions(**options), msgs[0][2], msgs[-1][2],
                    now_ns=fake.now, wait=fake.wait, spin_margin_s=0.0)
    return player, fake, log


def wall_s(log):
    return np.array([t for _topic, t, _data in log]) / NS


STAMPS = np.round(np.sort(np.random.default_rng(7).uniform(0.0, 2.0, 40)), 6)
STAMPS[0] = 0.0


def test_rate_one_publishes_every_message_at_its_recorded_offset():
    player, _fake, log = make_player(messages(STAMPS))
    assert player.run() == len(STAMPS)
    np.testing.assert_allclose(wall_s(log), STAMPS, atol=1e-9)
    assert [d for _t, _w, d in log] == [m[3] for m in messages(STAMPS)]


@pytest.mark.parametrize('rate', [2.0, 0.5, 10.0])
def test_rate_scales_the_wall_schedule(rate):
    player, _fake, log = make_player(messages(STAMPS), rate=rate)
    player.run()
    np.testing.assert_allclose(wall_s(log), STAMPS / rate, atol=1e-9)


def test_rate_two_halves_the_wall_duration():
    player, fake, _log = make_player(messages(STAMPS), rate=2.0)
    player.run()
    assert fake.now() / NS == pytest.approx(STAMPS[-1] / 2.0, abs=1e-9)


def test_loop_repeats_the_bag_right_after_its_last_message():
    player, _fake, log = make_player(messages([0.0, 0.1, 0.3]), loop=True)

    def publish_and_count(topic, data, inner=player._publish):
        inner(topic, data)
        if len(log) == 9:
            player.stop()
    player._publish = publish_and_count
    player.run()
    assert [d for _t, _w, d in log] == [b'/a:0', b'/a:1', b'/a:2'] * 3
    np.testing.assert_allclose(wall_s(log), [0.0, 0.1, 0.3, 0.3, 0.4, 0.6, 0.6, 0.7, 0.9],
                               atol=1e-9)
    assert player.loops == 2


def test_start_offset_skips_the_bag_time_before_it():
    player, _fake, log = make_player(messages(STAMPS), start_offset_s=0.5)
    player.run()
    kept = STAMPS[STAMPS >= 0.5]
    np.testing.assert_allclose(wall_s(log), kept - 0.5, atol=1e-9)


def test_delay_waits_before_the_first_message_only():
    player, _fake, log = make_player(messages(STAMPS), delay_s=0.75, loop=False)
    player.run()
    np.testing.assert_allclose(wall_s(log), STAMPS + 0.75, atol=1e-9)


def test_playback_duration_stops_after_that_much_bag_time():
    player, _fake, log = make_player(messages(STAMPS), start_offset_s=0.2,
                                     playback_duration_s=0.6)
    player.run()
    kept = STAMPS[(STAMPS >= 0.2) & (STAMPS < 0.8)]
    np.testing.assert_allclose(wall_s(log), kept - 0.2, atol=1e-9)
    assert player.progress().duration_ns <= round(0.6 * NS)


def test_loop_replays_the_offset_and_duration_window():
    player, _fake, log = make_player(messages([0.0, 0.1, 0.2, 0.3]), loop=True,
                                     start_offset_s=0.1, playback_duration_s=0.15)

    def publish_and_count(topic, data, inner=player._publish):
        inner(topic, data)
        if len(log) == 4:
            player.stop()
    player._publish = publish_and_count
    player.run()
    assert [d for _t, _w, d in log] == [b'/a:1', b'/a:2'] * 2


def test_pause_freezes_playback_and_resume_continues_where_it_was():
    player, fake, log = make_player(messages([0.0, 0.1, 0.2, 0.3]))
    fake.at(0.15, player.pause)
    fake.at(1.15, player.resume)
    player.run()
    np.testing.assert_allclose(wall_s(log), [0.0, 0.1, 1.2, 1.3], atol=1e-9)


def test_toggle_paused_flips_the_state():
    player, fake, log = make_player(messages([0.0, 0.1, 0.2]))
    states = []
    fake.at(0.05, lambda: states.append(player.toggle_paused()))
    fake.at(0.55, lambda: states.append(player.toggle_paused()))
    player.run()
    assert states == [True, False]
    np.testing.assert_allclose(wall_s(log), [0.0, 0.6, 0.7], atol=1e-9)


def test_step_publishes_the_next_message_at_once_while_paused():
    player, fake, log = make_player(messages([0.0, 0.1, 0.2, 5.0]), start_paused=True)
    results = []
    fake.at(1.0, lambda: results.append(player.step()))
    fake.at(1.5, lambda: results.append(player.step()))
    fake.at(2.0, lambda: (results.append(player.bag_ns()), player.resume()))
    player.run()
    assert results[:2] == [True, True]
    assert results[2] == T0 + round(0.1 * NS)  # the bag clock sits on the stepped message
    np.testing.assert_allclose(wall_s(log), [1.0, 1.5, 2.1, 6.9], atol=1e-9)


def test_step_does_nothing_while_playing_or_after_the_end():
    player, fake, log = make_player(messages([0.0, 0.1]))
    results = []
    fake.at(0.05, lambda: results.append(player.step()))
    player.run()
    assert results == [False]
    assert len(log) == 2
    assert not player.step()


def test_set_rate_changes_the_schedule_from_then_on():
    player, fake, log = make_player(messages([0.0, 0.4, 0.8, 1.2]))
    fake.at(0.5, lambda: player.set_rate(4.0))
    player.run()
    np.testing.assert_allclose(wall_s(log), [0.0, 0.4, 0.575, 0.675], atol=1e-9)
    with pytest.raises(ParameterError, match='rate must be a finite number > 0'):
        player.set_rate(0.0)


def test_bag_clock_follows_rate_and_pause():
    fake = FakeTime()
    clock = PlaybackClock(fake.now, rate=2.0)
    clock.jump(T0)
    fake.t += NS
    assert clock.bag_ns() == T0 + 2 * NS
    clock.set_paused(True)
    fake.t += NS
    assert clock.bag_ns() == T0 + 2 * NS
    clock.set_paused(False)
    clock.set_rate(0.5)
    fake.t += 2 * NS
    assert clock.bag_ns() == T0 + 3 * NS
    assert clock.wall_ns(T0 + 4 * NS) == fake.t + 2 * NS


def test_progress_reports_bag_time_count_and_state():
    player, fake, _log = make_player(messages([0.0, 0.5, 1.0]))
    snapshots = []
    fake.at(0.6, lambda: snapshots.append(player.progress()))
    player.run()
    (mid,) = snapshots
    assert mid.elapsed_ns == round(0.6 * NS) and mid.duration_ns == NS
    assert mid.published == 2 and not mid.paused and not mid.finished
    assert player.progress().finished


def test_stop_ends_a_paused_run_from_another_thread():
    player, _fake, log = make_player(messages([0.0, 0.1]), start_paused=True)
    real = Player(player._source, lambda topic, data: log.append((topic, 0, data)),
                  PlayOptions(start_paused=True), T0, T0 + NS)
    thread = threading.Thread(target=real.run)
    thread.start()
    real.stop()
    thread.join(timeout=10.0)
    assert not thread.is_alive() and real.finished and log == []


def test_real_clock_plays_in_order_and_records_lateness():
    msgs = messages(np.arange(20) * 1e-3)
    player, _fake, log = make_player(msgs)
    real = Player(player._source, lambda topic, data: log.append((topic, 0, data)),
                  PlayOptions(rate=1.0), msgs[0][2], msgs[-1][2], record_lateness=True)
    assert real.run() == 20
    assert [d for _t, _w, d in log] == [m[3] for m in msgs]
    assert len(real.lateness_ns) == 20 and min(real.lateness_ns) >= 0


@pytest.mark.parametrize('options, selected', [
    ({}, {'/a': '/a', '/b/x': '/b/x', '/c': '/c'}),
    ({'topics': ('/a',)}, {'/a': '/a'}),
    ({'topics_regex': '^/b'}, {'/b/x': '/b/x'}),
    ({'topics': ('/a',), 'topics_regex': 'x$'}, {'/a': '/a', '/b/x': '/b/x'}),
    ({'exclude_topics': ('/a',)}, {'/b/x': '/b/x', '/c': '/c'}),
    ({'exclude_regex': '/b|/c'}, {'/a': '/a'}),
    ({'topics_regex': '.', 'exclude_regex': 'c'}, {'/a': '/a', '/b/x': '/b/x'}),
    ({'remap': {'/a': '/renamed'}, 'exclude_topics': ('/c',)},
     {'/a': '/renamed', '/b/x': '/b/x'}),
])
def test_filters_and_remap_select_what_they_say(options, selected):
    assert PlayOptions(**options).select(['/a', '/b/x', '/c']) == selected


def test_relative_and_absolute_names_are_the_same_topic_to_filters():
    options = PlayOptions(topics=('/imu', 'wheel_slip'), exclude_regex='^/wheel_slip$',
                          remap={'/imu': '/replayed/imu'})
    assert options.select(['imu', '/wheel_slip', 'ground_speed']) == {'imu': '/replayed/imu'}
    assert PlayOptions(topics_regex='^/gr').select(['ground_speed']) == {
        'ground_speed': 'ground_speed'}


def test_remap_rules_parse_like_ros2_bag_play():
    assert parse_remap(['/a:=/b', '/c:=d']) == {'/a': '/b', '/c': 'd'}
    with pytest.raises(ParameterError, match="'/a=/b' is not of the form FROM:=TO"):
        parse_remap(['/a=/b'])


@pytest.mark.parametrize('options, message', [
    ({'rate': 0.0}, 'rate must be a finite number > 0'),
    ({'rate': -1.0}, 'rate must be a finite number > 0'),
    ({'rate': math.inf}, 'rate must be a finite number > 0'),
    ({'rate': math.nan}, 'rate must be a finite number > 0'),
    ({'start_offset_s': -1.0}, 'start_offset_s must be a finite number >= 0'),
    ({'delay_s': math.nan}, 'delay_s must be a finite number >= 0'),
    ({'clock_hz': -5.0}, 'clock_hz must be a finite number >= 0'),
    ({'playback_duration_s': 0.0}, 'playback_duration_s must be > 0'),
    ({'topics_regex': '('}, 'topics_regex .* is not a valid regular expression'),
    ({'exclude_regex': '[a'}, 'exclude_regex .* is not a valid regular expression'),
])
def test_invalid_options_are_parameter_errors(options, message):
    with pytest.raises(ParameterError, match=message):
        PlayOptions(**options)


def offer(**changes) -> QosOffer:
    base = QosOffer(history='keep_last', depth=5, reliability='reliable', durability='volatile',
                    deadline_ns=None, lifespan_ns=None, liveliness='automatic',
                    liveliness_lease_duration_ns=None, avoid_ros_namespace_conventions=False)
    return replace(base, **changes)


def topic(*offers: QosOffer) -> TopicInfo:
    return TopicInfo('/t', 'std_msgs/msg/String', 1, offers, '', True)


@pytest.mark.parametrize('offers, reliability, durability, depth', [
    ((offer(),), 'reliable', 'volatile', 10),
    ((offer(reliability='best_effort', depth=50),), 'best_effort', 'volatile', 50),
    ((offer(reliability='best_effort'), offer()), 'reliable', 'volatile', 10),
    ((offer(durability='transient_local'),), 'reliable', 'transient_local', 10),
    ((offer(durability='transient_local'), offer()), 'reliable', 'volatile', 10),
    ((), 'reliable', 'volatile', 10),
])
def test_playback_qos_adapts_the_recorded_offers(offers, reliability, durability, depth):
    qos = playback_qos(topic(*offers))
    assert (qos.reliability, qos.durability, qos.depth) == (reliability, durability, depth)
    assert qos.lifespan_ns is None and qos.deadline_ns is None


def test_recorded_lifespan_and_deadline_are_not_replayed():
    qos = playback_qos(topic(offer(lifespan_ns=10 * NS, deadline_ns=NS,
                                   durability='transient_local')))
    assert qos.lifespan_ns is None and qos.deadline_ns is None
    assert qos.durability == 'transient_local'


def test_override_file_sets_policies_per_topic(tmp_path):
    path = tmp_path / 'qos.yaml'
    path.write_text('/t:\n  reliability: best_effort\n  durability: 1\n  history: keep_all\n'
                    '  depth: 3\n  deadline: {sec: 1, nsec: 5}\n  lifespan: {sec: 0, nsec: 0}\n'
                    '/other:\n  reliability: reliable\n')
    overrides = load_qos_overrides(path, {'/t': topic(offer())})
    t = overrides['/t']
    assert (t.reliability, t.durability, t.history, t.depth) == (
        'best_effort', 'transient_local', 'keep_all', 3)
    assert t.deadline_ns == NS + 5 and t.lifespan_ns is None
    assert overrides['/other'].reliability == 'reliable'


@pytest.mark.parametrize('text, message', [
    ('/t: 3\n', '/t: expected a mapping of policies'),
    ('- /t\n', 'expected a mapping of topic names'),
    ('/t:\n  reliability: sometimes\n', 'reliability must be one of system_default, '
                                        'reliable, best_effort'),
    ('/t:\n  depth: -1\n', 'depth must be an integer >= 0'),
    ('/t:\n  deadline: 5\n', r'deadline must be \{sec: N, nsec: N\}'),
    ('/t:\n  colour: red\n', "unknown policy 'colour'"),
    ('/t: [\n', 'not valid YAML'),
])
def test_bad_override_files_are_parameter_errors(tmp_path, text, message):
    path = tmp_path / 'qos.yaml'
    path.write_text(text)
    with pytest.raises(ParameterError, match=message):
        load_qos_overrides(path, {})


def test_realtime_priority_applies_to_the_calling_thread_or_says_why_not():
    result = {}

    def run():
        result['problem'] = set_realtime_priority(5)
        result['policy'] = os.sched_getscheduler(0)
    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    if result['problem']:
        assert 'not granted' in result['problem']
    else:
        assert result['policy'] == os.SCHED_FIFO
    assert os.sched_getscheduler(0) == os.SCHED_OTHER  # this thread is untouched
    with pytest.raises(ParameterError, match='realtime priority must be in 1-99'):
        set_realtime_priority(100)
