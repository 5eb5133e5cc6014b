"""
Accuracy of ``tractor-pitch analyze`` on the blind truth (issue #13 item 1), as a black box.

For each case and seed: generate a bag with ``python -m tractor_pitch_ros.validation.
blind_truth``, run ``python -m tractor_pitch_ros.cli analyze DIR/bag --config
DIR/config.yaml --out est.csv``, and take over the truth's ``steady`` phase the 95th
percentile of |error| of bf_share, alpha, hsf_100_m (mm) and pitch_deg (the filter's body
pitch against the true body pitch), the 2-sigma coverage from the ``<column>_std`` columns
and the NEES (mean of (error / std)^2) of the share and the pitch. Per case it prints the
median and the 90th percentile over seeds of the error, the median coverage and the mean
NEES over seeds.

Estimates are matched to the truth by the IMU message they were made at (analyze writes one
row per IMU sample, in bag order, plus one initial row first when the bag does not start
with an IMU message): the bag's IMU header stamps, read here with rosbags, give each row its
time, because analyze's ``time_s`` is absolute and rounded to the second on these bags.

    python bench/report_blind.py --seeds 6 --cases core
    python bench/report_blind.py --seeds 6 --cases all --workers 2 --keep /tmp/blind_runs
    python bench/report_blind.py --seeds 6 --only '-0.5g iso' --set wheel_speed_window=1
    python bench/report_blind.py --seeds 6 --cases all --workers 2 --declare sensors
    python bench/report_blind.py --seeds 12 --only '-0.5g standard' --declare sensors --per-seed
"""

from __future__ import annotations

import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from rosbags.rosbag2 import Reader

sys.path.insert(0, str(Path(__file__).resolve().parent))
from paired import rate_pairs  # noqa: E402 - the bench folder's own module

ROOT = Path(__file__).resolve().parents[1]
COLUMNS = (('bf_share', 1.0), ('alpha', 1.0), ('hsf_100_m', 1000.0), ('pitch_deg', 1.0))
CORE = {
    '-0.5g standard': ['--accel-g', '-0.5'],
    '-0.3g standard': ['--accel-g', '-0.3'],
    '-0.5g bus': ['--accel-g', '-0.5', '--rates', 'bus'],
    '-0.3g bus': ['--accel-g', '-0.3', '--rates', 'bus'],
}
MORE = {
    '-0.15g standard': ['--accel-g', '-0.15'],
    '-0.6g standard': ['--accel-g', '-0.6'],
    '-0.5g iso': ['--accel-g', '-0.5', '--rates', 'iso'],
    '-0.5g instrumented': ['--accel-g', '-0.5', '--sensors', 'instrumented'],
    '-0.3g instrumented': ['--accel-g', '-0.3', '--sensors', 'instrumented'],
    '-0.5g imu orientation': ['--accel-g', '-0.5', '--imu-orientation'],
    '-0.3g imu orientation': ['--accel-g', '-0.3', '--imu-orientation'],
    '-0.5g imu orientation radar_scale_minus': ['--accel-g', '-0.5', '--imu-orientation',
                                                '--corner', 'radar_scale_minus'],
    '-0.5g slip ratio 0.6': ['--accel-g', '-0.5', '--slip-stiffness-ratio', '0.6'],
    '-0.5g slip ratio 1.6': ['--accel-g', '-0.5', '--slip-stiffness-ratio', '1.6'],
    '-0.5g field soil': ['--accel-g', '-0.5', '--soil', 'field'],
    '-0.3g 4x2': ['--accel-g', '-0.3', '--driveline', '4x2'],
    '-0.5g body brakes': ['--accel-g', '-0.5', '--brakes', 'body'],
    '-0.5g mass +20%': ['--accel-g', '-0.5', '--mass-scale', '1.2'],
    '-0.5g mass -20%': ['--accel-g', '-0.5', '--mass-scale', '0.8'],
    '-0.5g implement 800 kg': ['--accel-g', '-0.5', '--implement-kg', '800'],
    '-0.5g radar_scale_plus': ['--accel-g', '-0.5', '--corner', 'radar_scale_plus'],
    '-0.5g radar_scale_minus': ['--accel-g', '-0.5', '--corner', 'radar_scale_minus'],
    '-0.5g accel_bias_plus': ['--accel-g', '-0.5', '--corner', 'accel_bias_plus'],
    '-0.5g brake_gain_front_plus': ['--accel-g', '-0.5', '--corner', 'brake_gain_front_plus'],
    '-0.5g radius_front_plus': ['--accel-g', '-0.5', '--corner', 'radius_front_plus'],
    '+0.3g traction': ['--accel-g', '0.3'],
}


