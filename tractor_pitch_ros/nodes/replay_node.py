"""
``bag_replay``: a rosbag2 player for machines that get ROS 2 from PyPI.

``ros2 run tractor_pitch_ros bag_replay BAG [options] [--ros-args ...]`` publishes the stored
CDR bytes of every selected topic on the recorded schedule (the playback core is
:mod:`tractor_pitch_ros.bag.player`, bags are opened by :mod:`tractor_pitch_ros.bag.reader`,
QoS comes from :mod:`tractor_pitch_ros.bag.qos`). Every option is also a node parameter of the
same name (``--ros-args -p rate:=2.0``); an option given on the command line wins. Only
``rate`` may change during playback (``ros2 param set /bag_replay rate 0.5``).

Services (``~`` is the node's name, ``/bag_replay`` by default):

- ``~/pause``, ``~/resume``, ``~/toggle_paused``: ``std_srvs/srv/Trigger``;
- ``~/play_next``: ``std_srvs/srv/Trigger``, publishes the next message while paused;
- ``~/is_paused``: ``std_srvs/srv/Trigger``, ``success`` is the paused state;
- set rate: ``rcl_interfaces/srv/SetParameters`` on ``~/set_parameters`` with ``rate``
  (std_srvs has no service carrying a number; the parameter service is the ROS standard one).

See ``docs/replay.md`` for every option and the QoS rules.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
import threading
import time
from contextlib import ExitStack, contextmanager
from typing import Any, Callable, Iterator, Sequence

import rclpy
from builtin_interfaces.msg import Time
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.duration import Duration
from rclpy.exceptions import (
    NameValidationException, ParameterException, ParameterUninitializedException)
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.qos import (
    DurabilityPolicy, HistoryPolicy, LivelinessPolicy, QoSProfile, ReliabilityPolicy)
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger

from tractor_pitch_ros.bag.player import (
    NS, Player, PlayOptions, parse_remap, set_realtime_priority)
from tractor_pitch_ros.bag.qos import load_qos_overrides, playback_qos
from tractor_pitch_ros.bag.reader import BagReader, QosOffer, open_bag
from tractor_pitch_ros.console import EXIT_USAGE, ArgumentParser
from tractor_pitch_ros.core.errors import BagError, ParameterError, TractorPitchError
from tractor_pitch_ros.node_parameters import REPLAY_NODE, REPLAY_OPTIONS as OPTIONS
from tractor_pitch_ros.nodes.ros_params import warn_undeclared_overrides

NODE_NAME = REPLAY_NODE


METAVARS = {'rate': 'RATE', 'start_offset': 'S', 'delay': 'S', 'playback_duration': 'S',
            'wait_for_subscribers': 'S',
            'linger': 'S', 'wait_for_all_acked': 'MS', 'qos_profile_overrides_path': 'FILE',
            'realtime_priority': 'PRIO',
            'regex': 'REGEX', 'exclude_regex': 'REGEX', 'remap': 'FROM:=TO',
            'topics': 'TOPIC', 'exclude_topics': 'TOPIC'}


def build_parser() -> argparse.ArgumentParser:
    """Command-line options; each one's default ``None`` means "not given"."""
    parser = ArgumentParser(prog=NODE_NAME, description=(
        'Play a rosbag2 bag (sqlite3 or mcap) like ros2 bag play. Give BAG first; every '
        'option is also a node parameter (--ros-args -p NAME:=VALUE, names with _).'))
    for opt in OPTIONS:
        if opt.name == 'bag':
            parser.add_argument('bag', nargs='?', default=None, help=opt.help)
        elif opt.kind is bool:
            action = 'store_false' if opt.default else 'store_true'
            parser.add_argument(*opt.flags, dest=opt.name, action=action, default=None,
                                help=opt.help)
        elif opt.kind is list:
            parser.add_argument(*opt.flags, dest=opt.name, nargs='+', default=None,
                                metavar=METAVARS[opt.name], help=opt.help)
        elif opt.name == 'clock':
            parser.add_argument(*opt.flags, dest=opt.name, nargs='?', const=40.0, type=float,
                                default=None, metavar='HZ', help=opt.help)
        else:
            parser.add_argument(*opt.flags, dest=opt.name, type=opt.kind, default=None,
                                metavar=METAVARS[opt.name], help=opt.help)
    return parser


