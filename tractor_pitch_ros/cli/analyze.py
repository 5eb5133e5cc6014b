"""
``tractor-pitch analyze``: run the online estimator over a rosbag2 bag, without DDS.

Reads the input topics of the contract from the bag (sqlite3 or mcap, folder or single
file), decodes them with the same code the ``pitch_estimator`` node uses
(:mod:`tractor_pitch_ros.bag.contract`), feeds :class:`~tractor_pitch_ros.core.estimator.
PitchEstimator` in the bag's order and writes, as the estimates come (constant memory):

- FILE.csv, one row per estimate (one per IMU sample): ``time_s`` (seconds since the
  recording's first message) and ``stamp_ns`` (absolute stamp, integer ns), the shared
  columns ``bf_share, bf_over_br, alpha, gamma_deg, h0_m, hsf_100_m, anti_dive_pct,
  pitch_pred_deg`` with ``<column>_std``, then the filter's body pitch ``pitch_deg``, the
  axle forces ``B_f_n, B_r_n``, ``mf_prime_nm`` (named as in ``truth.csv``), beta, the pitch
  moment and the feedforward force. Undefined values (alpha before braking) are empty cells;
- FILE.events.csv beside it, one row per braking or traction event
  (:mod:`tractor_pitch_ros.core.events`), and a summary of them on stdout;
- with ``--plot FILE.png`` the estimates with their +-1 std bands (min-max strokes where
  decimated), events shaded, the truth overlaid when a ``truth.csv`` lies beside the bag;
- with ``--bag-out DIR`` an mcap bag of the node's output topics (``/pitch_estimate``,
  ``/pitch_markers``) stamped as the inputs.

Topic names are remappable: ``--topic imu:=/tractor/imu`` (role ``:=`` name; the roles are
wheel_torque, brake_torque, wheel_slip, ground_speed and imu); a name without a leading
slash also matches the bag's ``/name``. ``--joints FL,FR,RL,RR`` sets the wheel joint names.
``--jobs 2`` reads and decodes the bag in a second process beside the filter. Ctrl-C stops
the run with every output whole (exit status 130).
"""

from __future__ import annotations

import argparse
import itertools
import os
import signal
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Iterator, NamedTuple, Optional, Protocol, \
    Sequence

import numpy as np

from tractor_pitch_ros.bag.contract import DEFAULT_JOINT_NAMES, INPUT_TOPICS, decoder, stamp_ns
from tractor_pitch_ros.cli.analyze_outputs import (
    CsvRows, EventsTable, events_path_for, summary_lines)
from tractor_pitch_ros.cli.sample_pipe import ForkedSamples
from tractor_pitch_ros.config import load_params, load_ros_parameters, shipped_config_path
from tractor_pitch_ros.core.errors import BagError, InputError, ParameterError
from tractor_pitch_ros.core.events import EventDetector
from tractor_pitch_ros.core.measurements import Sample
from tractor_pitch_ros.plots import PLOTTED_COLUMNS, Decimated, plot_run, utc_text

if TYPE_CHECKING:  # imported once the reader runs: the estimator's imports take ~1 s of CPU
    from tractor_pitch_ros.core.estimator import Estimate, PitchEstimator


def _remap(text: str) -> tuple[str, str]:
    role, sep, name = text.partition(':=')
    if not sep or not name:
        raise argparse.ArgumentTypeError(f'expected ROLE:=TOPIC, got {text!r}')
    if role not in INPUT_TOPICS:
        raise argparse.ArgumentTypeError(f'unknown role {role!r}: choose one of '
                                         f'{", ".join(INPUT_TOPICS)}')
    return role, name


def _joints(text: str) -> tuple[str, ...]:
    names = tuple(n.strip() for n in text.split(','))
    if len(names) != 4 or not all(names) or len(set(names)) != 4:
        raise argparse.ArgumentTypeError(f'expected 4 distinct comma-separated joint names '
                                         f'(front left, front right, rear left, rear right), '
                                         f'got {text!r}')
    return names


