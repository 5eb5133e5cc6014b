"""
The estimator's front share error with the actuator acting against passive (issue #14).

The closed loop over DDS (``bench/bench_closed_loop.py``) runs each case once, in real time,
and its share error moves from run to run (the loop's timing changes the actuator's force a
little, and a filter's gate or noise switch flips with it). This bench measures the same
figure without DDS, three ways:

- default: the loop in one process, deterministic and faster than real time. The
  simulator's stepper and live sensors (``sim/stepper.py``, the ``tractor_sim`` node's
  models), the estimator fed each sample as the node decodes it (the actuator's force with
  each IMU sample, after it, as ``tractor_sim`` publishes it) and the reference controller
  (``core/control.py``) answering each IMU sample with the estimator's pitch and
  feedforward; the command acts from the next 1 ms step (the live loop's best latency).
  Per seed (the seed draws the sensors' errors and noise) the p95 share error over the
  steady phase (from 3 s to 0.3 s before the stop, as ``tractor-pitch closed-loop``) for
  each controller, and both/passive. ``--rigid-tyres`` runs the truth with rigid tyres, the
  pitch dynamics the filter's Eq. (25) assumes; ``--force-relative-error REL`` sets the
  relative error of the actuator's force in the filter's process noise of phi' (5 %).
- ``--runs DIR``: the estimator again over the bags that ``bench_closed_loop.py DIR``
  recorded, with the actuator's force of ``truth.csv`` at each IMU stamp, and without it.
- ``--step-response``: the truth's body pitch after a 1 kN actuator step against the
  filter's Eq. (25) (rigid tyres, about the rear axle), with compliant and rigid tyres.

Usage: ``python bench/closed_loop_share.py [--seeds N] [--controllers all] [--rigid-tyres]
[--force-relative-error REL] [--cases 4x4]``, ``python bench/closed_loop_share.py --runs OUT``,
``python bench/closed_loop_share.py --step-response``.
"""

from __future__ import annotations

import tractor_pitch_ros.one_blas_thread  # noqa: F401 - as the CLI runs; before numpy
import argparse
import json
import math
import os
import sys
from pathlib import Path

import numpy as np

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.control import ControllerSettings
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.measurements import ImuSample
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceModel, \
    SuspensionForceSample
from tractor_pitch_ros.core.vehicle import VehicleModel
from tractor_pitch_ros.sim.loop import run_loop
from tractor_pitch_ros.sim.manoeuvres import paper_braking
from tractor_pitch_ros.sim.run import build_model
from tractor_pitch_ros.sim.stepper import Stepper

CASES = {
    '4x2 body -0.5 g': ('brake', -0.5, {'driveline': '4x2', 'brake_location': 'body'}),
    '4x4 hub -0.5 g, h_sf 350 mm': ('brake', -0.5, {'driveline': '4x4', 'brake_location': 'hub',
                                                    'pole_height_m': 0.35}),
    '4x4 traction +0.2 g': ('traction', 0.2, {'driveline': '4x4', 'brake_location': 'hub'}),
}
"""The runs of ``bench_closed_loop.py``: manoeuvre, acceleration in g, vehicle overrides."""
FOLDERS = {'4x2 body -0.5 g': '4x2_body_-0.5_g', '4x4 hub -0.5 g, h_sf 350 mm': '4x4_hub_-0.5_g',
           '4x4 traction +0.2 g': '4x4_traction_+0.2_g'}
STEADY_START_S = 3.0
STEADY_END_MARGIN_S = 0.3


def share_p95_error(truth: dict[str, np.ndarray], t_s: np.ndarray, share: np.ndarray) -> float:
    """p95 |share error| over the steady phase (``tractor-pitch closed-loop``'s figure)."""
    t = truth['time_s']
    steady = (t_s >= STEADY_START_S) & (t_s <= t[-1] - STEADY_END_MARGIN_S)
    err = np.abs(share - np.interp(t_s, t, truth['bf_share']))[steady]
    err = err[np.isfinite(err)]
    return float(np.percentile(err, 95)) if err.size else math.nan


