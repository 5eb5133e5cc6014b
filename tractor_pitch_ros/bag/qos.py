"""
Playback QoS: from the recorded offers, with ``--qos-profile-overrides-path`` files.

ROS-free: profiles are :class:`~tractor_pitch_ros.bag.reader.QosOffer` values (policy names
as rclpy spells them, durations in ns, ``None`` for "not set"); the node turns them into
``rclpy.qos.QoSProfile``.

Adaptation, as ``ros2 bag play`` does it, chosen so the replayed publisher matches every
subscriber the recorded ones matched:

- reliability: ``reliable`` unless every recorded publisher offered ``best_effort``
  (a reliable publisher serves reliable and best-effort subscribers alike);
- durability: ``transient_local`` when every recorded publisher offered it (the topic stays
  latched for late subscribers), else ``volatile``;
- history: keep-last, depth ``max(10, recorded depth)`` (keep-all where recorded so);
- deadline, lifespan and liveliness are not replayed: a recorded lifespan (``/rosout``: 10 s)
  would expire latched messages and a deadline refers to the recording's timing. An override
  file sets any of them per topic.

Override file (the format of ``ros2 bag play --qos-profile-overrides-path``)::

    /topic:
      reliability: best_effort      # reliable | best_effort | system_default
      durability: transient_local   # volatile | transient_local | system_default
      history: keep_last            # keep_last | keep_all | system_default
      depth: 10
      deadline: {sec: 0, nsec: 0}   # also lifespan, liveliness_lease_duration
      liveliness: automatic         # automatic | manual_by_topic | system_default
      avoid_ros_namespace_conventions: false

Policies may also be given as their rmw integers, as older files do.
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

import yaml

from tractor_pitch_ros.bag.reader import QosOffer, TopicInfo
from tractor_pitch_ros.core.errors import ParameterError

DEFAULT_DEPTH = 10
"""Keep-last depth of replayed publishers (``ros2 bag play``'s default)."""

_POLICIES = {
    'history': ('system_default', 'keep_last', 'keep_all'),
    'reliability': ('system_default', 'reliable', 'best_effort'),
    'durability': ('system_default', 'transient_local', 'volatile'),
    # rmw's 2 (manual_by_node) is deprecated and rclpy has no such policy.
    'liveliness': ('system_default', 'automatic', '', 'manual_by_topic'),
}
_DURATIONS = {'deadline': 'deadline_ns', 'lifespan': 'lifespan_ns',
              'liveliness_lease_duration': 'liveliness_lease_duration_ns'}


def playback_qos(topic: TopicInfo, override: QosOffer | None = None) -> QosOffer:
    """Return the QoS profile a replayed topic is published with (see the module docstring)."""
    if override is not None:
        return override
    offers = topic.qos
    best_effort = bool(offers) and all(q.reliability == 'best_effort' for q in offers)
    reliability = 'best_effort' if best_effort else 'reliable'
    durability = 'transient_local' if topic.transient_local else 'volatile'
    keep_all = bool(offers) and all(q.history == 'keep_all' for q in offers)
    depth = max([DEFAULT_DEPTH] + [q.depth for q in offers])
    return QosOffer(
        history='keep_all' if keep_all else 'keep_last', depth=depth,
        reliability=reliability, durability=durability, deadline_ns=None, lifespan_ns=None,
        liveliness='system_default', liveliness_lease_duration_ns=None,
        avoid_ros_namespace_conventions=False)


def _policy(path: Path, topic: str, key: str, value: Any) -> str:
    names = _POLICIES[key]
    if isinstance(value, bool):
        value = str(value)
    if isinstance(value, int) and 0 <= value < len(names) and names[value]:
        return names[value]
    if isinstance(value, str) and value and value.lower() in names:
        return value.lower()
    raise ParameterError(f'QoS overrides {path}: {topic}: {key} must be one of '
                         f'{", ".join(n for n in names if n)}, got {value!r}')


def _duration(path: Path, topic: str, key: str, value: Any) -> int | None:
    if not isinstance(value, dict) or set(value) - {'sec', 'nsec'} or not all(
            isinstance(v, int) and not isinstance(v, bool) and v >= 0 for v in value.values()):
        raise ParameterError(f'QoS overrides {path}: {topic}: {key} must be '
                             f'{{sec: N, nsec: N}} with integers >= 0, got {value!r}')
    ns = int(value.get('sec', 0)) * 1_000_000_000 + int(value.get('nsec', 0))
    return ns or None


def load_qos_overrides(path: str | Path, topics: dict[str, TopicInfo]) -> dict[str, QosOffer]:
    """Read an override file; each topic's profile starts from its adapted recorded one."""
    path = Path(path)
    try:
        data = yaml.safe_load(path.read_text())
    except OSError as err:
        raise ParameterError(f'QoS overrides {path}: cannot be read: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise ParameterError(f'QoS overrides {path}: not valid YAML: '
                             f'{str(err).splitlines()[0]}') from err
    if data is None:
        return {}
    if not isinstance(data, dict):
        raise ParameterError(f'QoS overrides {path}: expected a mapping of topic names to '
                             f'QoS policies')
    overrides: dict[str, QosOffer] = {}
    for name, policies in data.items():
        if not isinstance(policies, dict):
            raise ParameterError(f'QoS overrides {path}: {name}: expected a mapping of '
                                 f'policies, got {policies!r}')
        known = topics.get(name)
        base = playback_qos(known) if known else playback_qos(
            TopicInfo(str(name), '', 0, (), '', False))
        changes: dict[str, Any] = {}
        for key, value in policies.items():
            if key in _POLICIES:
                changes[key] = _policy(path, name, key, value)
            elif key in _DURATIONS:
                changes[_DURATIONS[key]] = _duration(path, name, key, value)
            elif key == 'depth':
                if not isinstance(value, int) or isinstance(value, bool) or value < 0:
                    raise ParameterError(f'QoS overrides {path}: {name}: depth must be an '
                                         f'integer >= 0, got {value!r}')
                changes['depth'] = value
            elif key == 'avoid_ros_namespace_conventions':
                changes[key] = bool(value)
            else:
                raise ParameterError(f'QoS overrides {path}: {name}: unknown policy {key!r}')
        overrides[str(name)] = replace(base, **changes)
    return overrides
