"""
``tractor-pitch design``: the front suspension pole (l_sf, h_sf) that best serves a duty cycle.

The duty cycle is a YAML list of weighted operating points (``--duty-cycle``) or a measured
events table (``--events``, CSV or Parquet, one row per steady event). Where a point does not
give its force split B_f/B_r or alpha, a 4x2 takes them from its brakes (Section 3.1) and a
4x4 from the simulator's steady phase of that manoeuvre (noise-free truth model, cached).
The pole is searched in ``--region`` (a box or polygon; default l_sf in [0.1 m, l],
h_sf in [0, 2 h]) for the least weighted RMS body pitch; see docs/design.md.

Writes ``DIR/design.json`` (what ``--json`` prints), ``DIR/design_points.csv`` (per point),
``DIR/design_pole_plane.png`` (the paper's Fig. 4 plane: every point's 100 % line, the
objective's contours, the region, the configured and optimal poles) and
``DIR/design_pitch.png`` (each point's pitch at both poles).
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

import numpy as np
import yaml

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core import design
from tractor_pitch_ros.core.antidive import (
    anti_dive_line, forces_4x2, forces_from_ratio, total_force_from_decel)
from tractor_pitch_ros.core.errors import (
    BagError, OperatingPointError, ParameterError, TractorPitchError)
from tractor_pitch_ros.core.params import BRAKE_LOCATIONS, DRIVELINES, TractorParams

_POINT_KEYS = ('name', 'accel_g', 'weight', 'driveline', 'brakes', 'implement', 'bf_over_br',
               'alpha', 'build_up_s')
_IMPLEMENT_KEYS = {'mass_kg': 'implement_mass_kg', 'x_m': 'implement_x_m',
                   'height_m': 'implement_height_m',
                   'pitch_inertia_kg_m2': 'implement_pitch_inertia_kg_m2'}
EVENT_COLUMNS = {
    'accel_g': ('steady_accel_g', 'accel_g', 'mean_accel_g'),
    'bf_share': ('bf_share_mean', 'bf_share'),
    'bf_over_br': ('bf_over_br',),
    'alpha': ('alpha_mean', 'alpha'),
    'weight': ('weight', 'duration_s'),
}
"""Columns read from an events table, the first present of each (others are ignored): the
names of ``tractor-pitch analyze``'s ``*.events.csv`` (core/events.py) first, then plain ones."""

SIM_CACHE_VERSION = 1
"""Bump when the simulator's steady-phase reading changes: older cache entries are ignored."""


def register(subparsers: Any) -> None:
    """Add the ``design`` subcommand."""
    parser = subparsers.add_parser(
        'design', help='front suspension pole that minimises the pitch of a duty cycle',
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--config', type=Path, default=None,
                        help='ROS parameter YAML of the tractor (default: the paper tractor)')
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument('--duty-cycle', type=Path, metavar='FILE.yaml',
                        help='weighted operating points (docs/design.md)')
    source.add_argument('--events', type=Path, metavar='FILE.csv|FILE.parquet',
                        help='events table of analyze/batch: steady_accel_g, bf_share_mean, '
                        'alpha_mean, duration_s (the weight); see docs/design.md')
    parser.add_argument('--region', type=Path, default=None, metavar='FILE.yaml',
                        help='where the pole may lie: l_sf_m/h_sf_m [min, max] or polygon')
    parser.add_argument('--objective', choices=('steady', 'peak'), default='steady',
                        help='steady suspension pitch, or the transient peak of the exact '
                        'ODE for the moment\'s build-up (default steady)')
    parser.add_argument('--tyres', action='store_true',
                        help='add the tyres\' pitch (Eq. 39): the body, not the suspension, '
                        'is levelled')
    parser.add_argument('--out', type=Path, required=True, metavar='DIR',
                        help='output directory: design.json, design_points.csv, two PNGs')
    parser.add_argument('--cache-dir', type=Path, default=None, metavar='DIR',
                        help='where simulated splits are cached (default '
                        '$XDG_CACHE_HOME/tractor_pitch_ros or ~/.cache/tractor_pitch_ros)')
    parser.add_argument('--json', action='store_true', help='print one JSON object')
    parser.set_defaults(handler=run)


# --- reading the inputs ---------------------------------------------------------------------

