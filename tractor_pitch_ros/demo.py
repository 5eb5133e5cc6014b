"""
``make demo``: the suite's main job on the built-in paper tractor.

Part 1 prints the paper's Tables 2-4 side by side with what the core computes from the shipped
configuration. Part 2 runs the whole suite end to end: it simulates the paper's 4x4 -0.5 g
braking run into a bag, starts ``pitch_estimator`` and ``bag_replay`` as separate processes
over loopback DDS (own ROS domain), records the estimator's output here, prints estimated
against true line and pitch over the steady braking phase and writes a PNG of the run.
Part 3 closes the loop: ``tractor_sim``, ``pitch_estimator`` and ``suspension_controller`` as
three processes, the 4x2 -0.5 g run with the front brakes on the body, passive and with the
reference controller (feedforward plus feedback), both in one plot.
"""

from __future__ import annotations

import argparse
import csv
import math
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Mapping, Sequence

import numpy as np

from tractor_pitch_ros import paper, plots
from tractor_pitch_ros.config import load_params, shipped_config_path
from tractor_pitch_ros.core.errors import TractorPitchError
from tractor_pitch_ros.nodes import outputs, processes

SEED = 1
"""Seed of the demo's simulated run (sensor noise and per-run constant errors)."""


def print_paper_tables() -> None:
    """Part 1: the paper's tables against the core's formulas."""
    print(f'Paper tractor: {shipped_config_path()}\n')
    print(paper.comparison_report(load_params()))


# --- steady phase and accuracy bands (issue: online estimator, production sensor set) ------

@dataclass(frozen=True)
class Band:
    """One compared quantity: estimate column, truth column, label, display scale, band."""

    column: str
    truth: str
    label: str
    scale: float
    unit: str
    band: Callable[[float], float] | None


def _alpha_band(true_value: float) -> float:
    return max(0.15, 0.15 * abs(true_value))


BANDS = (
    Band('bf_share', 'bf_share', 'front share B_f/(B_f+B_r)', 1.0, '', lambda _: 0.03),
    Band('bf_over_br', 'bf_over_br', 'B_f/B_r', 1.0, '', None),
    Band('alpha', 'alpha', 'alpha (Eq. 21)', 1.0, '', _alpha_band),
    Band('gamma_deg', 'gamma_deg', 'gamma (Eq. 27)', 1.0, 'deg', None),
    Band('h0_m', 'h0_m', 'h_0 (Eq. 27)', 1000.0, 'mm', None),
    Band('hsf_100_m', 'hsf_100_m', 'h_sf for 100 % (Eq. 28)', 1000.0, 'mm', lambda _: 0.020),
    Band('anti_dive_pct', 'anti_dive_pct', 'anti-dive of the pole', 1.0, '%', None),
    Band('pitch_pred_deg', 'pitch_pred_deg', 'pitch, steady + tyres', 1.0, 'deg',
         lambda _: 0.05),
    Band('pitch_deg', 'pitch_deg', 'body pitch (filter)', 1.0, 'deg', lambda _: 0.05),
)
"""Quantities of the summary; bands are the production-sensor targets of the estimator."""


def steady_phase(truth: Mapping[str, np.ndarray]) -> tuple[float, float]:
    """
    Steady braking phase of a truth table, s.

    From 0.5 s after the total brake torque reaches 90 % of its final value until the speed
    falls below 3 m/s (the estimator's accuracy window).
    """
    t = truth['time_s']
    torque = truth['front_brake_nm'] + truth['rear_brake_nm']
    reached = np.flatnonzero(torque >= 0.9 * torque.max())
    if torque.max() <= 0.0 or reached.size == 0:
        raise TractorPitchError('truth.csv: no braking in this run, no steady braking phase')
    start = t[reached[0]] + 0.5
    slow = np.flatnonzero((t > start) & (truth['speed_m_s'] < 3.0))
    end = t[slow[0]] if slow.size else t[-1]
    return float(start), float(end)


