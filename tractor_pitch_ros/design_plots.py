"""
Plots of ``tractor-pitch design``: the pole plane (the paper's Fig. 4) and the pitch per point.

The pole plane has l_sf (distance of the pole behind the front wheel centre) across and h_sf
(height above ground) up, as Fig. 4 draws h_sf against l_sf: every operating point's 100 %
line (Eq. 28), the duty cycle's objective as filled contours with its +10 % contour, the
region the pole may lie in, the configured pole and the optimum with its +10 % ranges.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any, Mapping

import matplotlib
import numpy as np

from tractor_pitch_ros.core import design

matplotlib.use('Agg')
import matplotlib.pyplot as plt  # noqa: E402,I100 - the backend is chosen before pyplot loads

MAX_LABELLED_LINES = 10
"""Up to this many points each 100 % line gets a legend entry; more are coloured by accel_g."""

_LINE_COLOURS = ('tab:blue', 'tab:orange', 'tab:red', 'tab:purple', 'tab:brown', 'tab:pink',
                 'tab:olive', 'tab:cyan', 'navy', 'maroon')
"""Labelled 100 % lines (no green: green is the region and the +10 % contour)."""


def _accel_colour(accel_g: float, scale_g: float) -> Any:
    """Braking blue, traction red, the stronger the darker."""
    return plt.get_cmap('coolwarm')(0.5 + 0.5 * max(-1.0, min(1.0, accel_g / scale_g)))


def plot_pole_plane(terms: design.PitchTerms, region: design.Region,
                    result: Mapping[str, Any], path: str | Path, n: int = 200) -> None:
    """Draw the pole plane of a design ``result`` (:func:`~..cli.design.build_result`)."""
    cfg = result['configured']
    configured = (cfg['l_sf_m'], cfg['h_sf_m'])
    optimum = (result['l_sf_m'], result['h_sf_m'])
    ll, hh = design.grid(region, (configured, optimum), n=n)
    j_deg = np.degrees(design.objective_map(terms, ll, hh))
    fig, ax = plt.subplots(figsize=(9.0, 7.0), layout='constrained')
    to_mm = 1000.0
    # Levels at quantiles of the map: equal areas per band, so that the steep rise near
    # l_sf -> 0 does not flatten the valley where the optimum lies.
    levels = np.unique(np.quantile(j_deg, np.linspace(0.0, 0.9, 13)))
    if levels.size < 2:
        levels = np.array([levels[0], levels[0] + 1e-6])
    filled = ax.contourf(ll * to_mm, hh * to_mm, np.minimum(j_deg, levels[-1]), levels=levels,
                         cmap='Greys', alpha=0.8)
    bar = fig.colorbar(filled, ax=ax, shrink=0.85, format='%.3g')
    bar.set_label(f'objective: {result["objective_kind"]} [deg]')
    j_opt = result['objective']
    if j_opt > 0.0:
        plus10 = ax.contour(ll * to_mm, hh * to_mm, j_deg, levels=[1.1 * j_opt],
                            colors='darkgreen', linewidths=1.6)
        ax.clabel(plus10, fmt={1.1 * j_opt: '+10 %'}, fontsize=9)
    points = result['points']
    l_axis = ll[0]
    lines = design.hsf_100_m(terms, l_axis)
    scale = max(max(abs(p['accel_g']) for p in points), 1e-9)
    w_max = max(p['weight'] for p in points) or 1.0
    labelled = len(points) <= MAX_LABELLED_LINES
    for k, (point, h_line) in enumerate(zip(points, lines)):
        implement = (f', implement {point["implement_mass_kg"]:.0f} kg'
                     if point['implement_mass_kg'] > 0.0 else '')
        label = (f'{point["name"]}: {point["accel_g"]:+.2f} g {point["driveline"]} '
                 f'{point["brakes"]}{implement}, w {point["weight"]:.3g}' if labelled else None)
        colour = (_LINE_COLOURS[k] if labelled
                  else _accel_colour(point['accel_g'], scale))
        ax.plot(l_axis * to_mm, h_line * to_mm, color=colour,
                linestyle='-' if point['accel_g'] <= 0.0 else '--',
                linewidth=0.8 + 2.2 * point['weight'] / w_max, label=label,
                alpha=0.95 if labelled else 0.6)
    _draw_region(ax, region, to_mm)
    ax.plot(*(c * to_mm for c in configured), 's', color='black', markersize=9,
            label=f'configured pole ({configured[0] * to_mm:.0f}, {configured[1] * to_mm:.0f}) '
            f'mm: {cfg["objective"]:.3f} deg')
    sens = result['sensitivity']
    ax.plot(*(c * to_mm for c in optimum), '*', color='gold', markeredgecolor='black',
            markersize=18, label=f'optimum ({optimum[0] * to_mm:.0f}, {optimum[1] * to_mm:.0f}) '
            f'mm: {j_opt:.3f} deg', zorder=5)
    _draw_range(ax, optimum, sens, ll, hh, to_mm)
    if not labelled:
        mappable = plt.cm.ScalarMappable(cmap='coolwarm',
                                         norm=matplotlib.colors.Normalize(-scale, scale))
        fig.colorbar(mappable, ax=ax, shrink=0.85, location='left',
                     label='accel_g of the 100 % lines (braking < 0 < traction)')
    ax.set_xlim(ll.min() * to_mm, ll.max() * to_mm)
    ax.set_ylim(hh.min() * to_mm, hh.max() * to_mm)
    ax.set_xlabel('l_sf: pole behind the front wheel centre [mm]')
    ax.set_ylabel('h_sf: pole height above ground [mm]')
    ax.set_title(f'Pole plane (paper Fig. 4): 100 % lines of {len(points)} operating points')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=8, framealpha=0.85)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_region(ax: Any, region: design.Region, to_mm: float) -> None:
    v = region.vertices * to_mm
    if len(v) == 1:
        ax.plot(v[0, 0], v[0, 1], 'o', markersize=12, markerfacecolor='none',
                markeredgecolor='tab:green', label='region (one pole)')
        return
    closed = np.vstack([v, v[:1]]) if len(v) > 2 else v
    ax.plot(closed[:, 0], closed[:, 1], '--', color='tab:green', linewidth=2.0,
            label='region')
    if len(v) > 2:
        ax.fill(v[:, 0], v[:, 1], color='tab:green', alpha=0.08)


def _draw_range(ax: Any, optimum: tuple[float, float], sens: Mapping[str, Any],
                ll: np.ndarray, hh: np.ndarray, to_mm: float) -> None:
    """Draw the +10 % ranges through the optimum, clipped to the plotted plane."""
    def clip(values: Any, lo: float, hi: float) -> list[float]:
        return [min(max(lo if v == '-inf' else hi if v == 'inf' else v, lo), hi)
                for v in values]
    h_lo, h_hi = clip(sens['h_sf_m'], float(hh.min()), float(hh.max()))
    l_lo, l_hi = clip(sens['l_sf_m'], float(ll.min()), float(ll.max()))
    ax.plot([optimum[0] * to_mm] * 2, [h_lo * to_mm, h_hi * to_mm], color='darkgreen',
            linewidth=1.2, marker='_', markersize=12, label='+10 % ranges through the optimum')
    ax.plot([l_lo * to_mm, l_hi * to_mm], [optimum[1] * to_mm] * 2, color='darkgreen',
            linewidth=1.2, marker='|', markersize=12)


def plot_pitch_per_point(result: Mapping[str, Any], path: str | Path) -> None:
    """Each point's pitch at the configured pole and at the optimum against its accel_g."""
    points = result['points']
    accel = np.array([p['accel_g'] for p in points])
    weight = np.array([p['weight'] for p in points], dtype=float)
    size = 30.0 + 170.0 * weight / (weight.max() or 1.0)
    fig, ax = plt.subplots(figsize=(8.0, 5.0), layout='constrained')
    ax.axhline(0.0, color='black', linewidth=0.8)
    ax.axvline(0.0, color='grey', linewidth=0.6, linestyle=':')
    cfg, opt = result['configured'], result
    ax.scatter(accel, [p['pitch_configured_deg'] for p in points], s=size, marker='s',
               facecolors='none', edgecolors='black',
               label=f'configured pole: {cfg["objective"]:.3f} deg RMS')
    ax.scatter(accel, [p['pitch_deg'] for p in points], s=size, marker='*', color='gold',
               edgecolors='black', linewidths=0.6,
               label=f'optimum: {opt["objective"]:.3f} deg RMS')
    for p in points:
        ax.plot([p['accel_g']] * 2, [p['pitch_configured_deg'], p['pitch_deg']],
                color='grey', linewidth=0.6)
    if len(points) <= 12:
        for p in points:
            ax.annotate(p['name'], (p['accel_g'], p['pitch_deg']), textcoords='offset points',
                        xytext=(6, 6), fontsize=8)
    span = max(float(np.ptp(accel)), 0.1)
    ax.set_xlim(accel.min() - 0.1 * span, accel.max() + 0.1 * span)
    ax.set_xlabel('accel_g (braking < 0 < traction) [g]; marker size: weight')
    ax.set_ylabel('pitch, + nose down [deg]')
    kind = result['objective_kind'].removeprefix('weighted RMS ')
    ax.set_title(f'{kind} per operating point')
    ax.grid(True, alpha=0.3)
    ax.legend(loc='best', fontsize=9)
    if not all(math.isfinite(p['pitch_deg']) for p in points):
        ax.text(0.02, 0.02, 'some points have no finite pitch', transform=ax.transAxes)
    fig.savefig(path, dpi=110)
    plt.close(fig)