def seeds_table(args: argparse.Namespace) -> None:
    """Run the in-process loop per case, seed and controller; print the share errors."""
    controllers = (('passive', 'feedback', 'feedforward', 'both') if args.controllers == 'all'
                   else ('passive', 'both'))
    print(f'in-process loop, {"rigid" if args.rigid_tyres else "compliant"} tyres, '
          f'filter tyre_dynamics {int(args.tyre_dynamics)}, '
          f'{args.seeds} seeds; share p95 error over the steady phase')
    settings = EstimatorSettings(tyre_dynamics=int(args.tyre_dynamics))
    for name, (manoeuvre, accel, overrides) in CASES.items():
        if args.cases not in name:
            continue
        params = load_params().replace(**overrides)
        ratios = []
        for seed in range(args.seeds):
            e95 = {}
            for controller in controllers:
                run = run_loop(params, ControllerSettings(mode=controller),
                               manoeuvre=manoeuvre, accel_g=accel, seed=seed,
                               rigid_tyres=args.rigid_tyres, estimator=settings)
                e95[controller] = share_p95_error(
                    run.truth, np.array([e.stamp_s for e in run.estimates]),
                    np.array([e.bf_share for e in run.estimates]))
            ratios.append(e95['both'] / e95['passive'])
            cells = '  '.join(f'{c} {v:.4f}' for c, v in e95.items())
            print(f'{name:28s} seed {seed:2d}  {cells}  both/passive {ratios[-1]:.2f}',
                  flush=True)
        r = np.array(ratios)
        print(f'{name:28s} both/passive: median {np.median(r):.2f}, mean {r.mean():.2f}, '
              f'max {r.max():.2f}; seeds within 1.2x: {int((r <= 1.2).sum())} of {r.size}')


def rerun_recorded(out: Path) -> None:
    """Rerun the estimator over the runs of ``bench_closed_loop.py``, with and without F_a."""
    from tractor_pitch_ros.bag.writer import read_truth_csv
    from tractor_pitch_ros.cli.analyze import Origin, bag_samples, filter_origin_ns

    print(f'{"run":28s} {"controller":11s} {"live":>7s} {"with F_a":>9s} {"without":>8s}')
    for name, (_, _, overrides) in CASES.items():
        params = load_params().replace(**overrides)
        for controller in ('passive', 'feedback', 'feedforward', 'both'):
            folder = out / f'{FOLDERS[name]}_{controller}'
            if not (folder / 'bag').exists():
                continue
            truth = read_truth_csv(folder / 'truth.csv')
            epoch_ns = json.loads((folder / 'run.json').read_text())['epoch_ns']
            live = read_truth_csv(folder / 'estimate.csv')
            origin = Origin()
            samples = list(bag_samples(folder / 'bag', origin=origin))
            base = filter_origin_ns(origin.ns) - epoch_ns
            force = truth['actuator_force_n']
            figures = [share_p95_error(truth, live['time_s'], live['bf_share'])]
            for with_force in (True, False):
                estimator = PitchEstimator(params, EstimatorSettings())
                estimator.wheel_torque_ticks = False
                t_s, share = [], []
                for sample in samples:
                    estimate = estimator.process(sample)
                    if isinstance(sample, ImuSample) and with_force:
                        # truth.csv's row k is the force at k ms, published with that IMU.
                        k = min(round((sample.stamp_ns + base) * 1e-6), force.size - 1)
                        estimator.process(SuspensionForceSample(
                            sample.stamp_s, float(force[k]), sample.stamp_ns))
                    if estimate is not None:
                        t_s.append((sample.stamp_ns + base) * 1e-9)
                        share.append(estimate.bf_share)
                figures.append(share_p95_error(truth, np.array(t_s), np.array(share)))
            print(f'{name:28s} {controller:11s} {figures[0]:7.4f} {figures[1]:9.4f} '
                  f'{figures[2]:8.4f}', flush=True)