def _read_yaml(path: Path, what: str) -> Any:
    try:
        return yaml.safe_load(path.read_text(encoding='utf-8'))
    except OSError as err:
        raise ParameterError(f'cannot read {what} {path}: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise ParameterError(f'{what} {path} is not valid YAML: '
                             f'{str(err).splitlines()[0]}') from err


def _number(value: Any, where: str, *, allow_inf: bool = False) -> float:
    """Read a YAML number; also '1e5' and 'inf', which YAML 1.1 reads as strings."""
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            pass
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise OperatingPointError(f'{where} must be a number, got {value!r}')
    value = float(value)
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise OperatingPointError(f'{where} must be a finite number, got {value}')
    return value


def _implement(value: Any, implements: Mapping[str, Any], where: str) -> dict[str, float]:
    """Implement fields of TractorParams for a point: none, a name of ``implements``, a map."""
    if value is None or value == 'none':
        return {'implement_mass_kg': 0.0}
    if isinstance(value, str):
        if value not in implements:
            raise OperatingPointError(f'{where}: unknown implement {value!r}; define it under '
                                      f'implements: or give its mass_kg, x_m, height_m')
        value = implements[value]
    if not isinstance(value, Mapping):
        raise OperatingPointError(f'{where}: implement must be none, a name or a mapping of '
                                  f'{", ".join(_IMPLEMENT_KEYS)}')
    unknown = sorted(set(value) - set(_IMPLEMENT_KEYS))
    if unknown:
        raise OperatingPointError(f'{where}: unknown implement field(s) {", ".join(unknown)}; '
                                  f'expected {", ".join(_IMPLEMENT_KEYS)}')
    return {_IMPLEMENT_KEYS[k]: _number(v, f'{where}: implement {k}') for k, v in value.items()}


@dataclass
class PointSpec:
    """
    One operating point as read, before its forces are resolved.

    ``changes`` are the TractorParams fields it changes (driveline, brakes, implement);
    ``bf_over_br`` and ``alpha`` are None where not known; ``where`` names it in errors.
    """

    name: str
    accel_g: float
    weight: float
    where: str
    bf_over_br: Optional[float] = None
    alpha: Optional[float] = None
    build_up_s: float = 0.3
    changes: dict[str, Any] = field(default_factory=dict)


def read_duty_cycle(path: Path) -> list[PointSpec]:
    """Parse a duty-cycle YAML file (docs/design.md) into point specs; one-line errors."""
    doc = _read_yaml(path, 'duty cycle')
    where = f'duty cycle {path}'
    if not isinstance(doc, Mapping) or not isinstance(doc.get('points'), list):
        raise OperatingPointError(f'{where}: expected a mapping with a list under points:')
    unknown = sorted(set(doc) - {'name', 'points', 'implements', 'build_up_s'})
    if unknown:
        raise OperatingPointError(f'{where}: unknown field(s) {", ".join(unknown)}')
    implements = doc.get('implements') or {}
    if not isinstance(implements, Mapping):
        raise OperatingPointError(f'{where}: implements must map names to implements')
    build_up = _number(doc.get('build_up_s', 0.3), f'{where}: build_up_s')
    if not doc['points']:
        raise OperatingPointError(f'{where}: points is empty')
    specs = []
    for k, raw in enumerate(doc['points'], start=1):
        at = f'{where}: point {k}'
        if not isinstance(raw, Mapping):
            raise OperatingPointError(f'{at} must be a mapping with at least accel_g')
        unknown = sorted(set(raw) - set(_POINT_KEYS))
        if unknown:
            raise OperatingPointError(f'{at}: unknown field(s) {", ".join(unknown)}; '
                                      f'expected {", ".join(_POINT_KEYS)}')
        if 'accel_g' not in raw:
            raise OperatingPointError(f'{at}: missing accel_g (g, negative braking)')
        spec = PointSpec(name=str(raw.get('name', f'{k}')),
                         accel_g=_number(raw['accel_g'], f'{at}: accel_g'),
                         weight=_number(raw.get('weight', 1.0), f'{at}: weight'),
                         build_up_s=_number(raw.get('build_up_s', build_up),
                                            f'{at}: build_up_s'),
                         changes=_implement(raw.get('implement'), implements, at), where=at)
        for key, name, choices in (('driveline', 'driveline', DRIVELINES),
                                   ('brakes', 'brake_location', BRAKE_LOCATIONS)):
            if key in raw:
                if raw[key] not in choices:
                    raise OperatingPointError(f'{at}: {key} must be one of '
                                              f'{", ".join(choices)}, got {raw[key]!r}')
                spec.changes[name] = raw[key]
        for key in ('bf_over_br', 'alpha'):
            setattr(spec, key, None if raw.get(key) is None
                    else _number(raw[key], f'{at}: {key}', allow_inf=True))
        specs.append(spec)
    return specs


