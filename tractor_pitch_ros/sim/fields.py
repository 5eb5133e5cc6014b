"""
Validated frozen dataclasses of the simulator: field declaration and range checking.

The simulator's own parameters (tyre coefficients, inertias, sensor errors) follow the
pattern of :class:`~tractor_pitch_ros.core.params.TractorParams`: every float field carries
its unit, description and allowed range in its metadata, and ``__post_init__`` checks them,
raising :class:`~tractor_pitch_ros.core.errors.ParameterError` naming the field.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any

from tractor_pitch_ros.core.errors import ParameterError


def num(default: float, unit: str, doc: str, low: float, high: float,
        *, low_open: bool = False) -> Any:
    """Declare a float field with unit, description and range [low, high] (or (low, high])."""
    return field(default=default, metadata={'unit': unit, 'doc': doc, 'range': (low, high),
                                            'low_open': low_open})


def validate(instance: Any) -> None:
    """Check every numeric field of a dataclass instance against its declared range."""
    owner = type(instance).__name__
    for spec in dataclasses.fields(instance):
        if 'range' not in spec.metadata:
            continue
        value = getattr(instance, spec.name)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ParameterError(f'{owner}.{spec.name} must be a number, got {value!r}')
        low, high = spec.metadata['range']
        too_low = value <= low if spec.metadata['low_open'] else value < low
        if not math.isfinite(value) or too_low or value > high:
            left = '(' if spec.metadata['low_open'] else '['
            unit = '' if spec.metadata['unit'] in ('', '1') else f' {spec.metadata["unit"]}'
            raise ParameterError(f'{owner}.{spec.name} = {value}{unit} is out of range: '
                                 f'allowed {left}{low:g}, {high:g}]{unit}')
