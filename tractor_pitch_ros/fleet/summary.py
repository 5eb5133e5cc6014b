"""
The fleet summary: ``DIR/summary.md`` and its plots in ``DIR/plots/``.

Four plots of every event of the batch against the acceleration of its steady phase (g, the
paper's sign: negative in braking): h_sf for 100 % (the paper's Fig. 10D across the fleet,
with the actual pole of each configuration), the anti-dive or anti-lift percentage of the
actual pole (Eq. 28), the front share of the longitudinal force B_f/(B_f+B_r) (Fig. 8) with
its steady-phase spread, and the worst events by peak pitch.
"""

from __future__ import annotations

import math
from collections import Counter
from pathlib import Path
from typing import Any, Mapping, Sequence

import matplotlib
import numpy as np

from tractor_pitch_ros.fleet.store import atomic_text, atomic_write

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402,I100 - the backend is chosen before pyplot loads

PLOTS = 'plots'
WORST = 10
"""Events listed (and drawn) as the worst, by the magnitude of their peak pitch."""

_CONFIG_COLOURS = ('k', 'tab:green', 'tab:purple', 'tab:orange', 'tab:brown')
_KINDS = (('braking', 'o', 'tab:red'), ('traction', 's', 'tab:blue'))


def _columns(rows: Sequence[Mapping[str, Any]]) -> dict[str, np.ndarray]:
    keys = ('steady_accel_g', 'hsf_100_m_mean', 'anti_dive_pct_mean', 'bf_share_mean',
            'bf_share_std', 'pitch_peak_deg')
    cols = {k: np.array([float(r[k]) for r in rows], dtype=float) for k in keys}
    cols['kind'] = np.array([r['kind'] for r in rows], dtype=object)
    cols['config'] = np.array([r['config_sha256'] for r in rows], dtype=object)
    return cols


def _save(fig: Any, path: Path) -> None:
    atomic_write(path, lambda tmp: fig.savefig(tmp, dpi=110, format='png',
                                               bbox_inches='tight'))
    plt.close(fig)


