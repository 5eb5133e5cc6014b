"""
Time of the dense objective map of ``tractor-pitch design``: 200 x 200 poles, 50 points.

50 random operating points of the paper tractor (seeded: braking and traction, with and
without an implement, 4x4 splits), their pitch terms from the core's line and pitch functions
(:func:`~tractor_pitch_ros.core.design.pitch_terms`), then the weighted RMS pitch at every
pole of a 200 x 200 grid (:func:`~tractor_pitch_ros.core.design.objective_map`, which also
evaluates every point's pitch there: 2 million pitch values) and the exact optimum over the
default region. The best of 7 repeats and the median are printed, with the floor of the same
run: one numpy pass over an array of the map's 2 million entries (``a * b + c``).
Target (issue 17): the map in under a second.
"""

from __future__ import annotations

import math
import os
import statistics
import time

import numpy as np

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core import design
from tractor_pitch_ros.core.antidive import forces_from_ratio, total_force_from_decel

POINTS = 50
GRID = 200
REPEATS = 7


def duty_cycle(rng: np.random.Generator) -> list[design.OperatingPoint]:
    """Build 50 seeded operating points of the paper tractor."""
    base = load_params()
    points = []
    for k in range(POINTS):
        accel = float(rng.uniform(-0.6, 0.4))
        params = base.replace(implement_mass_kg=float(rng.choice([0.0, 900.0])))
        alpha = math.inf if accel > 0.0 else float(rng.uniform(0.0, 2.0))
        forces = forces_from_ratio(params, total_force_from_decel(params, accel),
                                   float(rng.uniform(0.3, 2.5)), alpha)
        points.append(design.OperatingPoint(f'p{k}', float(rng.uniform(0.1, 5.0)), accel,
                                            params, forces))
    return points


def timed(func, *args) -> tuple[float, object]:
    """Wall time of one call and its result."""
    started = time.perf_counter()
    result = func(*args)
    return time.perf_counter() - started, result


def main() -> None:
    """Print the timings."""
    params = load_params()
    rng = np.random.default_rng(17)
    points = duty_cycle(rng)
    region = design.default_region(params)
    ll, hh = design.grid(region, n=GRID)
    terms_s, maps_s, opt_s, floor_s = [], [], [], []
    for _ in range(REPEATS):
        t, terms = timed(design.pitch_terms, points)
        terms_s.append(t)
        t, j = timed(design.objective_map, terms, ll, hh)
        maps_s.append(t)
        t, _ = timed(design.optimal_pole, terms, region,
                     (params.pole_distance_m, params.pole_height_m))
        opt_s.append(t)
        a = rng.standard_normal((POINTS, GRID, GRID))
        t, _ = timed(lambda x: x * 1.5 + 0.5, a)
        floor_s.append(t)
    assert np.asarray(j).shape == (GRID, GRID)
    load = os.getloadavg()[0]
    print(f'objective map {GRID} x {GRID} poles x {POINTS} points: best '
          f'{1e3 * min(maps_s):.1f} ms, median {1e3 * statistics.median(maps_s):.1f} ms '
          f'(target < 1000 ms); floor (one pass over {POINTS * GRID * GRID} values) '
          f'{1e3 * min(floor_s):.1f} ms, ratio {min(maps_s) / min(floor_s):.1f}')
    print(f'pitch terms of {POINTS} points: {1e3 * min(terms_s):.1f} ms; exact optimum over '
          f'the region: {1e3 * min(opt_s):.2f} ms; load average {load:.2f}')


if __name__ == '__main__':
    main()
