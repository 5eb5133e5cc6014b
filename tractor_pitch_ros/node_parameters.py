"""
The parameters each node of the suite declares, without rclpy.

The nodes declare their parameters from these tables (and, for ``pitch_estimator``, from the
fields of :class:`~tractor_pitch_ros.core.params.TractorParams` and
:class:`~tractor_pitch_ros.core.estimator.EstimatorSettings`); the parameter-file loader of the
CLIs (:mod:`tractor_pitch_ros.config`) refuses a key that no node of the suite declares and
the nodes warn about the keys of their own sections that they do not declare. A node added to
the suite adds its table to :data:`SUITE_NODES`.
"""

from __future__ import annotations

import difflib
from dataclasses import dataclass
from typing import Any, Optional

from tractor_pitch_ros.bag.contract import DEFAULT_JOINT_NAMES
from tractor_pitch_ros.core.control import CONTROLLER_FIELD_NAMES
from tractor_pitch_ros.core.params import FIELD_NAMES

ESTIMATOR_NODE = 'pitch_estimator'
REPLAY_NODE = 'bag_replay'
SIM_NODE = 'tractor_sim'
CONTROLLER_NODE = 'suspension_controller'

RCLPY_PARAMETERS = ('use_sim_time', 'start_type_description_service')
"""What every rclpy node of this ROS distribution (Jazzy) declares by itself."""

REALTIME_PRIORITY = (
    'realtime_priority', 0, 'run every thread of the node (executor, DDS) under SCHED_FIFO at '
    'this priority, 1-99 (needs CAP_SYS_NICE): keeps the latency when other processes share '
    'its core; 0: normal scheduling', True, (0, 99))
"""The one parameter the estimator, the simulator and the controller declare alike."""

ESTIMATOR_NODE_PARAMETERS: tuple[
        tuple[str, Any, str, bool, Optional[tuple[float, float]]], ...] = (
    ('joint_names', list(DEFAULT_JOINT_NAMES),
     'wheel joint names in the order front left, front right, rear left, rear right; input '
     'entries are matched by these names', False, None),
    ('frame_id', 'base_link', 'vehicle frame of the output and the markers (origin at the '
     'rear axle centre O, x forward, z up)', False, None),
    ('feedforward_frame_id', 'front_axle', 'front axle frame of pitch_feedforward (x forward, '
     'z up; force.z the front force that holds the body level, torque.y Q about the rear '
     'axle)', False, None),
    ('input_timeout_s', 0.5, 'an input silent for longer than this (wall time) is reported '
     'stale on /diagnostics [s]', False, (0.001, 3600.0)),
    ('future_stamp_tolerance_s', 0.5, 'a message stamped further than this ahead of the node '
     'clock is rejected as a future stamp [s]', False, (0.0, 3600.0)),
    ('marker_period_s', 0.05, 'minimum input-time interval between two marker updates [s]',
     False, (0.0, 3600.0)),
    ('marker_pitch_scale', 20.0, 'factor by which the drawn body pitch exaggerates the '
     'predicted pitch [1]', False, (0.0, 1000.0)),
    ('diagnostics_period_s', 1.0, 'period of the /diagnostics report (wall time) [s]', True,
     (0.01, 3600.0)),
    ('input_reliability', 'best_effort', 'QoS reliability of the input subscriptions: '
     'best_effort (sensor-data QoS, for live sensors) or reliable (a lossless replay, with '
     'a reliable publisher)', True, None),
    ('qos_depth', 100, 'history depth of the input subscriptions (sensor-data QoS): 0.2 s of '
     'IMU at its standard rate, so that no older backlog waits for the node [messages]', True,
     (1, 100000)),
    ('output_qos_depth', 1000, 'history depth of the numeric output and pitch_feedforward '
     '(reliable): how far a subscriber may fall behind without losing estimates [messages]',
     True, (1, 100000)),
    ('executor', 'events', 'rclpy executor that serves the node: events (rclpy.experimental.'
     'EventsExecutor, C++ event queue, the lower latency) or single_threaded '
     '(SingleThreadedExecutor)', True, None),
    REALTIME_PRIORITY,
)
"""
``pitch_estimator``'s own parameters beside the vehicle's and the filter's: (name, default,
description, read_only, range).
"""


