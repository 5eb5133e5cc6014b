"""
``tractor-pitch analyze``: run the online estimator over a rosbag2 bag, without DDS.

Reads the input topics of the contract from the bag (sqlite3 or mcap, folder or single
file), decodes them with the same code the ``pitch_estimator`` node uses
(:mod:`tractor_pitch_ros.bag.contract`), feeds :class:`~tractor_pitch_ros.core.estimator.
PitchEstimator` in the bag's order and writes one CSV row per estimate (one per IMU sample):
the shared columns ``time_s, bf_share, bf_over_br, alpha, gamma_deg, h0_m, hsf_100_m,
anti_dive_pct, pitch_pred_deg`` with ``<column>_std``, then the filter's body pitch
``pitch_deg`` and the axle forces ``B_f_n, B_r_n``, ``mf_prime_nm`` (named as in
``truth.csv``), beta, the pitch moment and the feedforward force. Undefined values (alpha
before braking) are empty cells.

Topic names are remappable: ``--topic imu:=/tractor/imu`` (role ``:=`` name; the roles are
wheel_torque, brake_torque, wheel_slip, ground_speed and imu); a name without a leading
slash also matches the bag's ``/name``. ``--joints FL,FR,RL,RR`` sets the wheel joint names.
``--plot FILE.png`` draws the estimates with their +-1 std bands, with the truth overlaid
when a ``truth.csv`` lies beside the bag (``tractor-pitch simulate`` puts one there).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Sequence

import numpy as np

from tractor_pitch_ros.bag.contract import DEFAULT_JOINT_NAMES, INPUT_TOPICS, decoder
from tractor_pitch_ros.bag.reader import open_bag
from tractor_pitch_ros.bag.writer import read_truth_csv, write_truth_csv
from tractor_pitch_ros.config import load_params, load_ros_parameters, shipped_config_path
from tractor_pitch_ros.core.errors import BagError, InputError, ParameterError
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.measurements import Sample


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
        'analyze', help='run the estimator over a rosbag2 bag: CSV (and PNG) of the estimates',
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
    parser.add_argument('--topic', type=_remap, action='append', default=[],
                        metavar='ROLE:=NAME', help='remap an input topic (repeatable)')
    parser.add_argument('--joints', type=_joints, default=DEFAULT_JOINT_NAMES,
                        metavar='FL,FR,RL,RR', help='wheel joint names (default: '
                        f'{",".join(DEFAULT_JOINT_NAMES)})')
    parser.add_argument('--strict', action='store_true',
                        help='refuse a damaged recording (cut short, no metadata.yaml): by '
                        'default its complete messages are analysed and the damage is '
                        'reported on stderr')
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


def bag_samples(bag_path: Path, remaps: Sequence[tuple[str, str]] = (),
                joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                bad: Optional[dict[str, int]] = None, progress: bool = False,
                strict: bool = False) -> Iterator[Sample]:
    """
    Decode the samples of a bag's input topics, in the bag's order (contract decoders).

    Messages the contract rejects (wrong names, lengths, stamps) are counted in ``bad`` by
    role and skipped, as the node does.
    """
    bad = {} if bad is None else bad
    with open_bag(bag_path, strict) as bag:
        if bag.damage:
            print(f'analyze: {bag.damage_report()}', file=sys.stderr)
        chosen = select_topics(bag.topics, remaps)
        # Per topic, resolved once: its role, the CDR parser and the contract decoder.
        routes: dict[str, tuple[str, Callable[[bytes], Any], Callable[[Any], Sample]]] = {
            topic: (role, bag.decoder(bag.topics[topic].msgtype), decoder(role, joint_names))
            for topic, role in chosen.items()}
        bar = _Progress(sum(bag.topics[t].count for t in chosen), progress)
        due, done = bar.due, 0
        for done, (topic, _, _, raw) in enumerate(bag.messages(topics=list(chosen)), 1):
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


def analyze_bag(bag_path: Path, estimator: PitchEstimator,
                remaps: Sequence[tuple[str, str]] = (),
                joint_names: Sequence[str] = DEFAULT_JOINT_NAMES,
                progress: bool = False, strict: bool = False
                ) -> tuple[dict[str, np.ndarray], dict[str, int]]:
    """
    Estimates of the whole bag as CSV columns, and the count of undecodable messages by role.

    The columns are those of :meth:`Estimate.as_row`, in its order (the same for every
    estimate); no estimate gives an empty mapping.
    """
    values: list[float] = []
    extend = values.extend
    keys: Sequence[str] = ()
    bad: dict[str, int] = {}
    process = estimator.process
    for sample in bag_samples(bag_path, remaps, joint_names, bad, progress, strict):
        estimate = process(sample)
        if estimate is not None:
            row = estimate.as_row()
            if not keys:
                keys = tuple(row)
            extend(row.values())
    if not keys:
        return {}, bad
    # One conversion of the flat row-major values; the columns are views of the table.
    table = np.array(values, dtype=float).reshape(-1, len(keys))
    return {k: table[:, i] for i, k in enumerate(keys)}, bad


def _truth_beside(bag_path: Path) -> Optional[dict[str, np.ndarray]]:
    folder = bag_path if bag_path.is_dir() else bag_path.parent
    for candidate in (folder.parent / 'truth.csv', folder / 'truth.csv'):
        if candidate.is_file():
            return read_truth_csv(candidate)
    return None


def run(args: argparse.Namespace) -> int:
    """Analyze the bag, write the CSV (and PNG), print a one-paragraph summary."""
    params = load_params(args.config)
    values = load_ros_parameters(args.config if args.config is not None
                                 else shipped_config_path())
    settings = EstimatorSettings.from_mapping(values)
    estimator = PitchEstimator(params, settings)
    start = time.perf_counter()
    columns, bad = analyze_bag(args.bag, estimator, args.topic, args.joints,
                               progress=not args.no_progress, strict=args.strict)
    if not columns:
        raise BagError(f'{args.bag}: no estimate: the bag carries no usable imu (or '
                       f'wheel_torque) sample')
    write_truth_csv(args.out, columns)
    elapsed = time.perf_counter() - start  # reading, decoding, estimating and the CSV
    health = estimator.health()
    times = columns['time_s']
    duration = float(times[-1] - times[0])
    rejected = {role: sum(h.rejected.values()) for role, h in health.inputs.items()
                if h.rejected}
    print(f'analyze: {times.size} estimates over {duration:.2f} s of bag in {elapsed:.2f} s '
          f'({duration / max(elapsed, 1e-9):.0f}x real time) -> {args.out}; sensor set: '
          f'{health.sensor_set}; resets: {health.resets}'
          + (f'; undecodable: {bad}' if bad else '')
          + (f'; rejected: {rejected}' if rejected else '')
          + (f'; unobservable: {", ".join(health.unobservable)}' if health.unobservable
             else ''))
    if args.plot is not None:
        from tractor_pitch_ros.plots import plot_run
        truth = _truth_beside(args.bag)
        try:
            plot_run(truth, columns, args.plot, pole_height_m=params.pole_height_m,
                     title=f'tractor-pitch analyze {args.bag.name}: estimates (dashed, '
                     f'+-1 std)' + (' and truth (solid)' if truth is not None else ''))
        except (OSError, ValueError) as err:
            raise ParameterError(f'cannot write the plot {args.plot}: {err}') from err
        print(f'analyze: plot -> {args.plot}')
    return 0
