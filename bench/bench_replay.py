"""
Benchmark of ``bag_replay``'s playback: timing precision at rate 1, throughput at full speed.

Plays a simulated tractor bag (``tractor-pitch simulate``: 5 s, about 1000 messages/s over
five topics) through the real player and real rclpy publishers (raw CDR, loopback DDS, no
subscriber) and prints:

- the 99th-percentile (and median, max) error of each message's publish time against its
  scheduled wall time at rate 1 (target <= 0.25 ms), for the shipped wait (sleep, then spin
  the last ``spin_margin``) and, for reference, for a plain sleep;
- the sustained messages per second at the highest rate (every deadline already due), with
  the bag read from storage as in playback (target >= 100,000/s).

Run: ``.venv/bin/python bench/bench_replay.py`` (``make bench`` runs every benchmark).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import rclpy

from tractor_pitch_ros.bag.player import (
    SPIN_MARGIN_S, Player, PlayOptions, set_realtime_priority)
from tractor_pitch_ros.bag.qos import playback_qos
from tractor_pitch_ros.bag.reader import BagReader, open_bag
from tractor_pitch_ros.nodes.processes import ros_env
from tractor_pitch_ros.nodes.replay_node import message_class, qos_profile, raw_publishing

TARGET_P99_MS = 0.25
TARGET_RATE = 100_000
FULL_SPEED = 1e9
"""A rate at which every message is due at once: the player publishes as fast as it can."""


def publishers(node, bag: BagReader) -> dict:
    return {name: node.create_publisher(message_class(info.msgtype), name,
                                        qos_profile(playback_qos(info)))
            for name, info in bag.topics.items() if info.count}


def player(bag: BagReader, pubs: dict, options: PlayOptions, **kwargs) -> Player:
    topics = tuple(pubs)
    return Player(lambda start, stop: bag.messages(topics, start, stop),
                  lambda topic, data: pubs[topic](data), options, bag.start_ns, bag.end_ns,
                  **kwargs)


def run_in_thread(play: Player, priority: int = 0) -> float:
    """Run ``play`` from a thread of its own (as the node does); return the wall time, s."""
    elapsed = []

    def run() -> None:
        if priority:
            problem = set_realtime_priority(priority)
            if problem:
                print(f'  ({problem})')
        start = time.perf_counter()
        play.run()
        elapsed.append(time.perf_counter() - start)
    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return elapsed[0]


def timing(bag: BagReader, pubs: dict, spin_margin_s: float, priority: int = 0) -> np.ndarray:
    """Publish-time errors (ms) of one pass at rate 1."""
    play = player(bag, pubs, PlayOptions(rate=1.0), spin_margin_s=spin_margin_s,
                  record_lateness=True)
    run_in_thread(play, priority)
    return np.asarray(play.lateness_ns) / 1e6


def throughput(bag: BagReader, pubs: dict, seconds: float, priority: int = 0) -> float:
    """Messages per second while looping the bag at full speed for ``seconds``."""
    play = player(bag, pubs, PlayOptions(rate=FULL_SPEED, loop=True))
    timer = threading.Timer(seconds, play.stop)
    timer.start()
    elapsed = run_in_thread(play, priority)
    return play.published / elapsed


def report(bag: BagReader, pubs: dict) -> bool:
    """Measure and print both figures; return whether both targets are met."""
    print(f'bag: {bag.message_count} messages, {bag.duration_ns / 1e9:.2f} s, '
          f'{len(pubs)} topics ({bag.storage}); load average {os.getloadavg()[0]:.2f} '
          f'on {os.cpu_count()} cores')
    p99 = {}
    for label, margin, priority in (('sleep + spin (default)', SPIN_MARGIN_S, 0),
                                    ('sleep + spin, --realtime-priority 10', SPIN_MARGIN_S, 10),
                                    ('plain sleep, for reference', 0.0, 0)):
        err = timing(bag, pubs, margin, priority)
        p99[label] = np.percentile(err, 99)
        print(f'rate 1, {label}: publish-time error p50 {np.percentile(err, 50):.4f} ms, '
              f'p99 {p99[label]:.4f} ms, max {err.max():.4f} ms ({len(err)} messages)')
    for label, priority in (('default', 0), ('--realtime-priority 10', 10)):
        rates = [throughput(bag, pubs, 2.0, priority) for _ in range(3)]
        print(f'highest rate ({FULL_SPEED:g}, looping the bag), {label}: {max(rates):,.0f} '
              f'messages/s (best of 3 runs of 2 s: {", ".join(f"{r:,.0f}" for r in rates)})')
        if not priority:
            default_rate = max(rates)
    met_timing = p99['sleep + spin (default)'] <= TARGET_P99_MS
    met_rate = default_rate >= TARGET_RATE
    print(f'targets: p99 <= {TARGET_P99_MS} ms {"met" if met_timing else "MISSED"}; '
          f'>= {TARGET_RATE:,} messages/s {"met" if met_rate else "MISSED"}')
    return met_timing and met_rate


def main() -> int:
    env = ros_env()  # loopback DDS, an own domain, for this process and the simulator
    with tempfile.TemporaryDirectory() as tmp:
        subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', 'simulate', '--out',
                        str(Path(tmp) / 'sim')], env=env, check=True, capture_output=True)
        rclpy.init()
        node = rclpy.create_node('bench_replay', enable_rosout=False)
        try:
            with open_bag(Path(tmp) / 'sim' / 'bag') as bag:
                with raw_publishing(publishers(node, bag)) as pubs:
                    report(bag, pubs)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0  # a figure, not a gate: a loaded machine misses the timing target (see docs)


if __name__ == '__main__':
    sys.exit(main())