def register(subparsers: Any) -> None:
    """Add the ``analyze`` subcommand."""
    parser = subparsers.add_parser(
        'analyze', help='run the estimator over a rosbag2 bag: CSV, events table (and PNG, '
        'bag) of the estimates',
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('bag', type=Path, help='bag folder (metadata.yaml) or .mcap/.db3 file')
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS parameter YAML: tractor and estimator settings (default: '
                        'the paper tractor, default settings)')
    parser.add_argument('--out', type=Path, required=True, metavar='FILE.csv',
                        help='CSV of the estimates')
    parser.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                        help='PNG of the estimates with +-1 std bands (truth overlaid when '
                        'truth.csv lies beside the bag)')
    parser.add_argument('--bag-out', type=Path, default=None, metavar='DIR',
                        help='also write the estimates as a rosbag2 (mcap) with the '
                        'pitch_estimator node\'s output topics (/pitch_estimate, '
                        '/pitch_markers), to overlay on the inputs in Foxglove or '
                        'PlotJuggler')
    parser.add_argument('--topic', type=_remap, action='append', default=[],
                        metavar='ROLE:=NAME', help='remap an input topic (repeatable)')
    parser.add_argument('--joints', type=_joints, default=DEFAULT_JOINT_NAMES,
                        metavar='FL,FR,RL,RR', help='wheel joint names (default: '
                        f'{",".join(DEFAULT_JOINT_NAMES)})')
    parser.add_argument('--strict', action='store_true',
                        help='refuse a damaged recording (cut short, no metadata.yaml): by '
                        'default its complete messages are analysed and the damage is '
                        'reported on stderr')
    parser.add_argument('--jobs', type=int, choices=(1, 2), default=min(os.cpu_count() or 1, 2),
                        help='processes: 2 reads and decodes the bag beside the filter '
                        '(default where there are 2 cores or more), 1 does all in one')
    parser.add_argument('--no-progress', action='store_true',
                        help='no progress bar (it is shown only on a terminal anyway)')
    parser.set_defaults(handler=run)


def _normalise(name: str) -> str:
    return name if name.startswith('/') else '/' + name


def select_topics(bag_topics: dict[str, Any], remaps: Sequence[tuple[str, str]]
                  ) -> dict[str, str]:
    """
    Map each bag topic to use onto its role; BagError on wrong types or no topic at all.

    A remapped role must be in the bag; default names are optional (a bag may carry any
    sensor set the estimator can use).
    """
    wanted = {role: spec.name for role, spec in INPUT_TOPICS.items()}
    explicit = set()
    for role, name in remaps:
        wanted[role] = name
        explicit.add(role)
    by_norm = {_normalise(name): name for name in bag_topics}
    chosen: dict[str, str] = {}
    for role, name in wanted.items():
        topic = by_norm.get(_normalise(name))
        if topic is None:
            if role in explicit:
                raise BagError(f'--topic {role}:={name}: the bag has no topic {name} '
                               f'(it has {", ".join(sorted(bag_topics)) or "none"})')
            continue
        expected = INPUT_TOPICS[role].msgtype
        actual = bag_topics[topic].msgtype
        if actual != expected:
            raise BagError(f'topic {topic} ({role}) has type {actual}, expected {expected}')
        chosen[topic] = role
    if not chosen:
        listing = ', '.join(f'{n} [{i.msgtype}]' for n, i in sorted(bag_topics.items()))
        raise BagError(f'the bag has none of the input topics '
                       f'({", ".join(s.name for s in INPUT_TOPICS.values())}; remap with '
                       f'--topic ROLE:=NAME); it has: {listing or "no topics"}')
    if 'imu' not in chosen.values() and 'wheel_torque' not in chosen.values():
        raise BagError('the bag has neither an imu nor a wheel_torque topic: the estimator '
                       'ticks on one of them (remap with --topic imu:=NAME)')
    return chosen


class _Progress:
    """
    A one-line progress bar on stderr, only on a terminal and for long bags.

    The loop calls :meth:`update` when ``done`` reaches :attr:`due` (an integer compare per
    message); the bar looks at the clock every ``_EVERY`` messages and redraws at most every
    0.1 s.
    """

    _EVERY = 256

    def __init__(self, total: int, enabled: bool) -> None:
        self.total = max(total, 1)
        self.enabled = enabled and sys.stderr.isatty() and total > 20000
        self.due = self._EVERY if self.enabled else sys.maxsize
        self._start = self._drawn = time.perf_counter()

    def update(self, done: int) -> None:
        self.due = done + self._EVERY
        now = time.perf_counter()
        if now - self._drawn >= 0.1:
            self._draw(done, now)

    def _draw(self, done: int, now: float) -> None:
        self._drawn = now
        frac = min(done / self.total, 1.0)
        bar = '#' * int(30 * frac)
        rate = done / max(now - self._start, 1e-9)
        sys.stderr.write(f'\ranalyze [{bar:<30}] {100 * frac:5.1f} % {rate:8.0f} msg/s')
        sys.stderr.flush()

    def close(self, done: int) -> None:
        """Draw the final state and end the line."""
        if self.enabled:
            self._draw(done, time.perf_counter())
            sys.stderr.write('\n')


