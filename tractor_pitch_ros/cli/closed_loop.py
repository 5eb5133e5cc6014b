"""
``tractor-pitch closed-loop``: simulator, estimator and controller nodes over loopback DDS.

Starts ``tractor_sim`` (the truth model with an active front suspension, in real time),
``pitch_estimator`` and ``suspension_controller`` as three processes in a ROS domain of
their own (DDS on loopback only), records the estimator's numeric output in this process,
runs the manoeuvre and writes to ``--out``: ``truth.csv`` (with ``actuator_force_n``),
``latency.csv``, ``bag/`` (the sensor topics as published), ``estimate.csv`` and the nodes'
logs. With ``--json`` one line: ``controller``, ``peak_pitch_deg``, ``steady_pitch_deg``
(true body pitch, tyres included: largest magnitude after the manoeuvre starts, and the mean
over the steady phase), ``peak_force_n`` (actuator), ``loop_latency_p99_ms`` (sensor stamp
to command applied, simulated time), ``share_p95_error`` (95th percentile of the
estimator's |B_f share error| over the steady phase). ``--in-process`` runs the same parts
in this process instead (:mod:`tractor_pitch_ros.sim.loop`): no DDS, deterministic, faster
than real time, the command applied at the step after the sample it answers.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Mapping, Optional, Sequence

import numpy as np

from tractor_pitch_ros.cli.arguments import add_accel_g
from tractor_pitch_ros.config import load_params, shipped_config_path
from tractor_pitch_ros.core.control import CONTROLLER_MODES
from tractor_pitch_ros.core.errors import InputError, ManoeuvreError, ParameterError
from tractor_pitch_ros.core.params import DRIVELINES

BRAKES = ('hub', 'body')
RUN_TIMEOUT_S = 60.0
"""Longest wall time of one run after the nodes are up, s."""
STEADY_START_S = 3.0
"""The steady phase starts here (braking or drive from 2 s, built up by 2.3 s), s."""
STEADY_END_MARGIN_S = 0.3
"""... and ends this long before the run's last row (the stop), s."""