def documented_settings(args: list[str], what: str) -> dict[str, float]:
    """
    Return what a configuration that knows the blind truth's sensors (and tyres) declares.

    From its documentation (docs/validation.md), not from its code. ``sensors``: the
    encoders' pulses are counted over each sample interval; on field soil the radar's scale
    error is 1.5 % and its noise 0.06 m/s. ``tyres`` adds the nominal front/rear slip
    stiffness ratio, 1.5 unless the case sets it, and the growth of the slip stiffness with
    the load, as F_z^0.8 front and F_z^0.65 rear: a datasheet's values, known to 20 % (the
    README's advice; at 10 % the share's NEES reached 2.2-2.3 in three cells), and its
    constant rolling radii (``rolling_radius_deflection_share`` 0; the default 1/3 is the
    loaded-radius model of the own simulator's tyres).
    """
    out = {'wheel_speed_window': 1.0}
    if '--soil' in args and args[args.index('--soil') + 1] == 'field':
        out.update(radar_scale_prior=0.015, radar_noise_m_s=0.06)
    if what == 'tyres':
        ratio = float(args[args.index('--slip-stiffness-ratio') + 1]) \
            if '--slip-stiffness-ratio' in args else 1.5
        out.update(slip_stiffness_ratio=ratio, slip_stiffness_ratio_sd=0.2,
                   slip_load_exponent_front=0.8, slip_load_exponent_rear=0.65,
                   rolling_radius_deflection_share=0.0)
    return out


def environment() -> dict[str, str]:
    """Child environment: this worktree first, one BLAS thread, DDS kept local."""
    env = dict(os.environ, PYTHONPATH=str(ROOT), OPENBLAS_NUM_THREADS='1',
               MPLBACKEND='Agg', ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    env.setdefault('ROS_DOMAIN_ID', '48')
    return env


def config_with(config: Path, settings: dict[str, float]) -> Path:
    """Write ``config`` with estimator ``settings`` added to its parameters; its path."""
    import yaml
    data = yaml.safe_load(config.read_text(encoding='utf-8'))
    section = next(iter(data.values()))['ros__parameters']
    section.update(settings)
    out = config.with_name('config_declared.yaml')
    out.write_text(yaml.safe_dump(data, sort_keys=False), encoding='utf-8')
    return out


def run_case(args: list[str], seed: int, work: Path,
             settings: dict[str, float] | None = None) -> dict[str, object] | str:
    """Generate, analyze and score one run; a string is the failure message."""
    out = work / f'seed{seed}'
    env = environment()
    gen = subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.validation.blind_truth',
                          '--out', str(out), '--seed', str(seed), *args],
                         env=env, capture_output=True, text=True, check=False)
    if gen.returncode != 0:
        return f'blind_truth failed: {gen.stderr.strip().splitlines()[-1:]}'
    config = config_with(out / 'config.yaml', settings) if settings else out / 'config.yaml'
    est = out / 'est.csv'
    ana = subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', 'analyze',
                          str(out / 'bag'), '--config', str(config), '--out',
                          str(est), '--no-progress'],
                         env=env, capture_output=True, text=True, check=False)
    if ana.returncode != 0:
        lines = (ana.stderr.strip() or ana.stdout.strip()).splitlines()
        return f'analyze exit {ana.returncode}: {lines[-1] if lines else ""}'
    result = score(out, est)
    if isinstance(result, dict):
        said = ana.stdout.strip().splitlines() + ana.stderr.strip().splitlines()
        result['analyze'] = next((ln for ln in said if 'sensor set' in ln), '')
        with open(out / 'errors.json', encoding='utf-8') as stream:
            result['errors'] = json.load(stream)
    return result


def _floats(rows: list[dict[str, str]], key: str) -> np.ndarray:
    def conv(s: str) -> float:
        return float(s) if s not in ('', None) else math.nan
    return np.array([conv(r.get(key, '')) for r in rows])


