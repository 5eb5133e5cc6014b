"""
Long recordings for the benchmarks: a simulated bag's messages repeated, re-stamped.

``long_bag(path, seconds)`` simulates the paper's -0.5 g 4x4 braking run once (standard
sensors), then writes its messages again and again, each copy's header stamps and receive
times moved on by the run's length plus :data:`GAP_NS`, until ``seconds`` of recording;
``epoch_ns`` starts the recording at that absolute time (a recorder's Unix time; default
2026-01-01 00:00 UTC). Written with rosbags' public ``Writer`` API (mcap). The gap, longer
than the estimator's ``max_step_s``, restarts the filter at each copy (the speed jumps back
to the run's initial speed there), so every copy gives one braking event.
"""

from __future__ import annotations

import struct
from pathlib import Path

from rosbags.rosbag2 import Reader, Writer
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag.writer import write_bag
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.sim.run import run_scenario

EPOCH_NS = 1_767_225_600_000_000_000
"""2026-01-01 00:00:00 UTC."""

GAP_NS = 2_000_000_000
"""Silence between two copies, ns."""

_STAMP = struct.Struct('<iI')  # header.stamp, right after the 4-byte CDR encapsulation


def long_bag(path: Path, seconds: float, epoch_ns: int = EPOCH_NS, seed: int = 0) -> int:
    """Write a recording of at least ``seconds`` to the bag folder ``path``; message count."""
    base = path.with_name(path.name + '-base')
    if not base.exists():
        result = run_scenario(load_params(), 'brake', -0.5, seed=seed)
        write_bag(base, result.sensors)
    store = get_typestore(Stores.ROS2_JAZZY)
    with Reader(base) as reader:
        messages = [(conn.topic, timestamp, bytes(raw))
                    for conn, timestamp, raw in reader.messages()]
        types = {conn.topic: conn.msgtype for conn in reader.connections}
    first, last = messages[0][1], messages[-1][1]
    period = last - first + GAP_NS
    copies = max(1, -(-int(seconds * 1e9) // period))
    count = 0
    with Writer(path, version=9) as writer:
        conns = {topic: writer.add_connection(topic, msgtype, typestore=store)
                 for topic, msgtype in types.items()}
        write = writer.write
        for k in range(copies):
            shift = epoch_ns - first + k * period
            for topic, timestamp, raw in messages:
                data = bytearray(raw)
                sec, nsec = _STAMP.unpack_from(data, 4)
                ns = sec * 1_000_000_000 + nsec + shift
                _STAMP.pack_into(data, 4, ns // 1_000_000_000, ns % 1_000_000_000)
                write(conns[topic], timestamp + shift, bytes(data))
                count += 1
    return count