def _read_table(path: Path) -> dict[str, list[Any]]:
    """Columns of a CSV or Parquet table (Parquet only with pyarrow)."""
    if path.suffix.lower() == '.parquet':
        try:
            import pyarrow.parquet as pq
        except ImportError as err:
            raise BagError(f'events table {path}: reading Parquet needs pyarrow, which is not '
                           f'installed; give the CSV') from err
        try:
            return pq.read_table(str(path)).to_pydict()
        except (OSError, ValueError) as err:
            raise BagError(f'events table {path} is not readable Parquet: {err}') from err
    try:
        with path.open(encoding='utf-8', newline='') as handle:
            rows = list(csv.reader(handle))
    except OSError as err:
        raise BagError(f'cannot read events table {path}: {err.strerror}') from err
    if not rows:
        raise BagError(f'events table {path} is empty')
    header = rows[0]
    columns: dict[str, list[Any]] = {name: [] for name in header}
    for number, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(header):
            raise BagError(f'events table {path}: line {number} has {len(row)} cells for '
                           f'{len(header)} columns')
        for name, cell in zip(header, row):
            columns[name].append(cell)
    return columns


def _cell(value: Any, where: str) -> Optional[float]:
    """Read a table cell as a number; empty / NaN / None is 'not known' (None)."""
    if value is None or (isinstance(value, str) and not value.strip()):
        return None
    try:
        number = float(value)
    except (TypeError, ValueError) as err:
        raise OperatingPointError(f'{where} is not a number: {value!r}') from err
    return None if math.isnan(number) else number


def read_events(path: Path) -> list[PointSpec]:
    """One point per event: its acceleration, the measured split and alpha, weight = duration."""
    columns = _read_table(path)
    where = f'events table {path}'
    chosen = {key: next((c for c in names if c in columns), None)
              for key, names in EVENT_COLUMNS.items()}
    if chosen['accel_g'] is None:
        raise OperatingPointError(f'{where}: no acceleration column (steady_accel_g or '
                                  f'accel_g: g, negative braking); columns are '
                                  f'{", ".join(columns) or "none"}')
    recordings, numbers = columns.get('recording'), columns.get('event')
    specs = []
    for i in range(len(columns[chosen['accel_g']])):
        at = f'{where}: row {i + 1}'

        def value(key: str) -> Optional[float]:
            name = chosen[key]
            return None if name is None else _cell(columns[name][i], f'{at}: {name}')
        accel, weight = value('accel_g'), value('weight')
        if accel is None:
            raise OperatingPointError(f'{at}: {chosen["accel_g"]} is empty')
        if chosen['weight'] is not None and weight is None:
            raise OperatingPointError(f'{at}: {chosen["weight"]} is empty')
        ratio, share = value('bf_over_br'), value('bf_share')
        if ratio is None and share is not None:
            ratio = math.inf if share == 1.0 else share / (1.0 - share)
        label = f'event {numbers[i] if numbers is not None else i + 1}'
        name = f'{recordings[i]} {label}' if recordings is not None else label
        specs.append(PointSpec(name=name, accel_g=accel, weight=1.0 if weight is None else weight,
                               where=at, bf_over_br=ratio, alpha=value('alpha')))
    if not specs:
        raise OperatingPointError(f'{where} has no events')
    return specs