SIM_NODE_PARAMETERS: tuple[tuple[str, Any, str, bool, Optional[tuple[float, float]]], ...] = (
    ('manoeuvre', 'brake', 'the run: brake (the paper\'s braking run) or traction', True, None),
    ('accel_g', 0.0, 'longitudinal acceleration of the run in g with the paper\'s sign '
     '(negative braking); 0: the manoeuvre\'s default (-0.5 g braking, +0.2 g traction) [g]',
     True, (-1.5, 1.5)),
    ('seed', 0, 'seed of the per-run sensor errors and the noise', True, (0, 2 ** 31 - 1)),
    ('profile', 'standard', 'sensor error profile: standard, noise-free or field-soil', True,
     None),
    ('wait_for_subscribers', 0, 'before the run, wait until imu and '
     'front_suspension_force_command have this many subscribers and publishers together '
     '(e.g. 3: estimator, controller and the controller\'s command) [nodes]', True, (0, 100)),
    ('wait_timeout_s', 30.0, 'longest wait for the subscribers; then the run starts anyway [s]',
     True, (0.0, 3600.0)),
    ('out_dir', '', 'folder for truth.csv (with the actuator columns), latency.csv and the '
     'bag of the published inputs at the end of the run; empty: nothing written', True, None),
    ('exit_when_done', True, 'leave after the run (a test or the CLI); false: stay up', True,
     None),
    REALTIME_PRIORITY,
)
"""
``tractor_sim``'s own parameters beside the vehicle's: (name, default, description,
read_only, range).
"""

CONTROLLER_NODE_PARAMETERS: tuple[
        tuple[str, Any, str, bool, Optional[tuple[float, float]]], ...] = (REALTIME_PRIORITY,)
"""``suspension_controller``'s own parameters beside its gains (same layout)."""


@dataclass(frozen=True)
class Option:
    """One option: node parameter name, type, default, command-line flags and help."""

    name: str
    kind: type
    default: Any
    flags: tuple[str, ...]
    help: str


REPLAY_OPTIONS = (
    Option('bag', str, '', (), 'bag folder (with metadata.yaml) or .mcap/.db3 storage file'),
    Option('rate', float, 1.0, ('-r', '--rate'), 'playback rate, > 0 (2 plays twice as fast)'),
    Option('loop', bool, False, ('-l', '--loop'), 'play the bag again and again'),
    Option('start_offset', float, 0.0, ('--start-offset',),
           'skip this much bag time from the first message, s'),
    Option('delay', float, 0.0, ('-d', '--delay'), 'wait this long before playing, s'),
    Option('wait_for_subscribers', float, 0.0, ('--wait-for-subscribers',),
           'before playing (and the delay), wait up to this long until every played topic '
           'has a matched subscriber, s; 0: do not wait'),
    Option('playback_duration', float, -1.0, ('--playback-duration',),
           'play this much bag time after the start offset, s; < 0: to the end'),
    Option('start_paused', bool, False, ('-p', '--start-paused'),
           'start paused (resume or play_next by service)'),
    Option('topics', list, [], ('--topics',), 'play only these topics (and --regex ones)'),
    Option('regex', str, '', ('-e', '--regex'), 'play only topics matching this regex'),
    Option('exclude_topics', list, [], ('--exclude-topics',), 'do not play these topics'),
    Option('exclude_regex', str, '', ('-x', '--exclude-regex'),
           'do not play topics matching this regex'),
    Option('remap', list, [], ('-m', '--remap'), 'publish topic FROM as TO: FROM:=TO ...'),
    Option('clock', float, 0.0, ('--clock',),
           'publish /clock at this frequency, Hz (bare --clock: 40 Hz; 0: off)'),
    Option('qos_profile_overrides_path', str, '', ('--qos-profile-overrides-path',),
           'YAML file of per-topic QoS overrides (ros2 bag play format)'),
    Option('progress', bool, True, ('--no-progress',),
           'no progress line (by default one is drawn on stderr when it is a terminal)'),
    Option('linger', float, 0.0, ('--linger',),
           'stay up this long after the end (latched topics, services), s; < 0: until Ctrl-C'),
    Option('realtime_priority', int, 0, ('--realtime-priority',),
           'play from a SCHED_FIFO thread of this priority, 1-99 (needs CAP_SYS_NICE): keeps '
           'the timing on a busy machine; 0: normal scheduling'),
    Option('strict', bool, False, ('--strict',),
           'refuse a damaged recording (cut short, no metadata.yaml): by default its complete '
           'messages play and the damage is logged'),
    Option('wait_for_all_acked', int, -1, ('--wait-for-all-acked',),
           'at the end wait this long for reliable subscribers to acknowledge every '
           'message, ms; 0: without limit; < 0: do not wait'),
)
"""``bag_replay``'s options, each a node parameter of the same name."""