class Origin:
    """The time origin of a run: the absolute stamp (ns) of the recording's first message."""

    def __init__(self) -> None:
        self.ns: Optional[int] = None
        self.roles: frozenset[str] = frozenset()
        """The input roles the recording carries (its topics chosen for the filter)."""


def filter_origin_ns(first_ns: int) -> int:
    """
    Return the filter's time origin: the whole second (ns) in which the recording starts.

    The filter runs on float seconds since it: full resolution for a Unix-time recording,
    and the very stamps the node sees for one stamped from 0 (the simulator's), whose
    estimates then equal the node's. (The filter's gates and staleness limits compare
    times, so a shift by a fraction of a second can flip one of them.)
    """
    return first_ns - first_ns % 1_000_000_000


def _first_stamp_ns(parse: Callable[[bytes], Any], raw: bytes, receive_ns: int) -> int:
    """Header stamp of the first message (its receive time if it has none that decodes)."""
    try:
        ns = stamp_ns(parse(raw))
    except Exception:  # noqa: BLE001 - the loop reports an undecodable message properly
        return receive_ns
    return ns if ns > 0 else receive_ns


def bag_samples(bag_path: Path, remaps: Sequence[tuple[str, str]] = (),
                joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                bad: Optional[dict[str, int]] = None, progress: bool = False,
                origin: Optional[Origin] = None, strict: bool = False) -> Iterator[Sample]:
    """
    Decode the samples of a bag's input topics, in the bag's order (contract decoders).

    The header stamp of the bag's first input message goes to ``origin.ns`` (integer ns)
    before the first sample is yielded; sample times are seconds since
    :func:`filter_origin_ns` of it, exact differences of the integer stamps. Messages the
    contract rejects (wrong names, lengths, stamps) are counted in ``bad`` by role and
    skipped, as the node does.
    """
    # Imported here: in a reader process, rosbags loads while the parent imports the filter.
    from tractor_pitch_ros.bag.reader import open_bag
    bad = {} if bad is None else bad
    origin = Origin() if origin is None else origin
    with open_bag(bag_path, strict) as bag:
        if bag.damage:
            print(f'analyze: {bag.damage_report()}', file=sys.stderr, flush=True)
        chosen = select_topics(bag.topics, remaps)
        parsers = {topic: bag.decoder(bag.topics[topic].msgtype) for topic in chosen}
        messages = bag.messages(topics=list(chosen))
        first = next(messages, None)
        if first is None:
            return
        origin.ns = _first_stamp_ns(parsers[first[0]], first[3], first[2])
        origin.roles = frozenset(chosen.values())
        # Per topic, resolved once: its role, the CDR parser and the contract decoder.
        routes: dict[str, tuple[str, Callable[[bytes], Any], Callable[[Any], Sample]]] = {
            topic: (role, parsers[topic],
                    decoder(role, joint_names, filter_origin_ns(origin.ns)))
            for topic, role in chosen.items()}
        bar = _Progress(sum(bag.topics[t].count for t in chosen), progress)
        due, done = bar.due, 0
        for done, (topic, _, _, raw) in enumerate(itertools.chain((first,), messages), 1):
            role, parse, decode = routes[topic]
            try:
                sample = decode(parse(raw))
            except InputError:
                bad[role] = bad.get(role, 0) + 1
                continue
            if done >= due:
                bar.update(done)
                due = bar.due
            yield sample
        bar.close(done)


class Interrupt:
    """
    While active (a context manager), the first Ctrl-C only sets :attr:`requested`.

    The run then stops at the next sample and closes its outputs whole; a second Ctrl-C
    interrupts at once.
    """

    def __init__(self) -> None:
        self.requested = False
        self._previous: Any = None

    def _handle(self, signum: int, frame: Any) -> None:
        if self.requested:
            raise KeyboardInterrupt
        self.requested = True

    def __enter__(self) -> Interrupt:
        if threading.current_thread() is threading.main_thread():
            self._previous = signal.signal(signal.SIGINT, self._handle)
        return self

    def __exit__(self, *exc: Any) -> None:
        if self._previous is not None:
            signal.signal(signal.SIGINT, self._previous)


class Sink(Protocol):
    """Where :func:`analyze_bag` puts each estimate (with its absolute stamp)."""

    def add(self, estimate: Estimate, stamp_ns: int, time_s: float) -> None:
        """Take one estimate: its absolute stamp, and seconds since the first message."""


