"""
The suite's plots (matplotlib, Agg): a run like the paper's Figs. 8-10.

:func:`plot_run` draws a run against time from CSV-style columns (``truth.csv`` of
``tractor-pitch simulate``, the rows of ``tractor-pitch analyze``): axle forces, the 100 %
line's slope gamma, alpha, h_0, h_sf for 100 % at the configured l_sf, and the pitch. Truth
curves are solid; estimate curves are dashed with a +-1 std band wherever the estimate has a
``<column>_std`` column. Either may be None.
"""

from __future__ import annotations

from pathlib import Path
from typing import Mapping, Optional, Sequence

import matplotlib
import numpy as np

from tractor_pitch_ros.core.errors import InputError

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402,I100 - the backend is chosen before pyplot loads

Columns = Mapping[str, np.ndarray]

# (panel title, y label, [(column, legend label, scale)], robust y limits) in the order of
# Figs. 8, 10A-D, 9. The line's slope/offset quantities pass through infinity where B_f or
# M_brk cross zero (brake onset of a 4x4 with lead): their limits ignore those spikes.
PANELS: Sequence[tuple[str, str, Sequence[tuple[str, str, float]], bool]] = (
    ('Axle longitudinal forces (Fig. 8)', 'braking force [kN]',
     (('B_f_n', 'B_f front', 1e-3), ('B_r_n', 'B_r rear', 1e-3)), False),
    ('Slope of the 100 % line (Fig. 10A)', 'gamma [deg]', (('gamma_deg', 'gamma', 1.0),),
     True),
    ('Driveline torque ratio (Fig. 10B, Eq. 21)', 'alpha [-]', (('alpha', 'alpha', 1.0),),
     True),
    ('Vertical shift of the line (Fig. 10C)', 'h_0 [mm]', (('h0_m', 'h_0', 1e3),), True),
    ('Pole height for 100 % anti-dive (Fig. 10D)', 'h_sf [mm]',
     (('hsf_100_m', 'h_sf for 100 %', 1e3),), True),
    ('Body pitch, + nose down (Fig. 9)', 'pitch [deg]',
     (('pitch_deg', 'pitch', 1.0), ('pitch_pred_deg', 'predicted (steady + tyres)', 1.0)),
     False),
)
_COLOURS = ('tab:blue', 'tab:red', 'tab:green', 'tab:purple')


def _limits(values: Sequence[np.ndarray], robust: bool) -> Optional[tuple[float, float]]:
    """
    Y limits from the curves (not the std bands, which may start out huge).

    ``robust`` ignores the transient spikes of a ratio (3rd to 97th percentile); single
    values (reference lines) always stay in view.
    """
    finite = [v[np.isfinite(v)] for v in values]
    curves = [v for v in finite if v.size > 1]
    if sum(v.size for v in curves) < 10:
        return None
    low, high = np.percentile(np.concatenate(curves), [3.0, 97.0] if robust else [0.0, 100.0])
    for point in (v for v in finite if v.size == 1):
        low, high = min(low, float(point[0])), max(high, float(point[0]))
    span = max(high - low, 1e-9)
    pad = 0.15 if robust else 0.08
    return float(low - pad * span), float(high + pad * span)


def plot_run(truth: Optional[Columns], estimate: Optional[Columns], path: str | Path, *,
             title: Optional[str] = None, pole_height_m: Optional[float] = None) -> Path:
    """
    Plot a run (truth and/or estimate columns with ``time_s``) to the PNG ``path``.

    ``pole_height_m`` (the actual pole) is drawn on the h_sf panel when given.
    """
    if truth is None and estimate is None:
        raise InputError('plot_run needs truth or estimate columns')
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True, constrained_layout=True)
    for ax, (panel, ylabel, curves, robust) in zip(axes.ravel(), PANELS):
        shown: list[np.ndarray] = []
        for k, (column, label, scale) in enumerate(curves):
            colour = _COLOURS[k % len(_COLOURS)]
            if truth is not None and column in truth:
                y = np.asarray(truth[column], dtype=float) * scale
                ax.plot(truth['time_s'], y, color=colour, lw=1.6, label=f'{label} (truth)')
                shown.append(y)
            if estimate is not None and column in estimate:
                t = np.asarray(estimate['time_s'], dtype=float)
                y = np.asarray(estimate[column], dtype=float) * scale
                ax.plot(t, y, color=colour, lw=1.2, ls='--', label=f'{label} (estimate)')
                std = estimate.get(f'{column}_std')
                if std is not None:
                    s = np.asarray(std, dtype=float) * scale
                    ax.fill_between(t, y - s, y + s, color=colour, alpha=0.2, lw=0)
                shown.append(y)
        if column == 'hsf_100_m' and pole_height_m is not None:
            ax.axhline(pole_height_m * 1e3, color='k', lw=0.8, ls=':', label='actual pole')
            shown.append(np.array([pole_height_m * 1e3]))
        limits = _limits(shown, robust)
        if limits is not None:
            ax.set_ylim(*limits)
        if not any(np.isfinite(v).any() for v in shown):
            ax.text(0.5, 0.5, 'undefined in this run (e.g. alpha without braking)',
                    transform=ax.transAxes, ha='center', va='center', color='0.4')
        ax.set_title(panel, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if shown:
            ax.legend(fontsize=8, loc='best')
    for ax in axes[-1]:
        ax.set_xlabel('time [s]')
    if title:
        fig.suptitle(title)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
