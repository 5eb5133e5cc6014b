"""
``bag_replay`` on a recording cut short: it plays what is whole and logs the damage.

In a module of its own that runs after ``test_replay_node.py``: its ``env`` fixture moves
this process to its own ROS domain, which the modules before it must not share.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from test_bag_reader import joint_state_bag
from test_replay_node import (  # noqa: F401 - env, listener, module_listener, replay: fixtures
    assert_every_message_arrived, env, finish, listener, module_listener, replay,
    start_paused_and_resume, stored)

pytestmark = pytest.mark.ros


def storage_of(folder: Path) -> Path:
    return next(p for p in folder.iterdir() if p.suffix in ('.mcap', '.db3'))


@pytest.mark.parametrize('storage', ['mcap', 'sqlite3'])
def test_bag_replay_plays_what_a_cut_recording_holds_and_logs_the_damage(
        listener, replay, tmp_path, storage):  # noqa: F811 - fixtures
    folder = joint_state_bag(tmp_path / 'rec', storage=storage, n=600, period_ns=2_000_000)
    file = storage_of(folder)
    file.write_bytes(file.read_bytes()[:file.stat().st_size * 3 // 5])
    messages = stored(folder)
    assert 100 < len(messages['/wheel_torque']) < 600
    for topic in messages:
        listener.subscribe(topic, 'sensor_msgs/msg/JointState', latched=topic == '/config')
    rc, err = finish(start_paused_and_resume(listener, replay, folder, list(messages)))
    assert rc == 0, err
    assert_every_message_arrived(listener, messages)
    (line,) = [x for x in err.splitlines() if 'damaged recording' in x]
    assert 'cut short' in line and 'at byte' in line
    assert f'{sum(map(len, messages.values()))} complete messages recovered' in line

    rc, err = finish(replay(folder, '--strict'))
    assert rc == 2 and len(err.strip().splitlines()) == 1 and 'Traceback' not in err
    assert '--strict refuses damaged recordings' in err
