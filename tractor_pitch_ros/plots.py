"""
The suite's plots (matplotlib, Agg): a run like the paper's Figs. 8-10.

:func:`plot_run` draws a run against time from CSV-style columns (``truth.csv`` of
``tractor-pitch simulate``, the rows of ``tractor-pitch analyze``): axle forces, the 100 %
line's slope gamma, alpha, h_0, h_sf for 100 % at the configured l_sf, and the pitch. Truth
curves are solid; estimate curves are dashed with a +-1 std band wherever the estimate has a
``<column>_std`` column. Either may be None.

Long recordings are drawn from a :class:`Decimated` summary instead of every row: a bounded
number of time bins (at least as many as the panels have pixel columns), each with the
mean, minimum and maximum of every plotted curve and the extremes of its +-1 std band, so
memory stays constant and a short peak (one braking event in 8 hours) still shows as the
envelope reaching it. Times are seconds since the recording's start; the x axis names the
start's date and time (UTC) when it is given.
"""

from __future__ import annotations

import datetime
from pathlib import Path
from typing import Any, Iterable, Mapping, Optional, Sequence

import numpy as np

from tractor_pitch_ros.core.errors import InputError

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

PLOTTED_COLUMNS = tuple(column for _, _, curves, _ in PANELS for column, _, _ in curves)
"""The columns :func:`plot_run` draws (each with its ``_std`` where there is one)."""


class Decimated:
    """
    A bounded min/max summary of columns against time, fed chunk by chunk.

    ``bins`` time bins of equal width start at t = 0; when a time lies beyond the last bin,
    neighbouring bins merge pairwise (the width doubles), so any length of recording fits.
    Per bin and column: mean, minimum and maximum of the finite values, and the minimum of
    ``value - std`` and maximum of ``value + std`` where a ``<column>_std`` is fed. Times
    before 0 fall into the first bin.
    """

    def __init__(self, columns: Iterable[str], bins: int = 1024,
                 width_s: float = 1e-3) -> None:
        self.columns = tuple(columns)
        self.bins = bins
        self.width_s = width_s
        self.rows = 0
        n = len(self.columns)
        self._count = np.zeros((n, bins))
        self._sum = np.zeros((n, bins))
        self._min = np.full((n, bins), np.inf)
        self._max = np.full((n, bins), -np.inf)
        self._low = np.full((n, bins), np.inf)
        self._high = np.full((n, bins), -np.inf)

    def add(self, time_s: np.ndarray, table: Mapping[str, np.ndarray]) -> None:
        """Fold rows in: their times and ``table`` columns (absent columns stay empty)."""
        time_s = np.asarray(time_s, dtype=float)
        if time_s.size == 0:
            return
        self.rows += time_s.size
        last = float(np.nanmax(time_s))
        while last >= self.width_s * self.bins:
            self._merge()
        index = np.clip((time_s / self.width_s).astype(np.int64), 0, self.bins - 1)
        for k, name in enumerate(self.columns):
            if name not in table:
                continue
            y = np.asarray(table[name], dtype=float)
            ok = np.isfinite(y)
            at, y = index[ok], y[ok]
            np.add.at(self._count[k], at, 1.0)
            np.add.at(self._sum[k], at, y)
            np.minimum.at(self._min[k], at, y)
            np.maximum.at(self._max[k], at, y)
            std = table.get(f'{name}_std')
            if std is not None:
                s = np.asarray(std, dtype=float)[ok]
                band = np.isfinite(s)
                np.minimum.at(self._low[k], at[band], (y - s)[band])
                np.maximum.at(self._high[k], at[band], (y + s)[band])

    def _merge(self) -> None:
        half = self.bins // 2
        for array, combine, empty in ((self._count, np.add, 0.0), (self._sum, np.add, 0.0),
                                      (self._min, np.minimum, np.inf),
                                      (self._max, np.maximum, -np.inf),
                                      (self._low, np.minimum, np.inf),
                                      (self._high, np.maximum, -np.inf)):
            array[:, :half] = combine(array[:, 0::2], array[:, 1::2])
            array[:, half:] = empty
        self.width_s *= 2.0

    def summary(self) -> dict[str, np.ndarray]:
        """
        Columns for :func:`plot_run`: ``time_s`` (bin centres) and per column its mean.

        Bins where no column has a value are left out; also ``<column>_min``/``_max``
        (extremes) and ``<column>_low``/``_high`` (extremes of the std band).
        """
        used = self._count.sum(axis=0) > 0
        out = {'time_s': (np.flatnonzero(used) + 0.5) * self.width_s}
        with np.errstate(invalid='ignore', divide='ignore'):
            for k, name in enumerate(self.columns):
                empty = self._count[k, used] == 0
                out[name] = np.where(empty, np.nan, self._sum[k, used] / self._count[k, used])
                for suffix, array in (('_min', self._min), ('_max', self._max),
                                      ('_low', self._low), ('_high', self._high)):
                    values = array[k, used]
                    out[name + suffix] = np.where(np.isfinite(values), values, np.nan)
        return out