def compare(estimates: Mapping[str, np.ndarray], truth: Mapping[str, np.ndarray]
            ) -> list[dict[str, float | str | bool]]:
    """
    Estimated against true quantities over the steady phase (truth at the estimate times).

    Each row: label, unit, true mean, estimated mean, the 95th percentile and the largest
    of |error|, band (nan: none) and whether the 95th percentile lies within it (the
    estimator's accuracy criterion, as ``test/test_accuracy.py`` and
    ``bench/report_accuracy.py`` apply it: a few samples of the phase may lie outside).
    """
    start, end = steady_phase(truth)
    t = estimates['time_s']
    window = (t >= start) & (t <= end)
    rows = []
    for spec in BANDS:
        est = estimates[spec.column][window]
        true = np.interp(t[window], truth['time_s'], truth[spec.truth])
        error = np.abs(est - true)
        finite = error.size and not np.isnan(error).all()
        worst = float(np.nanmax(error)) if finite else math.nan
        p95 = float(np.nanpercentile(error, 95)) if finite else math.nan
        band = spec.band(float(np.mean(true))) if spec.band and true.size else math.nan
        rows.append({'label': spec.label, 'unit': spec.unit, 'scale': spec.scale,
                     'true': float(np.mean(true)) if true.size else math.nan,
                     'estimated': float(np.nanmean(est)) if est.size else math.nan,
                     'p95_error': p95, 'max_error': worst, 'band': band,
                     'within': bool(math.isnan(band) or p95 <= band)})
    return rows


def format_comparison(rows: Sequence[Mapping], start_s: float, end_s: float) -> str:
    """Format the summary table as text."""
    lines = [f'Steady braking phase {start_s:.2f} s to {end_s:.2f} s (means over the phase; '
             f'|error| against the truth at every estimate: 95th percentile, largest; ok: '
             f'the 95th percentile within the band)',
             f'{"quantity":<28}{"unit":>5}{"true":>10}{"estimated":>11}{"p95 |err|":>11}'
             f'{"max |err|":>11}{"band":>8}  ok']
    for row in rows:
        scale = row['scale']
        band = '' if math.isnan(row['band']) else f'{row["band"] * scale:8.3g}'
        ok = '' if math.isnan(row['band']) else ('yes' if row['within'] else 'NO')
        lines.append(f'{row["label"]:<28}{row["unit"]:>5}{row["true"] * scale:10.4g}'
                     f'{row["estimated"] * scale:11.4g}{row["p95_error"] * scale:11.3g}'
                     f'{row["max_error"] * scale:11.3g}'
                     f'{band:>8}  {ok}')
    return '\n'.join(lines)


def read_csv(path: Path) -> dict[str, np.ndarray]:
    """Columns of a CSV file of numbers (empty cells are NaN)."""
    with open(path, newline='', encoding='utf-8') as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
        names = reader.fieldnames or []
    if not rows:
        raise TractorPitchError(f'{path}: no rows')
    return {name: np.array([float(r[name]) if r[name] not in ('', None) else math.nan
                            for r in rows]) for name in names}


# --- part 2: the end-to-end run ----------------------------------------------------------------

def simulate(out: Path) -> Path:
    """Simulate the paper's 4x4 -0.5 g braking run (the simulator's defaults) into ``out``."""
    cmd = [sys.executable, '-m', 'tractor_pitch_ros.cli', 'simulate', '--out', str(out),
           '--seed', str(SEED)]
    result = subprocess.run(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            timeout=600)
    if result.returncode != 0:
        raise TractorPitchError(f'simulate failed: {result.stdout.strip().splitlines()[-1]}')
    return out / 'bag'


def record_run(bag: Path, out: Path) -> tuple[list, dict[str, dict[str, str]]]:
    """
    Replay ``bag`` through the estimator node; return its estimates and last diagnostics.

    Both nodes run as separate processes; the estimator on the bag's time (``use_sim_time``
    with the replay's ``/clock``), as a node beside a replayed recording should. The inputs
    are replayed reliably: every message counts in a comparison with the truth.
    """
    env = processes.ros_env()
    recorder = processes.Recorder('demo_recorder')
    estimator = processes.start_estimator(
        env, parameters=['use_sim_time:=true', 'input_reliability:=reliable',
                         'qos_depth:=5000'],
        log=out / 'estimator.log')
    try:
        if not recorder.wait_for_estimator():
            raise TractorPitchError(f'pitch_estimator did not come up; see '
                                    f'{out / "estimator.log"}')
        replay = processes.start_replay(
            env, bag, ['--clock', '100', '--wait-for-subscribers', '30', '--delay', '2.0',
                       '--linger', '3'],
            log=out / 'replay.log',
            reliable_overrides=processes.reliable_inputs_overrides(out / 'replay_qos.yaml'))
        if replay.wait(timeout=600) != 0:
            raise TractorPitchError(f'bag_replay failed; see {out / "replay.log"}')
        recorder.wait_idle(1.0)
        time.sleep(1.2)  # one more diagnostics report after the last message
        last = recorder.last_diagnostics()
        diagnostics = {} if last is None else {
            s.name: {kv.key: kv.value for kv in s.values} for s in last.status}
        estimates = [msg for _, msg in recorder.estimates]
    finally:
        processes.stop(estimator)
        recorder.close()
    return estimates, diagnostics