class Analysis(NamedTuple):
    """What :func:`analyze_bag` returns."""

    estimates: int
    """Estimates handed to the sink."""
    undecodable: dict[str, int]
    """Messages the contract rejected, by role."""
    origin_ns: Optional[int]
    """Absolute stamp of the first message (time_s = 0); None without input message."""
    estimator: Any
    """The estimator after the run (its ``health()``)."""


def analyze_bag(bag_path: Path, make_estimator: Callable[[], PitchEstimator], sink: Sink,
                remaps: Sequence[tuple[str, str]] = (),
                joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                progress: bool = False, interrupt: Optional[Interrupt] = None,
                reader_process: bool = False, strict: bool = False) -> Analysis:
    """
    Run the estimator over the bag, handing each estimate to ``sink`` as it comes.

    ``make_estimator`` is called once the reading has started: with ``reader_process`` the
    bag is read and decoded in a second process (:mod:`.sample_pipe`), which starts first
    and reads ahead while this one imports and builds the filter; the estimates are the
    same. Stops early, without error, once ``interrupt.requested`` is set.
    """
    bad: dict[str, int] = {}
    origin = Origin()

    def produce(bad: dict[str, int], origin: Any) -> Iterator[Sample]:
        return bag_samples(bag_path, remaps, joint_names, bad, progress, origin, strict)
    samples: Any = (ForkedSamples(produce, bad, origin) if reader_process
                    else produce(bad, origin))
    count = 0
    first_ns = base_ns = 0
    try:
        estimator = make_estimator()
        process, add = estimator.process, sink.add
        stop = interrupt if interrupt is not None else Interrupt()
        for sample in samples:
            if stop.requested:
                break
            if not count and 'imu' in origin.roles:
                # The recording has an IMU: only it ticks, whichever topic comes first.
                estimator.wheel_torque_ticks = False
            estimate = process(sample)
            if estimate is not None:
                if not count:
                    first_ns = origin.ns  # type: ignore[assignment]
                    base_ns = filter_origin_ns(first_ns)
                stamp = base_ns + round(estimate.stamp_s * 1e9)
                add(estimate, stamp, (stamp - first_ns) * 1e-9)
                count += 1
    finally:
        samples.close()  # stops the reader (process) of an interrupted run now
    return Analysis(count, bad, origin.ns, estimator)


class Outputs:
    """
    The CSV, the events table, the plot's summary and the bag of one run (a :class:`Sink`).

    The files are created with the first estimate: a bag that gives none leaves nothing.
    """

    def __init__(self, csv_path: Path, mass_kg: float, plot: bool = False,
                 bag_out: Optional[Callable[[], Any]] = None) -> None:
        self.summary = Decimated(PLOTTED_COLUMNS) if plot else None
        self.detector = EventDetector(mass_kg)
        self.events_path = events_path_for(csv_path)
        self.last_time_s = 0.0
        self.bag: Any = None
        self._csv_path, self._bag_out = csv_path, bag_out
        self._csv: Optional[CsvRows] = None
        self._events: Optional[EventsTable] = None

    @property
    def events(self) -> list[Any]:
        """Return the events closed so far."""
        return [] if self._events is None else self._events.events

    def _open(self) -> None:
        self._csv = CsvRows(self._csv_path, None if self.summary is None else self.summary.add)
        self._events = EventsTable(self.events_path)
        if self._bag_out is not None:
            self.bag = self._bag_out()

    def add(self, estimate: Estimate, stamp_ns: int, time_s: float) -> None:
        """Write one estimate's row; record the event it closes."""
        if self._csv is None:
            self._open()
        row = estimate.as_row()
        row['time_s'] = time_s
        row['stamp_ns'] = stamp_ns
        self.last_time_s = time_s
        self._csv.add(row)  # type: ignore[union-attr]
        event = self.detector.feed(row)
        if event is not None:
            self._events.add(event)  # type: ignore[union-attr]
        if self.bag is not None:
            self.bag.add(estimate, stamp_ns)

    def close(self) -> None:
        """Close every output whole: the last rows, the open event, the bag's summary."""
        if self._csv is None or self._events is None:
            return
        try:
            self._csv.close()
            last = self.detector.finish()
            if last is not None:
                self._events.add(last)
        finally:
            self._events.close()
            if self.bag is not None:
                self.bag.close()


def _truth_beside(bag_path: Path) -> Optional[dict[str, np.ndarray]]:
    """Summarise the truth.csv beside (or in) the bag folder for the plot, block by block."""
    folder = bag_path if bag_path.is_dir() else bag_path.parent
    for candidate in (folder.parent / 'truth.csv', folder / 'truth.csv'):
        if candidate.is_file():
            return _summarise_csv(candidate)
    return None