def qos_profile(profile: QosOffer) -> QoSProfile:
    """Return the rclpy profile of a ROS-free one (durations ``None``: not set)."""
    def duration(ns: int | None) -> Duration:
        return Duration(nanoseconds=ns) if ns else Duration()
    return QoSProfile(
        history=HistoryPolicy[profile.history.upper()], depth=profile.depth,
        reliability=ReliabilityPolicy[profile.reliability.upper()],
        durability=DurabilityPolicy[profile.durability.upper()],
        deadline=duration(profile.deadline_ns), lifespan=duration(profile.lifespan_ns),
        liveliness=LivelinessPolicy[profile.liveliness.upper()],
        liveliness_lease_duration=duration(profile.liveliness_lease_duration_ns),
        avoid_ros_namespace_conventions=profile.avoid_ros_namespace_conventions)


def message_class(msgtype: str) -> Any | None:
    """Return the rclpy class of ``pkg/msg/Name`` or ``pkg/srv/Name_Event`` (None: missing)."""
    package, _, name = msgtype.rpartition('/')
    try:
        return getattr(importlib.import_module(package.replace('/', '.')), name)
    except (ImportError, AttributeError, ValueError):
        return None


@contextmanager
def raw_publishing(publishers: dict[str, Publisher]
                   ) -> Iterator[dict[str, Callable[[bytes], None]]]:
    """
    Publish CDR bytes through each publisher's rcl handle, held for the duration.

    ``Publisher.publish(bytes)`` enters the handle's context and type-checks on every call,
    which halves the rate (255,000 against 526,000 messages/s here); holding every handle
    once for the whole playback keeps the same guarantee (the publisher cannot be destroyed
    while playback uses it) at the rate that full-speed replay needs.
    """
    with ExitStack() as stack:
        for pub in publishers.values():
            stack.enter_context(pub.handle)
        yield {name: pub.handle.publish_raw for name, pub in publishers.items()}


