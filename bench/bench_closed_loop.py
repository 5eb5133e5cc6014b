"""
Closed loop (issue #14 targets): passive against the reference controller over loopback DDS.

Runs ``tractor-pitch closed-loop`` (simulator, estimator and controller as three processes)
for the four controllers (passive, feedback, feedforward, both, at the default gains) in

- the 4x2 run with the front brakes on the body at -0.5 g (horizontal arm, h_sf = 450 mm),
- the 4x4 run with the brakes on the hubs at -0.5 g with the pole at h_sf = 350 mm (where the
  pitch left is the tyres'),
- and the 4x4 traction run at +0.2 g (passive and both),

and prints one table row per run (true body pitch, tyres included: steady mean and peak;
peak actuator force; loop latency p50/p99 from sensor stamp to command applied, in
simulated time, and p99 in wall time; the estimator's p95 front share error) and the
targets: both/passive steady <= 10 %, peak <= 40 %; both/feedback peak <= 70 %; latency
p99 <= 3 ms; share error with the actuator <= 1.2x passive. The machine's load average is
printed with them. Each row also gives the p99 of the wall-time hops from ``latency.csv``:
``recv`` (the IMU sample published to its command received back at the simulator: DDS, the
controller) and ``behind`` (how far the simulator's step ran behind the wall clock).

Usage: ``python bench/bench_closed_loop.py [OUT_DIR] [--realtime-priority PRIO]
[--cases brake] [--in-process]`` (``--cases``: only the runs whose name or manoeuvre
contains the text; ``--in-process``: the same runs in this process, deterministic, without
DDS and with the fixed 1 ms loop latency, :mod:`tractor_pitch_ros.sim.loop`).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from tractor_pitch_ros.cli.closed_loop import plot_runs, run_closed_loop, run_in_process

CONTROLLERS = ('passive', 'feedback', 'feedforward', 'both')
CASES = (
    ('4x2 body -0.5 g', 'brake', -0.5, {'driveline': '4x2', 'brake_location': 'body'},
     CONTROLLERS),
    ('4x4 hub -0.5 g, h_sf 350 mm', 'brake', -0.5,
     {'driveline': '4x4', 'brake_location': 'hub', 'pole_height_m': 0.35}, CONTROLLERS),
    ('4x4 traction +0.2 g', 'traction', 0.2, {'driveline': '4x4', 'brake_location': 'hub'},
     ('passive', 'both')),
)


def _ratio(a: float, b: float) -> str:
    return f'{100.0 * a / b:6.1f} %' if b else '   n/a'


def _p99(values: np.ndarray) -> float:
    return float(np.nanpercentile(values, 99)) if np.isfinite(values).any() else float('nan')


def main() -> int:
    """Run every case and print the table and the targets."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('out', type=Path, nargs='?', default=None)
    parser.add_argument('--realtime-priority', type=int, default=0)
    parser.add_argument('--cases', default='', help='only runs whose name/manoeuvre has this')
    parser.add_argument('--in-process', action='store_true',
                        help='run each loop in this process (no DDS, deterministic)')
    args = parser.parse_args()
    out = args.out or Path(tempfile.mkdtemp(prefix='loop_'))
    print(f'load average before: {os.getloadavg()[0]:.2f} ({os.cpu_count()} cores); '
          + ('in process' if args.in_process else
             f'realtime priority {args.realtime_priority}'))
    print(f'{"run":30s} {"controller":11s} {"steady":>8s} {"peak":>8s} {"force":>7s} '
          f'{"lat p50":>7s} {"lat p99":>7s} {"wall p99":>8s} {"recv p99":>8s} '
          f'{"behind p99":>10s} {"share e95":>9s}')
    for name, manoeuvre, accel, overrides, controllers in CASES:
        if args.cases not in name and args.cases not in manoeuvre:
            continue
        runs = {}
        for controller in controllers:
            folder = out / f'{name.split(",")[0].replace(" ", "_")}_{controller}'
            if args.in_process:
                run = run_in_process(folder, controller=controller, manoeuvre=manoeuvre,
                                     accel_g=accel, overrides=overrides)
            else:
                run = run_closed_loop(folder, controller=controller, manoeuvre=manoeuvre,
                                      accel_g=accel, overrides=overrides,
                                      realtime_priority=args.realtime_priority)
            runs[controller] = run
            s = run.summary
            hops = np.genfromtxt(folder / 'latency.csv', delimiter=',', names=True)
            print(f'{name:30s} {controller:11s} {s["steady_pitch_deg"]:+8.3f} '
                  f'{s["peak_pitch_deg"]:+8.3f} {s["peak_force_n"]:7.0f} '
                  f'{s["loop_latency_p50_ms"]:7.2f} {s["loop_latency_p99_ms"]:7.2f} '
                  f'{s["wall_latency_p99_ms"]:8.2f} {_p99(hops["wall_received_ms"]):8.2f} '
                  f'{_p99(hops["step_behind_ms"]):10.2f} {s["share_p95_error"]:9.4f}',
                  flush=True)
        plot_runs(list(runs.values()), out / f'{name.split(",")[0].replace(" ", "_")}.png',
                  title=f'Closed loop: {name}')
        p, b = runs['passive'].summary, runs['both'].summary
        steady = _ratio(abs(b['steady_pitch_deg']), abs(p['steady_pitch_deg']))
        peak = _ratio(abs(b['peak_pitch_deg']), abs(p['peak_pitch_deg']))
        share = b['share_p95_error'] / p['share_p95_error']
        print(f'  both/passive: steady {steady} (target <= 10 %), peak {peak} (<= 40 %); '
              f'share error both/passive {share:.2f}x (<= 1.2x)')
        if 'feedback' in runs:
            f = runs['feedback'].summary
            print(f'  both/feedback peak '
                  f'{_ratio(abs(b["peak_pitch_deg"]), abs(f["peak_pitch_deg"]))} (<= 70 %)')
    print(f'load average after: {os.getloadavg()[0]:.2f}; plots and runs in {out}')
    return 0


if __name__ == '__main__':
    sys.exit(main())