def _config_colours(cols: Mapping[str, np.ndarray]) -> dict[str, str]:
    """One colour per configuration present (the order of first appearance)."""
    shas = list(dict.fromkeys(cols['config']))
    return dict(zip(shas, _CONFIG_COLOURS * (len(shas) // len(_CONFIG_COLOURS) + 1)))


def _scatter(cols: Mapping[str, np.ndarray], y: np.ndarray, ax: Any,
             yerr: np.ndarray | None = None) -> None:
    """Events by kind (fill) and configuration (edge, when there is more than one)."""
    colours = _config_colours(cols)
    for kind, marker, colour in _KINDS:
        sel = cols['kind'] == kind
        if not sel.any():
            continue
        x = cols['steady_accel_g'][sel]
        if yerr is not None:
            ax.errorbar(x, y[sel], yerr=yerr[sel], fmt='none', ecolor=colour, alpha=0.6,
                        elinewidth=0.8)
        edges = [colours[c] for c in cols['config'][sel]] if len(colours) > 1 else colour
        ax.scatter(x, y[sel], marker=marker, color=colour, edgecolors=edges,
                   linewidths=1.5 if len(colours) > 1 else 0.5, s=28, alpha=0.8,
                   label=f'{kind} ({int(sel.sum())})')
    ax.axvline(0.0, color='0.6', lw=0.8)
    ax.set_xlabel('longitudinal acceleration of the steady phase [g]'
                  + ('; marker edge: configuration' if len(colours) > 1 else ''))
    ax.grid(alpha=0.3)


def plot_summary(rows: Sequence[Mapping[str, Any]], poles: Mapping[str, tuple[str, float]],
                 folder: Path) -> list[tuple[str, str]]:
    """
    Draw the plots into ``folder``; return (title, file name) of each.

    ``poles`` maps a config_sha256 to (its label, the actual pole height h_sf in m).
    """
    folder.mkdir(parents=True, exist_ok=True)
    cols = _columns(rows)
    made = []

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    _scatter(cols, cols['hsf_100_m_mean'] * 1e3, ax)
    for sha, colour in _config_colours(cols).items():
        label, height = poles.get(sha, (sha[:8], math.nan))
        ax.axhline(height * 1e3, ls='--', lw=1.0, color=colour,
                   label=f'actual pole h_sf, {label}')
    ax.set_ylabel('h_sf for 100 % [mm] (steady phase)')
    ax.set_title('Pole height for 100 % anti-dive/anti-lift across the fleet (cf. Fig. 10D)')
    ax.legend(fontsize=8)
    _save(fig, folder / 'hsf_100_vs_accel.png')
    made.append(('h_sf for 100 % against acceleration', 'hsf_100_vs_accel.png'))

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    _scatter(cols, cols['anti_dive_pct_mean'], ax)
    ax.axhline(100.0, ls='--', lw=1.0, color='k', label='100 % (no pitch from the forces)')
    ax.set_ylabel('anti-dive (braking) / anti-lift (traction) [%]')
    ax.set_title('Anti-dive/anti-lift of the actual pole (Eq. 28), steady phase')
    ax.legend(fontsize=8)
    _save(fig, folder / 'anti_pct_vs_accel.png')
    made.append(('Anti-dive / anti-lift percentage of the actual pole',
                 'anti_pct_vs_accel.png'))

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    _scatter(cols, cols['bf_share_mean'], ax, yerr=cols['bf_share_std'])
    ax.set_ylabel('front share B_f / (B_f + B_r) [-] (mean +- std)')
    ax.set_title('Force split against acceleration (steady phase of each event)')
    ax.legend(fontsize=8)
    _save(fig, folder / 'force_split_vs_accel.png')
    made.append(('Force split against acceleration', 'force_split_vs_accel.png'))

    worst = worst_events(rows)
    fig, ax = plt.subplots(figsize=(7.5, 0.9 + 0.35 * max(len(worst), 1)))
    labels = [f'{r["recording"]} @ {r["start_time_s"]:.2f} s ({r["steady_accel_g"]:+.2f} g)'
              for r in worst]
    colours = [dict((k, c) for k, _, c in _KINDS).get(r['kind'], 'k') for r in worst]
    ax.barh(range(len(worst)), [abs(r['pitch_peak_deg']) for r in worst], color=colours)
    ax.set_yticks(range(len(worst)), labels, fontsize=7)
    ax.invert_yaxis()
    ax.set_xlabel('peak pitch magnitude [deg] (red: braking, blue: traction)')
    ax.set_title(f'The {len(worst)} worst events by peak pitch')
    ax.grid(axis='x', alpha=0.3)
    fig.tight_layout()
    _save(fig, folder / 'worst_events.png')
    made.append(('The worst events', 'worst_events.png'))
    return made


def worst_events(rows: Sequence[Mapping[str, Any]], count: int = WORST
                 ) -> list[Mapping[str, Any]]:
    """Return the ``count`` events of largest peak pitch magnitude (NaN last)."""
    def key(row: Mapping[str, Any]) -> float:
        value = abs(float(row['pitch_peak_deg']))
        return -value if math.isfinite(value) else math.inf
    return sorted(rows, key=key)[:count]


def _stats(values: np.ndarray) -> str:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return '-'
    return f'{np.mean(values):.3g} +- {np.std(values):.2g} ({np.min(values):.3g} .. ' \
           f'{np.max(values):.3g})'


def write_summary(out: Path, rows: Sequence[Mapping[str, Any]],
                  failures: Sequence[Mapping[str, str]], counts: Mapping[str, int],
                  poles: Mapping[str, tuple[str, float]]) -> Path:
    """Write the plots and ``out/summary.md``; return the summary's path."""
    lines = ['# Fleet summary (tractor-pitch batch)', '',
             f'{counts["recordings"]} recordings: {counts["analysed"]} analysed now, '
             f'{counts["skipped"]} complete from an earlier batch, {len(failures)} failed '
             f'(`failures.csv`); {len(rows)} events in `events.parquet`.', '']
    configs = Counter(r['config_sha256'] for r in rows)
    for sha, n in configs.most_common():
        label, height = poles.get(sha, (sha[:12], math.nan))
        lines.append(f'- config {label} (sha256 {sha[:12]}): {n} event(s), actual pole h_sf '
                     f'{height * 1e3:.1f} mm')
    if rows:
        cols = _columns(rows)
        lines += ['', '| kind | events | acceleration [g] | h_sf for 100 % [mm] | '
                  'anti-dive/lift [%] | front share [-] |', '|---|---|---|---|---|---|']
        for kind, _, _ in _KINDS:
            sel = cols['kind'] == kind
            if sel.any():
                lines.append(f'| {kind} | {int(sel.sum())} | '
                             f'{_stats(cols["steady_accel_g"][sel])} | '
                             f'{_stats(cols["hsf_100_m_mean"][sel] * 1e3)} | '
                             f'{_stats(cols["anti_dive_pct_mean"][sel])} | '
                             f'{_stats(cols["bf_share_mean"][sel])} |')
        lines += ['', 'Values are steady-phase means of each event: mean +- std (min .. max).',
                  '']
        for title, name in plot_summary(rows, poles, out / PLOTS):
            lines += [f'## {title}', '', f'![{title}]({PLOTS}/{name})', '']
        lines += ['## Worst events (largest peak pitch)', '',
                  '| recording | kind | start [s] | acceleration [g] | peak pitch [deg] | '
                  'steady pitch [deg] | anti-dive/lift [%] |', '|---|---|---|---|---|---|---|']
        for r in worst_events(rows):
            lines.append(f'| {r["recording"]} | {r["kind"]} | {r["start_time_s"]:.2f} | '
                         f'{r["steady_accel_g"]:+.3f} | {r["pitch_peak_deg"]:+.3f} | '
                         f'{r["pitch_steady_deg"]:+.3f} | {r["anti_dive_pct_mean"]:.1f} |')
    if failures:
        lines += ['', '## Failures', '', '| recording | error | reason |', '|---|---|---|']
        lines += [f'| {f["recording"]} | {f["error"]} | {f["reason"].replace("|", "/")} |'
                  for f in failures[:20]]
        if len(failures) > 20:
            lines.append(f'| ... {len(failures) - 20} more in failures.csv | | |')
    path = out / 'summary.md'
    atomic_text(path, '\n'.join(lines) + '\n')
    return path