@dataclass(frozen=True)
class ClosedLoopRun:
    """One closed-loop run: its figures and the columns the plots need."""

    summary: dict[str, object]
    truth: dict[str, np.ndarray]
    estimate: dict[str, np.ndarray]


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the ``closed-loop`` subcommand."""
    parser = subparsers.add_parser(
        'closed-loop', help='simulator, estimator and controller nodes over loopback DDS',
        description=__doc__.split('\n\n')[1])
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS parameter file (default: the shipped paper tractor)')
    add_accel_g(parser, None, 'acceleration in g, paper sign (default -0.5 brake, +0.2 '
                'traction)')
    parser.add_argument('--manoeuvre', choices=('brake', 'traction'), default='brake')
    parser.add_argument('--driveline', choices=DRIVELINES, default=None,
                        help="override the config's driveline")
    parser.add_argument('--brakes', choices=BRAKES, default=None,
                        help="override the config's front brake location")
    parser.add_argument('--controller', choices=CONTROLLER_MODES, default='both')
    parser.add_argument('--realtime-priority', type=int, default=0, metavar='PRIO',
                        help='run the three nodes under SCHED_FIFO at this priority, 1-99 '
                        '(needs CAP_SYS_NICE; default 0: normal scheduling)')
    parser.add_argument('--in-process', action='store_true',
                        help='run simulator, estimator and controller in this process: no '
                        'DDS, deterministic, faster than real time (1 ms loop latency)')
    parser.add_argument('--out', type=Path, required=True, help='output folder')
    parser.add_argument('--json', action='store_true', help='print the figures as one line')
    parser.add_argument('--plot', type=Path, default=None, metavar='FILE.png',
                        help='plot pitch and actuator force against time')
    parser.set_defaults(handler=handler)


def handler(args: argparse.Namespace) -> int:
    """Run one closed loop and report it."""
    overrides = {}
    if args.driveline is not None:
        overrides['driveline'] = args.driveline
    if args.brakes is not None:
        overrides['brake_location'] = args.brakes
    if args.in_process:
        run = run_in_process(args.out, controller=args.controller, manoeuvre=args.manoeuvre,
                             accel_g=args.accel_g, config=args.config, overrides=overrides)
    else:
        run = run_closed_loop(args.out, controller=args.controller, manoeuvre=args.manoeuvre,
                              accel_g=args.accel_g, config=args.config, overrides=overrides,
                              realtime_priority=args.realtime_priority)
    if args.plot is not None:
        plot_runs([run], args.plot)
    if args.json:
        # Strict JSON: a figure the run could not give (nan) is null.
        print(json.dumps({k: None if isinstance(v, float) and not math.isfinite(v) else v
                          for k, v in run.summary.items()}))
    else:
        s = run.summary
        print(f'{s["controller"]}: steady {s["steady_pitch_deg"]:.3f} deg, peak '
              f'{s["peak_pitch_deg"]:.3f} deg, force {s["peak_force_n"]:.0f} N, latency p99 '
              f'{s["loop_latency_p99_ms"]:.2f} ms, share p95 error '
              f'{s["share_p95_error"]:.4f} -> {args.out}')
    return 0


def run_closed_loop(out: Path, *, controller: str = 'both', manoeuvre: str = 'brake',
                    accel_g: Optional[float] = None, config: Optional[Path] = None,
                    overrides: Optional[Mapping[str, object]] = None, seed: int = 0,
                    controller_parameters: Sequence[str] = (),
                    realtime_priority: int = 0) -> ClosedLoopRun:
    """
    Run the three nodes over loopback DDS once; return the figures and the columns.

    ``overrides``: vehicle parameters (typed values) over the config, for all three nodes;
    ``controller_parameters``: ``name:=value`` pairs for the controller (gains);
    ``realtime_priority``: each node's parameter of that name (0: normal scheduling).
    """
    from tractor_pitch_ros.nodes import processes   # rclpy: only when a run is made

    params = load_params(config).replace(**dict(overrides or {}))
    _check_run(controller, manoeuvre, accel_g)
    if not 0 <= realtime_priority <= 99:
        raise ParameterError(f'--realtime-priority {realtime_priority}: must be in 0-99')
    out.mkdir(parents=True, exist_ok=True)
    for stale in ('truth.csv', 'latency.csv', 'run.json'):
        (out / stale).unlink(missing_ok=True)
    params_file = str(config or shipped_config_path())
    vehicle = [f'{k}:={v}' for k, v in (overrides or {}).items()]
    scheduling = [f'realtime_priority:={realtime_priority}']
    env = processes.ros_env()
    recorder = processes.Recorder(name='closed_loop_recorder', keep=_keep)
    children = []
    try:
        children.append(processes.start_estimator(
            env, params_file=Path(params_file), parameters=vehicle + scheduling,
            log=out / 'estimator.log'))
        ctl_args = ['-p', f'mode:={controller}']
        for item in [*scheduling, *controller_parameters]:
            ctl_args += ['-p', item]
        children.append(processes.start_node('controller_node', env, ctl_args,
                                             log=out / 'controller.log'))
        if not recorder.wait_for_estimator():
            raise ParameterError('closed-loop: the estimator did not come up (see '
                                 f'{out / "estimator.log"})')
        sim_args = ['--params-file', params_file]
        for item in vehicle + [f'manoeuvre:={manoeuvre}', f'accel_g:={float(accel_g or 0.0)}',
                               f'seed:={seed}', f'out_dir:={out.resolve()}',
                               'wait_for_subscribers:=3', *scheduling]:
            sim_args += ['-p', item]
        sim = processes.start_node('sim_node', env, sim_args, log=out / 'sim.log')
        children.append(sim)
        deadline = time.monotonic() + RUN_TIMEOUT_S
        while sim.poll() is None and time.monotonic() < deadline:
            time.sleep(0.1)
        if sim.poll() is None or sim.returncode != 0:
            raise ParameterError(f'closed-loop: the simulator failed (see {out / "sim.log"})')
        recorder.wait_idle(idle_s=0.5, timeout_s=5.0)
    finally:
        for child in reversed(children):
            processes.stop(child)
        with recorder.lock:
            rows = [item for _, item in recorder.estimates]
        recorder.close()
    return _evaluate(out, params.driveline, params.brake_location, controller, rows)


def run_in_process(out: Path, *, controller: str = 'both', manoeuvre: str = 'brake',
                   accel_g: Optional[float] = None, config: Optional[Path] = None,
                   overrides: Optional[Mapping[str, object]] = None, seed: int = 0,
                   controller_settings: Optional[Mapping[str, object]] = None
                   ) -> ClosedLoopRun:
    """
    Run the loop in this process (:func:`tractor_pitch_ros.sim.loop.run_loop`).

    The same files and figures as :func:`run_closed_loop` (``latency.csv``: the fixed 1 ms;
    no wall-clock columns, no bag); ``controller_settings``: gains over the defaults.
    """
    from tractor_pitch_ros.bag.writer import write_truth_csv
    from tractor_pitch_ros.core.control import ControllerSettings
    from tractor_pitch_ros.sim.loop import run_loop

    params = load_params(config).replace(**dict(overrides or {}))
    _check_run(controller, manoeuvre, accel_g)
    settings = ControllerSettings(**{**dict(controller_settings or {}), 'mode': controller})
    run = run_loop(params, settings, manoeuvre=manoeuvre, accel_g=float(accel_g or 0.0),
                   seed=seed)
    out.mkdir(parents=True, exist_ok=True)
    write_truth_csv(out / 'truth.csv', run.truth)
    stamps = np.array([c[0] for c in run.commands], dtype=float) * 1e-9
    nan = np.full(stamps.size, math.nan)
    write_truth_csv(out / 'latency.csv', {
        'stamp_s': stamps, 'loop_latency_ms': np.full(stamps.size, run.latency_ms),
        'command_n': np.array([c[1] for c in run.commands]), 'wall_latency_ms': nan,
        'wall_received_ms': nan, 'step_behind_ms': nan})
    (out / 'run.json').write_text(json.dumps({
        'manoeuvre': run.name, 'epoch_ns': 0, 'step_s': 0.001, 'in_process': True,
        'driveline': params.driveline, 'brake_location': params.brake_location,
    }) + '\n', encoding='utf-8')
    rows = [(round(e.stamp_s * 1e9), e.bf_share, e.pitch_deg, e.feedforward_front_force_n)
            for e in run.estimates]
    return _evaluate(out, params.driveline, params.brake_location, controller, rows)


def _check_run(controller: str, manoeuvre: str, accel_g: Optional[float]) -> None:
    """Refuse an unknown controller mode or an acceleration of the wrong sign."""
    if controller not in CONTROLLER_MODES:
        raise ParameterError(f'controller {controller!r}: choose {", ".join(CONTROLLER_MODES)}')
    if accel_g is not None and (accel_g >= 0.0 if manoeuvre == 'brake' else accel_g <= 0.0):
        raise ManoeuvreError(f'--accel-g = {accel_g}: a {manoeuvre} run needs a '
                             f'{"negative" if manoeuvre == "brake" else "positive"} '
                             f'acceleration')


_KEPT = ('bf_share', 'pitch_deg', 'feedforward_front_force_n')


def _keep(msg: object) -> tuple[float, ...]:
    """Stamp and the kept quantities of one numeric output message."""
    names = list(msg.name)   # type: ignore[attr-defined]
    values = list(msg.position)   # type: ignore[attr-defined]
    stamp = msg.header.stamp   # type: ignore[attr-defined]
    return (stamp.sec * 1_000_000_000 + stamp.nanosec,
            *(values[names.index(k)] if k in names else math.nan for k in _KEPT))


def _evaluate(out: Path, driveline: str, brakes: str, controller: str,
              rows: list[tuple[float, ...]]) -> ClosedLoopRun:
    from tractor_pitch_ros.bag.writer import read_truth_csv, write_truth_csv

    truth = read_truth_csv(out / 'truth.csv')
    info = json.loads((out / 'run.json').read_text(encoding='utf-8'))
    latency = read_truth_csv(out / 'latency.csv')
    est_array = np.array(rows, dtype=float).reshape(-1, 1 + len(_KEPT))
    estimate = {'time_s': (est_array[:, 0] - info['epoch_ns']) * 1e-9}
    estimate.update({k: est_array[:, i + 1] for i, k in enumerate(_KEPT)})
    write_truth_csv(out / 'estimate.csv', estimate)
    t = truth['time_s']
    if t.size == 0:
        raise InputError(f'{out / "truth.csv"}: the run recorded no row')
    pitch = truth['pitch_deg']
    steady = (t >= STEADY_START_S) & (t <= t[-1] - STEADY_END_MARGIN_S)
    started = t >= 2.0
    share_error = math.nan
    if estimate['time_s'].size and steady.any():
        truth_share = np.interp(estimate['time_s'], t, truth['bf_share'])
        est_steady = ((estimate['time_s'] >= STEADY_START_S)
                      & (estimate['time_s'] <= t[-1] - STEADY_END_MARGIN_S))
        err = np.abs(estimate['bf_share'] - truth_share)[est_steady]
        err = err[np.isfinite(err)]
        if err.size:
            share_error = float(np.percentile(err, 95))
    lat = latency['loop_latency_ms']
    summary: dict[str, object] = {
        'controller': controller, 'manoeuvre': info['manoeuvre'], 'driveline': driveline,
        'brakes': brakes,
        'peak_pitch_deg': float(pitch[started][np.argmax(np.abs(pitch[started]))]),
        'steady_pitch_deg': float(np.mean(pitch[steady])) if steady.any() else math.nan,
        'peak_force_n': float(np.max(np.abs(truth['actuator_force_n']))),
        'loop_latency_p99_ms': float(np.percentile(lat, 99)) if lat.size else math.nan,
        'loop_latency_p50_ms': float(np.percentile(lat, 50)) if lat.size else math.nan,
        'wall_latency_p99_ms': (float(np.nanpercentile(latency['wall_latency_ms'], 99))
                                if np.isfinite(latency['wall_latency_ms']).any() else math.nan),
        'share_p95_error': share_error,
    }
    return ClosedLoopRun(summary, truth, estimate)


def plot_runs(runs: Sequence[ClosedLoopRun], path: Path, title: str = '') -> None:
    """Body pitch and actuator force of the runs against time, one curve per controller."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
    for run in runs:
        label = str(run.summary['controller'])
        ax1.plot(run.truth['time_s'], run.truth['pitch_deg'], label=f'{label} (truth)')
        ax2.plot(run.truth['time_s'], run.truth['actuator_force_n'] * 1e-3, label=label)
    ax1.set_ylabel('body pitch, + nose down [deg]')
    ax1.axhline(0.0, color='0.6', lw=0.8)
    ax1.legend(loc='best', fontsize=8)
    ax2.set_ylabel('actuator force F_a [kN]')
    ax2.set_xlabel('time [s]')
    ax2.legend(loc='best', fontsize=8)
    first = runs[0].summary
    ax1.set_title(title or f'Closed loop: {first["manoeuvre"]}, {first["driveline"]}, '
                  f'brakes {first["brakes"]}')
    for ax in (ax1, ax2):
        ax.grid(True, alpha=0.3)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