def _draw(ax: Any, columns: Columns, column: str, scale: float, colour: str, label: str,
          truth: bool) -> None:
    """
    One curve, with the std band of an estimate.

    A summary (``<column>_min``/``_max``) is drawn as min/max decimation draws: per bin a
    vertical stroke from the minimum to the maximum, joined bin to bin, so every extreme of
    the rows shows at the plot's resolution; where a bin holds one row it is the line itself.
    """
    t = np.asarray(columns['time_s'], dtype=float)
    y = np.asarray(columns[column], dtype=float) * scale
    low, high = columns.get(f'{column}_min'), columns.get(f'{column}_max')
    decimated = (low is not None and high is not None
                 and bool(np.nanmax(high - low, initial=0.0) > 0.0))
    if decimated:
        t, y = np.repeat(t, 2), np.column_stack([low, high]).ravel() * scale
    style = '-' if truth or decimated else '--'
    ax.plot(t, y, color=colour, lw=1.6 if truth else (0.8 if decimated else 1.2), ls=style,
            alpha=0.6 if truth and decimated else 1.0, label=label)
    if truth:
        return
    t = np.asarray(columns['time_s'], dtype=float)
    if f'{column}_low' in columns:
        ax.fill_between(t, columns[f'{column}_low'] * scale, columns[f'{column}_high'] * scale,
                        color=colour, alpha=0.1 if decimated else 0.2, lw=0)
    elif f'{column}_std' in columns:
        mean = np.asarray(columns[column], dtype=float) * scale
        s = np.asarray(columns[f'{column}_std'], dtype=float) * scale
        ax.fill_between(t, mean - s, mean + s, color=colour, alpha=0.2, lw=0)


def merged_spans(spans: Sequence[tuple[float, float]], pixels: int = 1000
                 ) -> list[tuple[float, float]]:
    """Join time spans that lie closer than one of ``pixels`` columns of their whole range."""
    if not spans:
        return []
    ordered = sorted(spans)
    gap = (max(e for _, e in ordered) - ordered[0][0]) / pixels
    out = [ordered[0]]
    for begin, end in ordered[1:]:
        if begin - out[-1][1] <= gap:
            out[-1] = (out[-1][0], max(out[-1][1], end))
        else:
            out.append((begin, end))
    return out


def _pyplot() -> Any:
    """Matplotlib's pyplot on the Agg backend, imported when a plot is drawn (0.5 s)."""
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    return plt


def utc_text(stamp_ns: int) -> str:
    """Format an absolute stamp (ns) as ``YYYY-MM-DD HH:MM:SS.mmm UTC``."""
    start = datetime.datetime.fromtimestamp(stamp_ns // 1_000_000_000, datetime.timezone.utc)
    return f'{start:%Y-%m-%d %H:%M:%S}.{stamp_ns % 1_000_000_000 // 1_000_000:03d} UTC'


def time_axis_label(start_ns: Optional[int]) -> str:
    """X label: seconds since the start, and the start's date and time (UTC) if known."""
    if start_ns is None:
        return 'time [s]'
    return f'time since {utc_text(start_ns)} [s]'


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
             title: Optional[str] = None, pole_height_m: Optional[float] = None,
             start_ns: Optional[int] = None,
             events: Sequence[tuple[str, float, float]] = ()) -> Path:
    """
    Plot a run (truth and/or estimate columns with ``time_s``) to the PNG ``path``.

    Columns may be rows or a :meth:`Decimated.summary`. ``pole_height_m`` (the actual pole)
    is drawn on the h_sf panel when given; ``start_ns`` (absolute stamp of t = 0) labels the
    time axis; ``events`` (kind, start, end in s) are shaded, braking red, traction green.
    """
    if truth is None and estimate is None:
        raise InputError('plot_run needs truth or estimate columns')
    plt = _pyplot()
    fig, axes = plt.subplots(3, 2, figsize=(12, 10), sharex=True, constrained_layout=True)
    for ax, (panel, ylabel, curves, robust) in zip(axes.ravel(), PANELS):
        shown: list[np.ndarray] = []
        for k, (column, label, scale) in enumerate(curves):
            colour = _COLOURS[k % len(_COLOURS)]
            for columns, kind in ((truth, 'truth'), (estimate, 'estimate')):
                if columns is None or column not in columns:
                    continue
                _draw(ax, columns, column, scale, colour, f'{label} ({kind})', kind == 'truth')
                # Limits: the extremes where the panel shows them all; a ratio's (robust)
                # from the bin means, as its spikes through infinity are no information.
                for suffix in ('',) if robust else ('', '_min', '_max'):
                    if column + suffix in columns:
                        shown.append(np.asarray(columns[column + suffix], dtype=float) * scale)
        if column == 'hsf_100_m' and pole_height_m is not None:
            ax.axhline(pole_height_m * 1e3, color='k', lw=0.8, ls=':', label='actual pole')
            shown.append(np.array([pole_height_m * 1e3]))
        limits = _limits(shown, robust)
        if limits is not None:
            ax.set_ylim(*limits)
        if not any(np.isfinite(v).any() for v in shown):
            ax.text(0.5, 0.5, 'undefined in this run (e.g. alpha without braking)',
                    transform=ax.transAxes, ha='center', va='center', color='0.4')
        for kind, colour in (('braking', 'tab:red'), ('traction', 'tab:green')):
            spans = merged_spans([(b, e) for k, b, e in events if k == kind])
            if spans:
                # One collection per kind: thousands of axvspan patches cost ~20 kB each.
                ax.broken_barh([(b, e - b) for b, e in spans], (0.0, 1.0),
                               transform=ax.get_xaxis_transform(), color=colour, alpha=0.08,
                               lw=0)
        ax.set_title(panel, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.grid(True, alpha=0.3)
        if shown:
            ax.legend(fontsize=8, loc='best')
    for ax in axes[-1]:
        ax.set_xlabel(time_axis_label(start_ns))
    if title:
        fig.suptitle(title)
    path = Path(path)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