def _stamp(ns: int) -> Time:
    return Time(sec=ns // NS, nanosec=ns % NS)


class ReplayNode(Node):
    """Publishes a bag's messages as recorded; controlled by services and the rate param."""

    def __init__(self, cli: argparse.Namespace | None = None, **kwargs: Any) -> None:
        # The recorded /rosout is replayed: the node's own log must not mix into it.
        super().__init__(NODE_NAME, enable_rosout=False, **kwargs)
        self._playing = False
        self.bag: BagReader | None = None
        try:
            self._declare(cli or argparse.Namespace())
            warn_undeclared_overrides(self, REPLAY_NODE)
            self.add_on_set_parameters_callback(self._on_set_parameters)
            options, path, overrides_path = self._read_options()
            self.bag = open_bag(path, strict=self._param('strict'))
            if self.bag.damage:
                self.get_logger().warning(self.bag.damage_report())
            self._setup(self.bag, options, overrides_path)
        except (ParameterException, NameValidationException) as err:
            self._close_bag()
            raise ParameterError(str(err).splitlines()[0]) from err
        except BaseException:
            self._close_bag()
            raise

    def _close_bag(self) -> None:
        if self.bag is not None:
            self.bag.close()

    # --- parameters ------------------------------------------------------------------------

    def _declare(self, cli: argparse.Namespace) -> None:
        given = []
        for opt in OPTIONS:
            descriptor = ParameterDescriptor(description=opt.help)
            if opt.kind is list:
                self.declare_parameter(opt.name, Parameter.Type.STRING_ARRAY, descriptor)
            elif opt.kind is float:
                descriptor.dynamic_typing = True  # accept rate:=2 as well as rate:=2.0
                self.declare_parameter(opt.name, opt.default, descriptor)
            else:
                self.declare_parameter(opt.name, opt.default, descriptor)
            value = getattr(cli, opt.name, None)
            if value is not None:
                given.append(Parameter(opt.name, value=value))
        for result in self.set_parameters(given):
            if not result.successful:
                raise ParameterError(result.reason)

    def _param(self, name: str) -> Any:
        opt = next(o for o in OPTIONS if o.name == name)
        try:
            value = self.get_parameter(name).value
        except ParameterUninitializedException:  # a string array nobody set
            value = None
        if opt.kind is list:
            value = [] if value is None else list(value)
            if not all(isinstance(v, str) for v in value):
                raise ParameterError(f'parameter {name} must be a list of strings')
            return value
        if opt.kind is float and isinstance(value, int) and not isinstance(value, bool):
            return float(value)
        if not isinstance(value, opt.kind) or (opt.kind is not bool and isinstance(value, bool)):
            raise ParameterError(f'parameter {name} must be a {opt.kind.__name__}, '
                                 f'got {value!r}')
        return value

    def _read_options(self) -> tuple[PlayOptions, str, str]:
        path = self._param('bag')
        if not path:
            raise ParameterError('no bag given (positional BAG or parameter bag:=PATH)')
        duration = self._param('playback_duration')
        if duration == 0.0:
            raise ParameterError('playback_duration must be > 0 (or < 0 for the whole bag)')
        options = PlayOptions(
            rate=self._param('rate'), loop=self._param('loop'),
            start_offset_s=self._param('start_offset'), delay_s=self._param('delay'),
            playback_duration_s=duration if duration > 0.0 else None,
            start_paused=self._param('start_paused'),
            topics=tuple(self._param('topics')), topics_regex=self._param('regex'),
            exclude_topics=tuple(self._param('exclude_topics')),
            exclude_regex=self._param('exclude_regex'),
            remap=parse_remap(self._param('remap')), clock_hz=self._param('clock'))
        return options, path, self._param('qos_profile_overrides_path')

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        if not self._playing:
            return SetParametersResult(successful=True)
        for param in params:
            if param.name != 'rate':
                return SetParametersResult(
                    successful=False, reason=f'{param.name} cannot change during playback '
                                             f'(only rate can)')
            try:
                self.player.set_rate(param.value)
            except ParameterError as err:
                return SetParametersResult(successful=False, reason=str(err))
            self.get_logger().info(f'rate set to {float(param.value):g}')
        return SetParametersResult(successful=True)

    # --- set-up --------------------------------------------------------------------------

    def _setup(self, bag: BagReader, options: PlayOptions, overrides_path: str) -> None:
        if options.start_offset_s * NS > bag.duration_ns:
            raise ParameterError(f'start_offset {options.start_offset_s:g} s is beyond the end '
                                 f'of {bag.path} ({bag.duration_ns / NS:.3f} s long)')
        with_messages = [name for name, info in bag.topics.items() if info.count > 0]
        selected = options.select(with_messages)
        classes = {name: message_class(bag.topics[name].msgtype) for name in selected}
        unknown = {name: bag.topics[name].msgtype for name, cls in classes.items()
                   if cls is None}
        if unknown:
            items = ', '.join(f'{t} ({m})' for t, m in sorted(unknown.items()))
            self.get_logger().warning(
                f'skipping {len(unknown)} topic(s) whose message types are not installed: '
                f'{items}')
        playable = {name: out for name, out in selected.items() if classes[name] is not None}
        if not playable:
            what = 'after the topic filters' if len(selected) < len(with_messages) else 'in it'
            raise BagError(f'bag {bag.path}: no playable topic {what} (topics with messages: '
                           f'{", ".join(with_messages) or "none"})')
        overrides = (load_qos_overrides(overrides_path, bag.topics) if overrides_path
                     else {})
        self.publishers_by_topic = {}
        for name, out in playable.items():
            qos = playback_qos(bag.topics[name], overrides.get(name))
            try:
                self.publishers_by_topic[name] = self.create_publisher(
                    classes[name], out, qos_profile(qos))
            except NameValidationException as err:
                raise ParameterError(f'cannot publish {name} as {out!r}: '
                                     f'{str(err).splitlines()[0].rstrip(":")}') from err
        self.topic_names = playable
        self.options = options
        self._raw: dict[str, Callable[[bytes], None]] = {}  # filled while playing
        topics, raw = tuple(playable), self._raw
        self.player = Player(
            lambda start, stop: bag.messages(topics, start, stop),
            lambda topic, data: raw[topic](data),
            options, bag.start_ns, bag.end_ns)
        self._make_services()
        if options.clock_hz > 0.0:
            self._clock_pub = self.create_publisher(Clock, '/clock', QoSProfile(
                depth=1, reliability=ReliabilityPolicy.RELIABLE))
            self.create_timer(1.0 / options.clock_hz, self._publish_clock)
        self._priority = self._param('realtime_priority')
        if self._priority:
            if not 1 <= self._priority <= 99:
                raise ParameterError(f'realtime_priority must be in 1-99 (0: off), got '
                                     f'{self._priority}')
        self._tty = self._param('progress') and sys.stderr.isatty()
        if self._tty:
            self.create_timer(0.25, self._print_progress)
        self.error: BaseException | None = None
        self._finished_at: float | None = None

    def _make_services(self) -> None:
        def service(name: str, action: Callable[[], tuple[bool, str]]) -> None:
            def callback(_request: Trigger.Request, response: Trigger.Response) -> Any:
                response.success, response.message = action()
                return response
            self.create_service(Trigger, f'~/{name}', callback)

        player = self.player

        def pause() -> tuple[bool, str]:
            player.pause()
            return True, 'paused'

        def resume() -> tuple[bool, str]:
            player.resume()
            return True, 'playing'

        def toggle() -> tuple[bool, str]:
            return True, 'paused' if player.toggle_paused() else 'playing'

        def step() -> tuple[bool, str]:
            if player.step():
                return True, 'publishing the next message'
            return False, 'play_next works only while paused and before the end'

        def is_paused() -> tuple[bool, str]:
            paused = player.paused
            return paused, 'paused' if paused else 'playing'

        service('pause', pause)
        service('resume', resume)
        service('toggle_paused', toggle)
        service('play_next', step)
        service('is_paused', is_paused)

    # --- running -------------------------------------------------------------------------

    def _publish_clock(self) -> None:
        self._clock_pub.publish(Clock(clock=_stamp(self.player.bag_ns())))

    def _print_progress(self, end: str = '') -> None:
        p = self.player.progress()
        state = 'paused' if p.paused else ('done' if p.finished else 'playing')
        loops = f'  loop {p.loops + 1}' if self.options.loop else ''
        sys.stderr.write(f'\r\x1b[K[{state}] {p.elapsed_ns / NS:9.3f} / '
                         f'{p.duration_ns / NS:.3f} s  rate {p.rate:g}  '
                         f'{p.published} msgs{loops}{end}')
        sys.stderr.flush()

    def _run_player(self) -> None:
        try:
            if self._priority:
                problem = set_realtime_priority(self._priority)
                if problem:
                    self.get_logger().warning(problem)
            self._wait_for_subscribers(self._param('wait_for_subscribers'))
            with raw_publishing(self.publishers_by_topic) as publish:
                self._raw.update(publish)
                self.player.run()
            self._wait_for_all_acked(self._param('wait_for_all_acked'))
        except BaseException as err:  # reported by main() unless we are shutting down
            self.error = err
        finally:
            self._finished_at = time.monotonic()

    def _wait_for_subscribers(self, timeout_s: float) -> None:
        """
        Wait until every publisher has a matched subscriber, at most ``timeout_s``.

        Discovery between two fresh processes can take longer than a fixed delay on a busy
        machine, and a volatile writer's first messages are lost to a reader that has not
        matched yet: a replay that must reach every message waits for the match instead.
        """
        if timeout_s <= 0.0:
            return
        deadline = time.monotonic() + timeout_s
        waiting = list(self.publishers_by_topic.values())
        while True:
            waiting = [pub for pub in waiting if pub.get_subscription_count() == 0]
            if not waiting or time.monotonic() >= deadline:
                break
            time.sleep(0.01)
        if waiting:
            self.get_logger().warning(
                f'playing without a subscriber on {", ".join(p.topic_name for p in waiting)} '
                f'after waiting {timeout_s:g} s')

    def _wait_for_all_acked(self, timeout_ms: int) -> None:
        """Wait for acknowledgements like ``ros2 bag play --wait-for-all-acked``."""
        if timeout_ms < 0:
            return
        deadline = time.monotonic() + timeout_ms / 1e3
        for pub in self.publishers_by_topic.values():
            if pub.qos_profile.reliability != ReliabilityPolicy.RELIABLE:
                continue
            if timeout_ms == 0:
                pub.wait_for_all_acked()
            else:
                left = max(0.0, deadline - time.monotonic())
                pub.wait_for_all_acked(Duration(nanoseconds=int(left * NS)))

    def start(self) -> threading.Thread:
        """Start playback in a thread of its own (services keep working meanwhile)."""
        self._playing = True
        p = self.options
        self.get_logger().info(
            f'playing {self.bag.path} ({self.bag.storage}): {len(self.topic_names)} topic(s), '
            f'rate {p.rate:g}{", loop" if p.loop else ""}'
            f'{", paused" if p.start_paused else ""}')
        thread = threading.Thread(target=self._run_player, name='bag_replay', daemon=True)
        thread.start()
        return thread

    def done(self) -> bool:
        """Whether playback is over and the linger time has passed."""
        if self._finished_at is None:
            return False
        linger = self._param('linger')
        return linger >= 0.0 and time.monotonic() - self._finished_at >= linger

    def close(self) -> None:
        """Stop playback and close the bag."""
        self.player.stop()
        if self._tty:
            self._print_progress(end='\n')
        self._close_bag()


def main(args: Sequence[str] | None = None) -> int:
    """Entry point of the ``bag_replay`` console script."""
    argv = list(sys.argv if args is None else args)
    # The reader reports types its typestore lacks; replay needs only the installed ones.
    logging.getLogger('tractor_pitch_ros.bag').setLevel(logging.ERROR)
    # Options come before --ros-args; rcl must not see them, it would take a FROM:=TO of
    # --remap for a (deprecated) remapping rule of its own.
    split = argv.index('--ros-args') if '--ros-args' in argv else len(argv)
    try:
        cli = build_parser().parse_args(argv[1:split])
        rclpy.init(args=argv[:1] + argv[split:])
    except ParameterError as err:
        print(f'{NODE_NAME}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    except RuntimeError as err:  # malformed --ros-args: rclpy's RCLInvalidROSArgsError
        print(f'{NODE_NAME}: error: {str(err).split(", at ")[0]}', file=sys.stderr)
        return EXIT_USAGE
    node: ReplayNode | None = None
    thread: threading.Thread | None = None
    status = 0
    try:
        node = ReplayNode(cli)
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        thread = node.start()
        while not node.done():
            executor.spin_once(timeout_sec=0.05)
        if node.error is not None:
            raise node.error
    except TractorPitchError as err:
        print(f'{NODE_NAME}: error: {err}', file=sys.stderr)
        status = EXIT_USAGE
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            if thread is not None:
                thread.join(timeout=5.0)
            node.destroy_node()
        rclpy.try_shutdown()
    return status


if __name__ == '__main__':
    sys.exit(main())