def read_region(path: Optional[Path], params: TractorParams) -> design.Region:
    """Box or polygon from a region YAML file; the default region without one."""
    if path is None:
        return design.default_region(params)
    doc = _read_yaml(path, 'region')
    where = f'region {path}'
    if not isinstance(doc, Mapping):
        raise ParameterError(f'{where}: expected l_sf_m and h_sf_m [min, max], or polygon')
    unknown = sorted(set(doc) - {'l_sf_m', 'h_sf_m', 'polygon'})
    if unknown:
        raise ParameterError(f'{where}: unknown field(s) {", ".join(unknown)}')
    try:
        if 'polygon' in doc:
            if set(doc) != {'polygon'}:
                raise ParameterError('give either polygon or l_sf_m/h_sf_m, not both')
            vertices = doc['polygon']
            if not isinstance(vertices, list) or not all(
                    isinstance(v, list) and len(v) == 2 for v in vertices):
                raise ParameterError('polygon must be a list of [l_sf_m, h_sf_m] pairs')
            return design.Region.polygon([[_number(c, 'polygon coordinate') for c in v]
                                          for v in vertices])
        ranges = []
        for key in ('l_sf_m', 'h_sf_m'):
            value = doc.get(key)
            if not isinstance(value, list) or len(value) != 2:
                raise ParameterError(f'{key} must be [min, max] (min = max fixes it)')
            ranges.append(tuple(_number(c, key) for c in value))
        return design.Region.box(ranges[0], ranges[1])
    except (ParameterError, OperatingPointError) as err:
        raise ParameterError(f'{where}: {str(err).removeprefix("region: ")}') from err


# --- the split and alpha from the simulator ------------------------------------------------

def _cache_dir(explicit: Optional[Path]) -> Path:
    if explicit is not None:
        return explicit
    base = os.environ.get('XDG_CACHE_HOME') or str(Path.home() / '.cache')
    return Path(base) / 'tractor_pitch_ros'


def simulated_split(params: TractorParams, accel_g: float, cache_dir: Path
                    ) -> tuple[float, float]:
    """
    (B_f/B_r, alpha) of the steady phase of the truth model's run at ``accel_g``.

    Braking: the paper's run (``tractor-pitch simulate --profile noise-free``); traction: the
    traction run, alpha = inf (Eq. 33). Medians over the built-up phase (0.5 s after the
    build-up until 0.3 s before the end). Cached in ``cache_dir/design_splits.json`` by the
    vehicle and acceleration (the pole does not change the forces).
    """
    from tractor_pitch_ros.sim.manoeuvres import (
        BUILD_UP_S, PAPER_BRAKE_START_S, paper_braking, traction)
    from tractor_pitch_ros.sim.run import build_model, simulate, truth_table

    vehicle = {k: v for k, v in params.to_mapping().items()
               if k not in ('pole_distance_m', 'pole_height_m')}
    key = hashlib.sha256(json.dumps([SIM_CACHE_VERSION, vehicle, accel_g],
                                    sort_keys=True).encode()).hexdigest()[:24]
    path = cache_dir / 'design_splits.json'
    try:
        cache = json.loads(path.read_text(encoding='utf-8'))
    except (OSError, ValueError):
        cache = {}
    if key in cache:
        ratio, alpha = cache[key]
        return float(ratio), float(alpha)
    model = build_model(params, 'noise-free')
    manoeuvre = (paper_braking(params, model.effective_mass_kg, accel_g) if accel_g < 0.0
                 else traction(params, model.effective_mass_kg, accel_g))
    truth = truth_table(params, simulate(model, manoeuvre))
    t = truth['time_s']
    steady = (t >= PAPER_BRAKE_START_S + BUILD_UP_S + 0.5) & (t <= t[-1] - 0.3)
    ratio = float(np.median(truth['bf_over_br'][steady]))
    alpha = float(np.median(truth['alpha'][steady])) if accel_g < 0.0 else math.inf
    cache[key] = [ratio, alpha if math.isfinite(alpha) else 'inf']
    try:
        cache_dir.mkdir(parents=True, exist_ok=True)
        path.write_text(json.dumps(cache), encoding='utf-8')
    except OSError:
        pass   # a cache that cannot be written only costs time
    return ratio, alpha