def imu_stamps(bag: Path) -> np.ndarray:
    """Header stamps of the bag's IMU messages, ns, in bag order."""
    from rosbags.typesys import Stores, get_typestore
    ts = get_typestore(Stores.ROS2_JAZZY)
    stamps = []
    with Reader(bag) as reader:
        conns = [c for c in reader.connections if c.topic == '/imu']
        for conn, _t, raw in reader.messages(connections=conns):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            stamps.append(msg.header.stamp.sec * 10 ** 9 + msg.header.stamp.nanosec)
    return np.array(stamps, dtype=np.int64)


def score(out: Path, est_path: Path) -> dict[str, object] | str:
    """Steady-phase p95 |error| and 2-sigma coverage of one run."""
    with open(out / 'truth.csv', encoding='utf-8') as stream:
        truth = list(csv.DictReader(stream))
    with open(est_path, encoding='utf-8') as stream:
        est = list(csv.DictReader(stream))
    stamps = imu_stamps(out / 'bag')
    extra = len(est) - len(stamps)
    if extra not in (0, 1):
        return f'analyze wrote {len(est)} rows for {len(stamps)} IMU messages'
    # when the bag's first message is not an IMU sample, analyze writes one more row first
    # (the initial state, before any update)
    est = est[extra:]
    t_truth = np.array([int(r['stamp_ns']) for r in truth], dtype=np.int64)
    t0 = t_truth[0]
    tt = (t_truth - t0) * 1e-9
    te = (stamps - t0) * 1e-9
    steady_truth = np.array([r['phase'] == 'steady' for r in truth])
    idx = np.clip(np.searchsorted(tt, te), 0, tt.size - 1)
    steady = steady_truth[idx]
    result: dict[str, object] = {}
    for col, scale in COLUMNS:
        truth_v = np.interp(te, tt, _floats(truth, col))
        est_v = _floats(est, col)
        std = (_floats(est, f'{col}_std') if f'{col}_std' in est[0]
               else np.full(te.size, math.nan))
        ok = steady & np.isfinite(truth_v)
        signed = (est_v[ok] - truth_v[ok]) * scale
        signed = signed[np.isfinite(signed)]
        err = np.abs(signed)
        result[col] = float(np.percentile(err, 95)) if err.size \
            else math.nan
        result[f'{col}_mean'] = float(np.mean(signed)) if signed.size else math.nan
        cov_ok = ok & np.isfinite(std) & (std > 0.0)
        z = (est_v[cov_ok] - truth_v[cov_ok]) / std[cov_ok]
        z = z[np.isfinite(z)]
        result[f'{col}_cov'] = float(np.mean(np.abs(z) <= 2.0)) if z.size else math.nan
        result[f'{col}_nees'] = float(np.mean(z ** 2)) if z.size else math.nan
    return result


def fmt(x: float, digits: int) -> str:
    """Format a figure, '-' for nan."""
    return '-' if not math.isfinite(x) else f'{x:.{digits}f}'


def print_per_seed(cases: dict[str, list[str]], results: list[tuple]) -> None:
    """Per case and seed: the share's p95 and mean signed error, the truth's constant errors."""
    print('\n| case | seed | share p95 | share mean error | radar scale % | radius front / '
          'rear % | accel bias m/s^2 | brake gain front / rear % |')
    print('|---|---|---|---|---|---|---|---|')
    for name in cases:
        for n, seed, r in results:
            if n != name or not isinstance(r, dict):
                continue
            e = r['errors']
            print(f'| {name} | {seed} | {r["bf_share"]:.3f} | {r["bf_share_mean"]:+.3f} | '
                  f'{100 * e["radar_scale"]:+.2f} | {100 * e["radius_front"]:+.2f} / '
                  f'{100 * e["radius_rear"]:+.2f} | {e["accel_bias"]:+.3f} | '
                  f'{100 * e["brake_gain_front"]:+.1f} / {100 * e["brake_gain_rear"]:+.1f} |')


