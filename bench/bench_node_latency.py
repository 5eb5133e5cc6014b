"""
Benchmark: pitch_estimator with every input topic at 500 Hz, node pinned to one core.

A test publisher (this process) sends all five input topics at 500 Hz, every tick's four
other inputs first and then the IMU sample that closes the tick; a test subscriber (this
process) receives the node's ``pitch_estimate``. Latency is from just before the IMU
message is published to the arrival of the output with the same stamp. The node runs in its
own process pinned to one core (``os.sched_setaffinity``), this process on the others.

The input content is a simulated 4x4 -0.5 g braking run (realistic values, so the filter does
its full work): at each IMU stamp the latest message of every other topic is restamped to
the tick. Afterwards the node's ``/diagnostics`` must show every input message received and
there must be one output per IMU tick ("no input dropped").

Targets (issue: estimator node): median <= 1 ms, 99th percentile <= 2 ms. For scale, one rclpy
pub/sub hop between processes measures about 0.20 ms median, 0.48 ms p99 here.
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
from geometry_msgs.msg import TwistStamped
from rclpy.serialization import deserialize_message
from sensor_msgs.msg import Imu, JointState

from tractor_pitch_ros.bag import contract
from tractor_pitch_ros.bag.contract import INPUT_TOPICS
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.demo import simulate
from tractor_pitch_ros.nodes import processes
from tractor_pitch_ros.nodes.estimator_node import EXECUTORS

TYPES = {'wheel_torque': JointState, 'brake_torque': JointState, 'wheel_slip': JointState,
         'ground_speed': TwistStamped, 'imu': Imu}
NS = 1_000_000_000


def load_messages(bag: Path) -> dict[str, list[tuple[int, object]]]:
    """Every input message of the bag, deserialised with rclpy, by role, in stamp order."""
    by_topic = {name: role for role, spec in INPUT_TOPICS.items()
                for name in (spec.name, '/' + spec.name)}
    out: dict[str, list[tuple[int, object]]] = {role: [] for role in INPUT_TOPICS}
    with open_bag(bag) as reader:
        for topic, _, stamp_ns, raw in reader.messages(list(by_topic)):
            role = by_topic[topic]
            out[role].append((stamp_ns, deserialize_message(raw, TYPES[role])))
    return out


def schedule(messages: dict[str, list[tuple[int, object]]], seconds: float, rate_hz: float
             ) -> list[tuple[int, list[tuple[str, object]]]]:
    """
    Ticks at ``rate_hz``: (stamp_ns, [(role, msg), ...]) with the IMU last in each tick.

    The bag is repeated back to back (shifted in time, so time never goes backwards) until
    ``seconds`` of input are scheduled.
    """
    step = max(1, round(500.0 / rate_hz))
    imu = messages['imu'][::step]
    span_ns = imu[-1][0] - imu[0][0] + int(NS / rate_hz)
    ticks = []
    latest: dict[str, object] = {}
    cursor = {role: 0 for role in messages}
    repeat = 0
    while len(ticks) < seconds * rate_hz:
        for stamp_ns, imu_msg in imu:
            for role, items in messages.items():
                while role != 'imu' and cursor[role] < len(items) \
                        and items[cursor[role]][0] <= stamp_ns:
                    latest[role] = items[cursor[role]][1]
                    cursor[role] += 1
            t_ns = stamp_ns + repeat * span_ns
            tick = []
            for role in INPUT_TOPICS:
                source = imu_msg if role == 'imu' else latest.get(role)
                if source is None:
                    continue
                msg = copy.deepcopy(source)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(t_ns, NS)
                tick.append((role, msg))
            ticks.append((t_ns, tick))
            if len(ticks) >= seconds * rate_hz:
                break
        repeat += 1
        cursor = {role: 0 for role in messages}
    return ticks


def filter_cost_us(ticks: list) -> np.ndarray:
    """
    Decode plus ``PitchEstimator.process`` per tick without DDS, us (this process, 1 core).

    What the node cannot go below: the rest of its latency is rclpy and DDS.
    """
    decoders = {role: contract.decoder(role) for role in INPUT_TOPICS}
    estimator = PitchEstimator(load_params())
    cost = []
    for _, tick in ticks:
        start = time.perf_counter_ns()
        for role, msg in tick:
            estimator.process(decoders[role](msg))
        cost.append((time.perf_counter_ns() - start) * 1e-3)
    return np.array(cost)


def cpu_seconds(pid: int) -> float:
    """User plus system CPU time of a process so far (``/proc/<pid>/stat``), s."""
    fields = Path(f'/proc/{pid}/stat').read_text().rsplit(')', 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf('SC_CLK_TCK')


def run(seconds: float, rate_hz: float, cpu_node: int, out: Path, executor: str,
        priority: int) -> int:
    bag = simulate(out / 'sim')
    ticks = schedule(load_messages(bag), seconds, rate_hz)
    cost = filter_cost_us(ticks)
    env = processes.ros_env()
    cpus = sorted(os.sched_getaffinity(0))
    others = set(cpus) - {cpu_node} or set(cpus)
    recorder = processes.Recorder('bench_latency_subscriber', depth=100000)
    node = processes.start_estimator(env, cpu=cpu_node, log=out / 'estimator.log',
                                     parameters=['diagnostics_period_s:=0.5',
                                                 f'executor:={executor}',
                                                 f'realtime_priority:={priority}'])
    os.sched_setaffinity(0, others)
    peer = rclpy.create_node('bench_latency_publisher', context=recorder.context)
    pubs = {role: peer.create_publisher(TYPES[role], spec.name, 1000)
            for role, spec in INPUT_TOPICS.items()}
    sent = {role: 0 for role in INPUT_TOPICS}
    published_ns: dict[int, int] = {}
    try:
        if not recorder.wait_for_estimator():
            print('pitch_estimator did not start; see', out / 'estimator.log')
            return 1
        deadline = time.monotonic() + 30.0
        while any(p.get_subscription_count() == 0 for p in pubs.values()):
            if time.monotonic() > deadline:
                print('the node did not subscribe to every input')
                return 1
            time.sleep(0.05)
        time.sleep(1.0)
        period_ns = int(NS / rate_hz)
        cpu_start = cpu_seconds(node.pid)
        start = time.perf_counter_ns() + 100_000_000
        for i, (stamp_ns, tick) in enumerate(ticks):
            due = start + i * period_ns
            remaining = due - time.perf_counter_ns()
            if remaining > 0:
                # Sleep, never spin: the subscriber thread of this process needs the GIL.
                time.sleep(remaining / NS)
            for role, msg in tick:
                if role == 'imu':
                    published_ns[stamp_ns] = time.perf_counter_ns()
                pubs[role].publish(msg)
                sent[role] += 1
        recorder.wait_idle(1.0)
        cpu_used = cpu_seconds(node.pid) - cpu_start
        time.sleep(1.2)
        last = recorder.last_diagnostics()
    finally:
        processes.stop(node)
        peer.destroy_node()
        recorder.close()

    latencies = []
    for received_ns, msg in recorder.estimates:
        stamp_ns = msg.header.stamp.sec * NS + msg.header.stamp.nanosec
        if stamp_ns in published_ns:
            latencies.append((received_ns - published_ns[stamp_ns]) * 1e-6)
    received = {}
    if last is not None:
        for status in last.status:
            if ': input ' in status.name:
                values = {kv.key: kv.value for kv in status.values}
                received[status.name.split(': input ')[1]] = int(values['received'])
    lat = np.array(latencies)
    dropped = {role: sent[role] - received.get(role, 0) for role in sent}
    print(f'pitch_estimator latency, {len(ticks)} ticks at {rate_hz:.0f} Hz '
          f'({sum(sent.values())} input messages, {len(ticks) / seconds * 5:.0f} msg/s), '
          f'node pinned to CPU {cpu_node}, executor {executor}, '
          f'{f"SCHED_FIFO {priority}" if priority else "normal scheduling"}')
    print(f'  inputs sent     {sent}')
    print(f'  inputs received {received}  (dropped: {dropped})')
    print(f'  outputs received {len(recorder.estimates)} of {sent["imu"]} IMU ticks')
    print(f'  decode + estimator per tick without DDS: median {np.median(cost):.0f} us, '
          f'p99 {np.percentile(cost, 99):.0f} us (the tick budget at {rate_hz:.0f} Hz is '
          f'{1e6 / rate_hz:.0f} us)')
    print(f'  node CPU time while serving: {cpu_used * 1e6 / len(ticks):.0f} us per tick '
          f'({cpu_used / seconds * 100:.0f} % of its core)')
    if lat.size:
        print(f'  input -> output latency: median {np.median(lat):.3f} ms, '
              f'p99 {np.percentile(lat, 99):.3f} ms, max {lat.max():.3f} ms '
              f'(targets: median <= 1 ms, p99 <= 2 ms)')
    met = (lat.size == sent['imu'] and not any(dropped.values()) and lat.size > 0
           and np.median(lat) <= 1.0 and np.percentile(lat, 99) <= 2.0)
    print(f'  targets met: {"yes" if met else "no"}')
    return 0  # a benchmark reports; it does not fail the run


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--seconds', type=float, default=10.0, help='input duration, s')
    parser.add_argument('--rate', type=float, default=500.0,
                        help='rate of every input topic, Hz (500: the target load)')
    parser.add_argument('--cpu', type=int, default=None,
                        help='core for the node (default: the last one available)')
    parser.add_argument('--executor', choices=EXECUTORS, default='events',
                        help="the node's executor parameter (default: events, the node's "
                             "default)")
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='PRIO',
                        help="the node's realtime_priority parameter (SCHED_FIFO 1-99; "
                             "default 0: normal scheduling)")
    parser.add_argument('--out', type=Path, default=None, help='keep files here')
    args = parser.parse_args(argv)
    cpu = args.cpu if args.cpu is not None else max(os.sched_getaffinity(0))
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        return run(args.seconds, args.rate, cpu, args.out, args.executor,
                   args.realtime_priority)
    with tempfile.TemporaryDirectory() as tmp:
        return run(args.seconds, args.rate, cpu, Path(tmp), args.executor,
                   args.realtime_priority)


if __name__ == '__main__':
    sys.exit(main())