def resolve_point(base: TractorParams, spec: PointSpec, cache_dir: Path
                  ) -> tuple[design.OperatingPoint, str]:
    """Resolve the vehicle and forces of a point; return it with its split's source."""
    try:
        params = base.replace(**spec.changes)
    except ParameterError as err:
        raise ParameterError(f'{spec.where}: {err}') from err
    accel = spec.accel_g
    total = total_force_from_decel(params, accel)
    ratio, alpha = spec.bf_over_br, spec.alpha
    source = 'given'
    if accel > 0.0 and alpha is None:
        alpha = math.inf   # traction: the whole front torque comes through the driveline
    if accel == 0.0:
        ratio, alpha = ratio if ratio is not None else 1.0, alpha if alpha is not None else 0.0
    elif ratio is None or alpha is None:
        if params.driveline == '4x2':
            source = '4x2'
            static = anti_dive_line(params, forces_4x2(params, total))
            ratio = static.bf_over_br if ratio is None else ratio
            alpha = static.alpha if alpha is None else alpha
            if alpha is None:   # rear-only forces: B_f = 0, alpha is moot
                alpha = 0.0
        else:
            source = 'simulator'
            sim_ratio, sim_alpha = simulated_split(params, accel, cache_dir)
            ratio = sim_ratio if ratio is None else ratio
            alpha = sim_alpha if alpha is None else alpha
    try:
        forces = forces_from_ratio(params, total, ratio, alpha)
        point = design.OperatingPoint(spec.name, spec.weight, accel, params, forces,
                                      spec.build_up_s)
    except OperatingPointError as err:
        raise OperatingPointError(f'{spec.where}: {err}') from err
    return point, source


# --- the result ---------------------------------------------------------------------------

def _finite(value: float) -> Any:
    """JSON has no infinity: write it as "inf"/"-inf"; NaN as null."""
    if math.isnan(value):
        return None
    if math.isinf(value):
        return 'inf' if value > 0 else '-inf'
    return value


def build_result(params: TractorParams, points: Sequence[design.OperatingPoint],
                 sources: Sequence[str], region: design.Region, *, objective: str,
                 tyres: bool) -> tuple[dict[str, Any], design.PitchTerms]:
    """Optimise and report: the JSON object of ``--json`` and the terms (for the plots)."""
    terms = design.pitch_terms(points, tyres=tyres, transient=objective == 'peak')
    configured = (params.pole_distance_m, params.pole_height_m)
    l_opt, h_opt = design.optimal_pole(terms, region, configured)
    j_opt = math.degrees(float(design.objective_map(terms, l_opt, h_opt)))
    j_cfg = math.degrees(float(design.objective_map(terms, *configured)))
    pitch_opt = np.degrees(design.pitch_map(terms, l_opt, h_opt))
    pitch_cfg = np.degrees(design.pitch_map(terms, *configured))
    h100_opt = design.hsf_100_m(terms, l_opt)
    h100_cfg = design.hsf_100_m(terms, configured[0])
    sens = design.sensitivity(terms, l_opt, h_opt)
    rows = []
    for i, (point, source) in enumerate(zip(points, sources)):
        line = anti_dive_line(point.params, point.forces)
        rows.append({
            'name': point.name, 'accel_g': point.accel_g, 'weight': point.weight,
            'driveline': point.params.driveline, 'brakes': point.params.brake_location,
            'implement_mass_kg': point.params.implement_mass_kg,
            'bf_over_br': _finite(_none_nan(line.bf_over_br)),
            'alpha': _finite(_none_nan(line.alpha)), 'split_source': source,
            'peak_factor': float(terms.gain[i]),
            'pitch_deg': float(pitch_opt[i]), 'pitch_configured_deg': float(pitch_cfg[i]),
            'hsf_100_m': _finite(float(h100_opt[i])),
            'hsf_100_configured_m': _finite(float(h100_cfg[i])),
        })
    result = {
        'l_sf_m': l_opt, 'h_sf_m': h_opt, 'objective': j_opt,
        'objective_unit': 'deg', 'objective_kind': f'weighted RMS {objective} '
        f'{"body (suspension + tyres)" if tyres else "suspension"} pitch',
        'configured': {'l_sf_m': configured[0], 'h_sf_m': configured[1], 'objective': j_cfg},
        'sensitivity': {
            'factor': design.SENSITIVITY_FACTOR,
            'h_sf_m': [_finite(v) for v in sens['h_sf_m']],
            'l_sf_m': [_finite(v) for v in sens['l_sf_m']],
        },
        'region': {'vertices': region.vertices.tolist()},
        'points': rows,
    }
    return result, terms


def _none_nan(value: Optional[float]) -> float:
    return math.nan if value is None else float(value)