def _summarise_csv(path: Path) -> dict[str, np.ndarray]:
    """Read the plotted columns of a truth CSV (others, such as a text ``phase``, skipped)."""
    summary = Decimated(PLOTTED_COLUMNS)
    try:
        with path.open(encoding='utf-8') as handle:
            keys = handle.readline().strip().split(',')
            if 'time_s' not in keys:
                raise ValueError('no time_s column')
            wanted = [(i, k) for i, k in enumerate(keys) if k in PLOTTED_COLUMNS or k == 'time_s']
            while True:
                lines = list(itertools.islice(handle, 8192))
                if not lines:
                    break
                rows = [line.rstrip('\n').split(',') for line in lines if line.strip()]
                table = np.array([[float(row[i]) if row[i] else np.nan for i, _ in wanted]
                                  for row in rows], dtype=float).reshape(-1, len(wanted))
                columns = {k: table[:, j] for j, (_, k) in enumerate(wanted)}
                summary.add(columns['time_s'], columns)
    except (OSError, ValueError, IndexError) as err:
        raise BagError(f'cannot read the truth {path}: {err}') from err
    return summary.summary()


def run(args: argparse.Namespace) -> int:
    """Analyze the bag, write the CSV, events table (and PNG, bag), print a summary."""
    params = load_params(args.config)
    values = load_ros_parameters(args.config if args.config is not None
                                 else shipped_config_path())

    def make_estimator() -> PitchEstimator:
        from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
        return PitchEstimator(params, EstimatorSettings.from_mapping(values))

    def bag_out() -> Any:
        from tractor_pitch_ros.cli.analyze_outputs import EstimatesBag
        return EstimatesBag(args.bag_out, params, values)
    start = time.perf_counter()
    outputs = Outputs(args.out, params.body().mass_kg, args.plot is not None,
                      bag_out if args.bag_out is not None else None)
    with Interrupt() as interrupt:
        try:
            count, bad, origin_ns, estimator = analyze_bag(
                args.bag, make_estimator, outputs, args.topic, args.joints,
                not args.no_progress, interrupt, reader_process=args.jobs > 1,
                strict=args.strict)
        finally:
            outputs.close()
    elapsed = time.perf_counter() - start  # reading, decoding, estimating and the outputs
    if not count:
        raise BagError(f'{args.bag}: no estimate: the bag carries no usable imu (or '
                       f'wheel_torque) sample')
    health = estimator.health()
    duration = outputs.last_time_s
    # By input and reason: most are by design (a wheel_slip beside the wheel speeds it was
    # computed from is redundant; the wheel speeds need a rolling wheel).
    rejected = {role: dict(h.rejected) for role, h in health.inputs.items() if h.rejected}
    print(f'analyze: {count} estimates over {duration:.2f} s of bag in {elapsed:.2f} s '
          f'({duration / max(elapsed, 1e-9):.0f}x real time) -> {args.out}; sensor set at '
          f'the end: {health.sensor_set}; resets: {health.resets}'
          + (f'; undecodable: {bad}' if bad else '')
          + (f'; rejected: {rejected}' if rejected else '')
          + (f'; unobservable: {", ".join(health.unobservable)}' if health.unobservable
             else ''))
    print(f'analyze: recording starts {utc_text(origin_ns)} (time_s = 0, stamp_ns = '
          f'{origin_ns}); events table -> {outputs.events_path}')
    for line in summary_lines(outputs.events):
        print(f'analyze: {line}')
    if outputs.bag is not None:
        print(f'analyze: {outputs.bag.count} messages (/pitch_estimate, /pitch_markers) -> '
              f'{args.bag_out}')
    if interrupt.requested:
        print(f'tractor-pitch analyze: interrupted after {duration:.2f} s of the recording; '
              f'the CSV and the events table hold every estimate up to there',
              file=sys.stderr)
        return 130
    if args.plot is not None and outputs.summary is not None:
        truth = _truth_beside(args.bag)
        try:
            plot_run(truth, outputs.summary.summary(), args.plot,
                     pole_height_m=params.pole_height_m, start_ns=origin_ns,
                     events=[(e.kind, e.start_time_s, e.end_time_s)
                             for e in outputs.events],
                     title=f'tractor-pitch analyze {args.bag.name}: estimates (dashed, '
                     f'or min-max strokes where decimated; +-1 std)'
                     + (' and truth (solid)' if truth is not None else ''))
        except (OSError, ValueError) as err:
            raise ParameterError(f'cannot write the plot {args.plot}: {err}') from err
        print(f'analyze: plot -> {args.plot}')
    return 0
