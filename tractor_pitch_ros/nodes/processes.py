"""
Run the suite's nodes as separate processes over loopback DDS, and record their output.

One place for what the demo, the integration test and the benchmarks share: the child
environment (DDS never leaves loopback, an own ``ROS_DOMAIN_ID``), starting the estimator and
the replay node as processes, and an in-process recorder of the estimator's output.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any, Callable, Optional, Sequence

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from tractor_pitch_ros.bag.contract import INPUT_TOPICS
from tractor_pitch_ros.config import shipped_config_path
from tractor_pitch_ros.nodes.outputs import OUTPUT_TOPIC


def own_domain_id() -> int:
    """Return a ROS domain id in 10-99 derived from this process's pid."""
    return os.getpid() % 90 + 10


def ros_env(domain_id: Optional[int] = None) -> dict[str, str]:
    """
    Environment for a child that touches DDS: loopback only, its own domain.

    The domain is ``domain_id``, else the ``ROS_DOMAIN_ID`` this process was given (a test
    run's own), else one derived from the pid. Also applied to this process (before rclpy
    is initialised here) so that an in-process recorder sits in the same domain as the
    children.
    """
    if domain_id is None:
        given = os.environ.get('ROS_DOMAIN_ID', '')
        domain_id = int(given) if given.isdigit() else own_domain_id()
    domain = str(domain_id)
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    os.environ['ROS_DOMAIN_ID'] = domain
    env = dict(os.environ)
    env.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
    env['PYTHONUNBUFFERED'] = '1'
    return env


def start_estimator(env: dict[str, str], *, params_file: Optional[Path] = None,
                    parameters: Sequence[str] = (), cpu: Optional[int] = None,
                    log: Optional[Path] = None) -> subprocess.Popen:
    """
    Start ``pitch_estimator`` with the shipped (or given) parameter file.

    ``parameters`` are extra ``name:=value`` pairs; ``cpu`` pins the process to one core.
    """
    cmd = [sys.executable, '-m', 'tractor_pitch_ros.nodes.estimator_node', '--ros-args',
           '--params-file', str(params_file or shipped_config_path())]
    for item in parameters:
        cmd += ['-p', item]
    return _start(cmd, env, cpu, log)


def reliable_inputs_overrides(path: Path, depth: int = 1000) -> Path:
    """
    Write a ``bag_replay`` QoS override file that replays the input topics reliably.

    Best effort (the sensor-data QoS of live sensors) drops messages when a process is
    starved of CPU; a lossless replay needs a reliable publisher and subscriber (the
    estimator's ``input_reliability:=reliable``). Topics are listed with and without the
    leading slash, as bags store either.
    """
    lines = []
    for spec in INPUT_TOPICS.values():
        for name in (spec.name, '/' + spec.name):
            lines.append(f'{name}: {{reliability: reliable, history: keep_last, '
                         f'depth: {depth}}}')
    path.write_text('\n'.join(lines) + '\n', encoding='utf-8')
    return path


def start_replay(env: dict[str, str], bag: Path, options: Sequence[str] = (),
                 log: Optional[Path] = None, reliable_overrides: Optional[Path] = None
                 ) -> subprocess.Popen:
    """Start ``bag_replay BAG options`` (inputs reliable with an override file, see above)."""
    cmd = [sys.executable, '-m', 'tractor_pitch_ros.nodes.replay_node', str(bag),
           '--no-progress', *options]
    if reliable_overrides is not None:
        cmd += ['--qos-profile-overrides-path', str(reliable_overrides)]
    return _start(cmd, env, None, log)


def start_node(module: str, env: dict[str, str], ros_args: Sequence[str] = (),
               log: Optional[Path] = None) -> subprocess.Popen:
    """Start ``python -m tractor_pitch_ros.nodes.MODULE --ros-args ROS_ARGS`` as a child."""
    cmd = [sys.executable, '-m', f'tractor_pitch_ros.nodes.{module}', '--ros-args',
           *ros_args]
    return _start(cmd, env, None, log)


def _start(cmd: list[str], env: dict[str, str], cpu: Optional[int],
           log: Optional[Path]) -> subprocess.Popen:
    out = open(log, 'w', encoding='utf-8') if log is not None else subprocess.DEVNULL
    try:
        proc = subprocess.Popen(cmd, env=env, stdout=out, stderr=subprocess.STDOUT,
                                start_new_session=True)
    finally:
        if log is not None:
            out.close()
    if cpu is not None:
        os.sched_setaffinity(proc.pid, {cpu})
    return proc


def stop(proc: subprocess.Popen, timeout_s: float = 10.0) -> int:
    """Stop a child with SIGINT (its clean shutdown path); kill it if it does not exit."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    return proc.returncode


class Recorder:
    """
    An rclpy node in this process recording ``pitch_estimate`` and ``/diagnostics``.

    Each output message (or what ``keep`` makes of it, to save memory on long runs) is kept
    with its receive time (``time.perf_counter_ns``) so benchmarks can measure latency.
    """

    def __init__(self, name: str = 'pitch_recorder', depth: int = 10000,
                 keep: Optional[Callable[[JointState], Any]] = None) -> None:
        self._keep = keep
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node(name, context=self.context)
        qos = QoSProfile(depth=depth, reliability=ReliabilityPolicy.RELIABLE)
        self.lock = threading.Lock()
        self.estimates: list[tuple[int, Any]] = []
        self.diagnostics: list[DiagnosticArray] = []
        self.node.create_subscription(JointState, OUTPUT_TOPIC, self._on_estimate, qos)
        self.node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, 100)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()

    def _on_estimate(self, msg: JointState) -> None:
        received = time.perf_counter_ns()
        item = msg if self._keep is None else self._keep(msg)
        with self.lock:
            self.estimates.append((received, item))

    def _on_diag(self, msg: DiagnosticArray) -> None:
        with self.lock:
            self.diagnostics.append(msg)

    def count(self) -> int:
        """Return the number of estimates received so far."""
        with self.lock:
            return len(self.estimates)

    def wait_for_estimator(self, timeout_s: float = 30.0) -> bool:
        """Wait until the estimator's output publisher is discovered."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.node.count_publishers(OUTPUT_TOPIC) > 0:
                return True
            time.sleep(0.05)
        return False

    def wait_idle(self, idle_s: float = 1.0, timeout_s: float = 60.0) -> None:
        """Wait until no estimate arrived for ``idle_s`` (or ``timeout_s`` passed)."""
        deadline = time.monotonic() + timeout_s
        last, since = -1, time.monotonic()
        while time.monotonic() < deadline:
            now_count = self.count()
            if now_count != last:
                last, since = now_count, time.monotonic()
            elif time.monotonic() - since >= idle_s:
                return
            time.sleep(0.05)

    def last_diagnostics(self) -> Optional[DiagnosticArray]:
        """Return the newest ``/diagnostics`` array, if any."""
        with self.lock:
            return self.diagnostics[-1] if self.diagnostics else None

    def close(self) -> None:
        """Stop spinning and shut the recorder's context down."""
        self.executor.shutdown(timeout_sec=2.0)
        self.thread.join(timeout=2.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