def _estimator_names(*, settings: bool) -> tuple[str, ...]:
    names = FIELD_NAMES + tuple(p[0] for p in ESTIMATOR_NODE_PARAMETERS)
    if settings:
        # The estimator's module costs a second of imports (scipy): only when a key needs it.
        from tractor_pitch_ros.core.estimator import SETTING_NAMES
        names += SETTING_NAMES
    return names


SUITE_NODES = {
    ESTIMATOR_NODE: _estimator_names,
    REPLAY_NODE: lambda *, settings: tuple(o.name for o in REPLAY_OPTIONS),
    SIM_NODE: lambda *, settings: FIELD_NAMES + tuple(p[0] for p in SIM_NODE_PARAMETERS),
    CONTROLLER_NODE: lambda *, settings: (CONTROLLER_FIELD_NAMES
                                          + tuple(p[0] for p in CONTROLLER_NODE_PARAMETERS)),
}
"""Each node of the suite and the function that lists the names it declares."""


def declared_names(node: str, *, settings: bool = True) -> frozenset[str]:
    """
    Every parameter ``node`` declares, rclpy's own included.

    ``settings=False`` leaves out the estimator's filter settings, whose module is slow to
    import: a check that finds every key without them need not import it.
    """
    return frozenset(SUITE_NODES[node](settings=settings)) | frozenset(RCLPY_PARAMETERS)


def undeclared(names: list[str], nodes: tuple[str, ...]) -> list[str]:
    """Return the ``names`` that none of ``nodes`` declares, in their order."""
    cheap = frozenset().union(*(declared_names(n, settings=False) for n in nodes))
    rest = [name for name in names if name not in cheap]
    if not rest:
        return rest
    known = frozenset().union(*(declared_names(n) for n in nodes))
    return [name for name in rest if name not in known]


def closest(name: str, candidates: Any) -> Optional[str]:
    """Return the candidate most like ``name`` (difflib's ratio >= 0.6), or None."""
    matches = difflib.get_close_matches(name, sorted(candidates), n=1)
    return matches[0] if matches else None


def unknown_hint(name: str, nodes: tuple[str, ...]) -> str:
    """
    Say what ``name`` may have meant, for a name that none of ``nodes`` declares.

    Another node of the suite that declares it is named first; then the closest name of
    ``nodes`` ("did you mean ..."), then the closest of another node; an empty string when
    nothing is close.
    """
    others = [n for n in SUITE_NODES if n not in nodes]
    owners = [n for n in others if name in declared_names(n)]
    if owners:
        return f'; {", ".join(owners)} declares it, {", ".join(nodes)} does not'
    best = closest(name, frozenset().union(*(declared_names(n) for n in nodes)))
    if best:
        return f'; did you mean {best}?'
    for other in others:
        best = closest(name, declared_names(other))
        if best:
            return f'; did you mean {best} (a parameter of {other})?'
    return ''