def step_response() -> None:
    """Body pitch after a 1 kN actuator step: the truth against Eq. (25) and the tyre model."""
    from scipy.signal import lsim

    params = load_params().replace(**CASES['4x4 hub -0.5 g, h_sf 350 mm'][2])
    vm = VehicleModel.from_params(params)
    rigid_eq25 = ([-vm.wheelbase_m], [vm.inertia_kg_m2, vm.pitch_damping_nms_rad,
                                      vm.pitch_stiffness_nm_rad])
    # The filter's pitch block with the tyres' springs (tyre_dynamics), output phi in mrad.
    a, _, b_a = VehicleModel.from_params(params, tyre_dynamics=True).pitch_block()
    tyre_model = (a, b_a[:, None], np.eye(5)[:1], np.zeros((1, 1)))
    for rigid in (False, True):
        runs = []
        for command in (0.0, 1000.0):
            model = build_model(params, 'standard', rigid_tyres=rigid)
            stepper = Stepper(model, paper_braking(params, model.effective_mass_kg, -0.5))
            t, pitch, force = [], [], []
            while stepper.t_s < 1.9:             # rolling, before the brakes act at 2 s
                if command and stepper.index == 500:
                    stepper.command(command)
                t.append(stepper.t_s)
                pitch.append(stepper.state('phi'))
                force.append(stepper.actuator.force_n)
                stepper.step()
            runs.append((np.array(t), np.array(pitch), np.array(force)))
        (t, passive, _), (_, acted, force) = runs
        truth = (acted - passive) * 1e3
        _, model_mrad, _ = lsim(rigid_eq25, force, t)
        model_mrad *= 1e3
        _, tyre_mrad, _ = lsim(tyre_model, force, t)
        after = t >= 0.5
        for name, model in (('Eq. (25)', model_mrad), ('tyre model', tyre_mrad)):
            diff = truth - model
            print(f'{"rigid" if rigid else "compliant"} tyres: 1 kN step at 0.5 s; body pitch '
                  f'after 1.4 s {truth[-1]:+.3f} mrad ({name}: {model[-1]:+.3f}); truth - '
                  f'{name} from {diff[after].min():+.3f} to {diff[after].max():+.3f} mrad '
                  f'(largest at {t[np.argmax(np.abs(diff))]:.3f} s), rms '
                  f'{np.sqrt(np.mean(diff[after] ** 2)):.3f} mrad')


def main() -> int:
    """Run the chosen measurement."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--seeds', type=int, default=8)
    parser.add_argument('--controllers', choices=('both', 'all'), default='both')
    parser.add_argument('--cases', default='', help='only cases whose name has this text')
    parser.add_argument('--rigid-tyres', action='store_true')
    parser.add_argument('--tyre-dynamics', action='store_true',
                        help="the tyres' springs in the filter's pitch dynamics "
                        '(tyre_dynamics 1)')
    parser.add_argument('--force-relative-error', type=float, default=None, metavar='REL',
                        help="the actuator force's relative error in the filter's phi' noise "
                        f'(default {SuspensionForceModel.relative_error}; rigid tyres in the '
                        f'filter add {SuspensionForceModel.rigid_tyre_error})')
    parser.add_argument('--runs', type=Path, default=None, metavar='OUT')
    parser.add_argument('--step-response', action='store_true')
    args = parser.parse_args()
    if args.force_relative_error is not None:
        SuspensionForceModel.relative_error = args.force_relative_error
    print(f'load average {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores)')
    if args.step_response:
        step_response()
    elif args.runs is not None:
        rerun_recorded(args.runs)
    else:
        seeds_table(args)
    return 0


if __name__ == '__main__':
    sys.exit(main())