def main() -> int:
    """Run the cases and print one markdown table."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[1])
    p.add_argument('--seeds', type=int, default=6)
    p.add_argument('--cases', choices=('core', 'all'), default='core')
    p.add_argument('--only', nargs='*', default=None, help='case names to run')
    p.add_argument('--workers', type=int, default=1)
    p.add_argument('--keep', type=Path, default=None, help='keep the runs in this folder')
    p.add_argument('--set', nargs='*', action='extend', default=[], metavar='NAME=VALUE',
                   help='estimator settings the configuration declares beside the truth\'s')
    p.add_argument('--per-seed', action='store_true',
                   help='also print each seed\'s share error beside the truth\'s constant '
                   'sensor errors (its errors.json)')
    p.add_argument('--declare', choices=('sensors', 'tyres'), default=None,
                   help='declare what the truth\'s documentation says of its sensors (and '
                   'of its tyres too), per case, before --set')
    args = p.parse_args()
    try:
        settings = {k: float(v) for k, v in (item.split('=', 1) for item in args.set)}
    except ValueError:
        p.error(f'--set takes NAME=VALUE with a number, got {" ".join(args.set)}')
    cases = dict(CORE, **(MORE if args.cases == 'all' or args.only else {}))
    if args.only:
        unknown = sorted(set(args.only) - set(cases))
        if unknown:
            p.error(f'unknown case(s): {", ".join(unknown)}')
        cases = {k: v for k, v in cases.items() if k in args.only}
    base = args.keep or Path(tempfile.mkdtemp(prefix='report_blind_'))
    jobs = []
    for ci, (name, cargs) in enumerate(cases.items()):
        for seed in range(args.seeds):
            work = base / f'case{ci:02d}'
            jobs.append((name, cargs, seed, work))

    def case_settings(cargs: list[str]) -> dict[str, float]:
        if not args.declare:
            return settings
        return dict(documented_settings(cargs, args.declare), **settings)

    with ThreadPoolExecutor(max_workers=max(1, args.workers)) as pool:
        results = list(pool.map(lambda j: (j[0], j[2], run_case(
            j[1], j[2], j[3], case_settings(j[1]))), jobs))
    print(f'{args.seeds} seeds per case; steady-phase p95 |error|, median / 90th percentile '
          'over seeds; cov = 2-sigma coverage (median over seeds)\n')
    if args.declare:
        print(f'declared beside the truth\'s configuration: its documented {args.declare} '
              '(bench/report_blind.py, documented_settings())'
              f'{f", and {settings}" if settings else ""}\n')
    elif settings:
        print(f'declared beside the truth\'s configuration: {settings}\n')
    print('| case | bf_share | alpha | hsf_100 mm | pitch deg | cov share | cov alpha | '
          'cov hsf | cov pitch | NEES share | NEES pitch |')
    print('|---|---|---|---|---|---|---|---|---|---|---|')
    failures = []
    for name in cases:
        runs = [r for n, _s, r in results if n == name and isinstance(r, dict)]
        failures += [f'{name} seed {s}: {r}' for n, s, r in results
                     if n == name and isinstance(r, str)]
        if not runs:
            print(f'| {name} | failed | | | | | | | | | |')
            continue
        cells = []
        for col, _scale in COLUMNS:
            vals = np.array([r[col] for r in runs])
            vals = vals[np.isfinite(vals)]
            digits = 1 if col == 'hsf_100_m' else 3
            cells.append(f'{fmt(np.median(vals), digits)} / {fmt(np.percentile(vals, 90), digits)}'
                         if vals.size else '-')
        for col, _scale in COLUMNS:
            vals = np.array([r[f'{col}_cov'] for r in runs])
            vals = vals[np.isfinite(vals)]
            cells.append(fmt(float(np.median(vals)), 2) if vals.size else '-')
        for col in ('bf_share', 'pitch_deg'):
            vals = np.array([r[f'{col}_nees'] for r in runs])
            vals = vals[np.isfinite(vals)]
            cells.append(fmt(float(np.mean(vals)), 2) if vals.size else '-')
        print(f'| {name} | ' + ' | '.join(cells) + ' |')
    shares: dict[str, list[float]] = {}
    for name, _seed, r in sorted(results, key=lambda j: (j[0], j[1])):
        shares.setdefault(name, []).append(r['bf_share'] if isinstance(r, dict) else math.nan)
    pairs = rate_pairs(shares)
    if pairs:
        print('\n'.join(pairs))
    if args.per_seed:
        print_per_seed(cases, results)
    print('\nanalyze on the first seed of each case:')
    for name in cases:
        said = next((r['analyze'] for n, _s, r in results if n == name and isinstance(r, dict)),
                    '')
        print(f'- {name}: {said.split("; ", 1)[-1] if said else "-"}')
    for line in failures:
        print(f'FAILED {line}')
    if not args.keep:
        import shutil
        shutil.rmtree(base, ignore_errors=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