def write_estimates(estimates: list, path: Path) -> dict[str, np.ndarray]:
    """
    Write the recorded output as CSV (``time_s`` plus every output); return the columns.

    The CSV is for people: the message's radians (``*_rad``) become the CSV's degrees
    (``*_deg``), the names those of ``analyze``.
    """
    if not estimates:
        raise TractorPitchError('the estimator published nothing; see estimator.log')
    names, scales = zip(*map(outputs.csv_name, estimates[0].name))
    table = np.array([[m.header.stamp.sec + m.header.stamp.nanosec * 1e-9,
                       *(np.asarray(m.position) * scales)] for m in estimates])
    with open(path, 'w', newline='', encoding='utf-8') as handle:
        writer = csv.writer(handle)
        writer.writerow(['time_s', *names])
        for row in table:
            writer.writerow([f'{v:.9g}' for v in row])
    return {name: table[:, i] for i, name in enumerate(['time_s', *names])}


def end_to_end(out: Path) -> None:
    """Part 2: simulate, replay through the node over DDS, compare, plot."""
    print('\nEnd to end: simulate -> bag_replay -> pitch_estimator (separate processes, '
          'loopback DDS)')
    bag = simulate(out / 'sim')
    print(f'  simulated 4x4 -0.5 g braking run (seed {SEED}): {bag}')
    estimates, diagnostics = record_run(bag, out)
    columns = write_estimates(estimates, out / 'estimates.csv')
    truth = read_csv(out / 'sim' / 'truth.csv')
    received = {name.split('input ')[-1]: values.get('received', '?')
                for name, values in diagnostics.items() if ': input ' in name}
    print(f'  estimates recorded: {len(estimates)} -> {out / "estimates.csv"}')
    print(f'  messages the node received per input: {received}')
    start, end = steady_phase(truth)
    print()
    print(format_comparison(compare(columns, truth), start, end))
    png = plots.plot_run(truth, columns, out / 'demo_run.png',
                         title='make demo: 4x4 -0.5 g braking, pitch_estimator over DDS '
                               '(dashed, +-1 std) against the truth (solid)',
                         pole_height_m=load_params().pole_height_m)
    print(f'\nPlot of the run: {png.resolve()}')


def closed_loop(out: Path) -> None:
    """Part 3: passive against the reference controller, three nodes over DDS, one plot."""
    from tractor_pitch_ros.cli.closed_loop import plot_runs, run_closed_loop

    print('\nClosed loop: tractor_sim -> pitch_estimator -> suspension_controller -> '
          'tractor_sim (separate processes, loopback DDS), 4x2 -0.5 g, brakes on the body')
    runs = []
    for controller in ('passive', 'both'):
        run = run_closed_loop(out / f'closed_loop_{controller}', controller=controller,
                              accel_g=-0.5,
                              overrides={'driveline': '4x2', 'brake_location': 'body'})
        s = run.summary
        print(f'  {controller:8s} steady pitch {s["steady_pitch_deg"]:+.3f} deg, peak '
              f'{s["peak_pitch_deg"]:+.3f} deg, actuator peak {s["peak_force_n"]:.0f} N, '
              f'loop latency p99 {s["loop_latency_p99_ms"]:.1f} ms')
        runs.append(run)
    png = out / 'demo_closed_loop.png'
    plot_runs(runs, png, title='make demo: passive against active front suspension '
              '(4x2 -0.5 g, brakes on the body)')
    print(f'\nPlot of the closed loop: {png.resolve()}')


def main(argv: Sequence[str] | None = None) -> int:
    """Run the demo; ``--out`` is where its files go."""
    parser = argparse.ArgumentParser(prog='make demo', description=__doc__)
    parser.add_argument('--out', type=Path, default=Path('out/demo'))
    args = parser.parse_args(argv)
    try:
        args.out.mkdir(parents=True, exist_ok=True)
        print_paper_tables()
        end_to_end(args.out)
        closed_loop(args.out)
    except TractorPitchError as err:
        print(f'demo: error: {err}', file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print('demo: interrupted', file=sys.stderr)
        return 130
    return 0


if __name__ == '__main__':
    sys.exit(main())
