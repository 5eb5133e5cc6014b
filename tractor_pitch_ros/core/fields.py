"""
Declared, range-checked fields of the frozen parameter dataclasses.

Every parameter set of the suite (:class:`~tractor_pitch_ros.core.params.TractorParams`, the
estimator's settings, the simulator's tyres, sensors and solver) declares its fields with
:func:`num` or :func:`choice`: the metadata carries the unit, the description and the allowed
range (or choices), from which the ROS nodes build their parameter descriptors and
:func:`check` builds the one-line error naming the field, the value and the range.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import field
from typing import Any, Mapping

from tractor_pitch_ros.core.errors import ParameterError


def num(default: float, unit: str, doc: str, low: float, high: float,
        *, low_open: bool = False, high_open: bool = False) -> Any:
    """Declare a numeric field with its unit, description and closed/open range."""
    return field(default=default, metadata={
        'unit': unit, 'doc': doc, 'range': (low, high),
        'low_open': low_open, 'high_open': high_open})


def choice(default: str, doc: str, choices: tuple[str, ...]) -> Any:
    """Declare a string field restricted to ``choices``."""
    return field(default=default, metadata={'unit': '', 'doc': doc, 'choices': choices})


def _unit_suffix(meta: Mapping[str, Any]) -> str:
    return f' {meta["unit"]}' if meta.get('unit', '') not in ('', '1') else ''


def range_text(meta: Mapping[str, Any]) -> str:
    """Human-readable allowed range of a numeric field, e.g. ``(0, 20] m``."""
    low, high = meta['range']
    left = '(' if meta.get('low_open') else '['
    right = ')' if meta.get('high_open') else ']'
    return f'{left}{low:g}, {high:g}{right}{_unit_suffix(meta)}'


def check(name: str, value: Any, meta: Mapping[str, Any]) -> None:
    """Raise :class:`ParameterError` naming the field, the value and the allowed range."""
    if 'choices' in meta:
        if value not in meta['choices']:
            raise ParameterError(f'{name} = {value!r} is not allowed: choose one of '
                                 f'{", ".join(meta["choices"])}')
        return
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f'{name} must be a number, got {value!r}')
    low, high = meta['range']
    too_low = value <= low if meta.get('low_open') else value < low
    too_high = value >= high if meta.get('high_open') else value > high
    if not math.isfinite(value) or too_low or too_high:
        raise ParameterError(f'{name} = {value}{_unit_suffix(meta)} is out of range: '
                             f'allowed {range_text(meta)}')


def validate(instance: Any, *, qualify: bool = False) -> None:
    """Check every declared field of a dataclass instance (names as ``Class.field`` if asked)."""
    owner = type(instance).__name__
    for spec in dataclasses.fields(instance):
        if 'range' in spec.metadata or 'choices' in spec.metadata:
            name = f'{owner}.{spec.name}' if qualify else spec.name
            check(name, getattr(instance, spec.name), spec.metadata)