POINT_CSV_COLUMNS = ('name', 'accel_g', 'weight', 'driveline', 'brakes', 'implement_mass_kg',
                     'bf_over_br', 'alpha', 'split_source', 'peak_factor', 'pitch_deg',
                     'pitch_configured_deg', 'hsf_100_m', 'hsf_100_configured_m')


def write_outputs(out: Path, result: Mapping[str, Any], terms: design.PitchTerms,
                  region: design.Region) -> list[Path]:
    """design.json, design_points.csv and the two plots in ``out``."""
    from tractor_pitch_ros.design_plots import plot_pitch_per_point, plot_pole_plane

    try:
        out.mkdir(parents=True, exist_ok=True)
        (out / 'design.json').write_text(json.dumps(result, indent=2, allow_nan=False) + '\n',
                                         encoding='utf-8')
        with (out / 'design_points.csv').open('w', encoding='utf-8', newline='') as handle:
            writer = csv.DictWriter(handle, POINT_CSV_COLUMNS, extrasaction='ignore')
            writer.writeheader()
            writer.writerows(result['points'])
    except OSError as err:
        raise BagError(f'cannot write the design to {out}: {err.strerror}') from err
    plane = out / 'design_pole_plane.png'
    bars = out / 'design_pitch.png'
    plot_pole_plane(terms, region, result, plane)
    plot_pitch_per_point(result, bars)
    return [out / 'design.json', out / 'design_points.csv', plane, bars]


def _range_text(lo: Any, hi: Any) -> str:
    def mm(v: Any) -> str:
        return v if isinstance(v, str) else f'{1000.0 * v:.1f}'
    return f'[{mm(lo)}, {mm(hi)}] mm'


def run(args: argparse.Namespace) -> int:
    """Read, optimise, write DIR, print the summary or the JSON."""
    params = load_params(args.config)
    specs = read_duty_cycle(args.duty_cycle) if args.duty_cycle else read_events(args.events)
    region = read_region(args.region, params)
    cache_dir = _cache_dir(args.cache_dir)
    resolved = [resolve_point(params, spec, cache_dir) for spec in specs]
    points = [p for p, _ in resolved]
    try:
        result, terms = build_result(params, points, [s for _, s in resolved], region,
                                     objective=args.objective, tyres=args.tyres)
    except TractorPitchError as err:
        source = args.duty_cycle or args.events
        raise type(err)(f'{source}: {err}') from err
    files = write_outputs(args.out, result, terms, region)
    if args.json:
        print(json.dumps(result, allow_nan=False))
        return 0
    cfg = result['configured']
    sens = result['sensitivity']
    print(f'optimal pole: l_sf = {1000 * result["l_sf_m"]:.1f} mm, h_sf = '
          f'{1000 * result["h_sf_m"]:.1f} mm; {result["objective_kind"]} '
          f'{result["objective"]:.3f} deg (configured pole {1000 * cfg["l_sf_m"]:.0f}/'
          f'{1000 * cfg["h_sf_m"]:.0f} mm: {cfg["objective"]:.3f} deg)')
    print(f'+10 % of the objective: h_sf in {_range_text(*sens["h_sf_m"])} at this l_sf, '
          f'l_sf in {_range_text(*sens["l_sf_m"])} at this h_sf')
    print(f'{"point":<16}{"accel g":>8}{"weight":>8}{"B_f/B_r":>9}{"alpha":>8}  '
          f'{"source":<10}{"h_sf 100% mm":>13}{"pitch opt":>10}{"pitch cfg":>10}')
    for row in result['points']:
        h100 = row['hsf_100_m']
        print(f'{row["name"]:<16.16}{row["accel_g"]:>8.3f}{row["weight"]:>8.3g}'
              f'{_short(row["bf_over_br"]):>9}{_short(row["alpha"]):>8}  '
              f'{row["split_source"]:<10}'
              f'{(f"{1000 * h100:.1f}" if isinstance(h100, float) else str(h100)):>13}'
              f'{row["pitch_deg"]:>10.3f}{row["pitch_configured_deg"]:>10.3f}')
    print('wrote ' + ', '.join(str(f) for f in files))
    return 0


def _short(value: Any) -> str:
    if value is None:
        return 'n/a'
    return value if isinstance(value, str) else f'{value:.3g}'
