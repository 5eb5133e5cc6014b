"""
ROS parameters declared from the core's dataclass field metadata.

``TractorParams`` and ``EstimatorSettings`` carry a unit, a description and an allowed range
(or a set of choices) in each field's metadata. This module turns that into
``ParameterDescriptor`` objects, so the node's parameters, their documentation in
``ros2 param describe`` and their range checks come from the same source as the YAML loader's
validation. rclpy can only express closed ranges; open bounds (e.g. a mass > 0) are enforced by
the dataclass itself when the node validates a change.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any, Mapping

from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType)
from rclpy.exceptions import ParameterException
from rclpy.node import Node

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.fields import range_text


def descriptor(spec: dataclasses.Field, *, read_only: bool = False) -> ParameterDescriptor:
    """Descriptor of one dataclass field: description with unit, range or choices."""
    meta = spec.metadata
    unit = meta.get('unit', '')
    doc = meta.get('doc', spec.name)
    unit_text = f' [{unit}]' if unit not in ('', '1') else ''
    result = ParameterDescriptor(name=spec.name, description=f'{doc}{unit_text}',
                                 read_only=read_only)
    default = spec.default
    if 'choices' in meta:
        result.type = ParameterType.PARAMETER_STRING
        result.additional_constraints = f'one of: {", ".join(meta["choices"])}'
    elif isinstance(default, bool):
        result.type = ParameterType.PARAMETER_BOOL
    elif isinstance(default, int):
        result.type = ParameterType.PARAMETER_INTEGER
        if 'range' in meta:
            low, high = meta['range']
            result.additional_constraints = f'allowed {range_text(meta)}'
            result.integer_range = [IntegerRange(from_value=int(low), to_value=int(high),
                                                 step=1)]
    elif isinstance(default, float):
        result.type = ParameterType.PARAMETER_DOUBLE
        if 'range' in meta:
            low, high = (float(v) for v in meta['range'])
            result.additional_constraints = f'allowed {range_text(meta)}'
            if math.isfinite(low) and math.isfinite(high):
                result.floating_point_range = [FloatingPointRange(
                    from_value=low, to_value=high, step=0.0)]
    elif isinstance(default, str):
        result.type = ParameterType.PARAMETER_STRING
    return result


def _default(spec: dataclasses.Field) -> Any:
    if spec.default is not dataclasses.MISSING:
        return spec.default
    if spec.default_factory is not dataclasses.MISSING:
        return spec.default_factory()
    raise ParameterError(f'field {spec.name} has no default; it cannot be a ROS parameter')


def declare_fields(node: Node, cls: type) -> tuple[str, ...]:
    """
    Declare every field of dataclass ``cls`` on ``node``; return the declared names.

    Values given with ``--ros-args --params-file`` override the defaults. A value of the wrong
    type or outside the declared range becomes a :class:`ParameterError` naming the field.
    """
    names = []
    for spec in dataclasses.fields(cls):
        try:
            node.declare_parameter(spec.name, _default(spec), descriptor(spec))
        except ParameterException as err:
            raise ParameterError(parameter_error_text(spec.name, err)) from err
        names.append(spec.name)
    return tuple(names)


def parameter_error_text(name: str, err: Exception) -> str:
    """One line naming the parameter and what rclpy found wrong with its value."""
    text = ' '.join(str(err).split())
    if text.endswith(f': {name}'):
        text = text[:-len(name) - 2]
    if "of type 'INTEGER', expecting type 'DOUBLE'" in text:
        text += ' (write the number with a decimal point, e.g. 2.0)'
    return f'parameter {name}: {text}'


def current_values(node: Node, names: tuple[str, ...]) -> dict[str, Any]:
    """Return the node's current values of ``names``, as plain Python values."""
    return {name: node.get_parameter(name).value for name in names}


def changed_values(changes: Mapping[str, Any], names: tuple[str, ...]) -> dict[str, Any]:
    """Select the entries of a requested change (name -> value) that belong to ``names``."""
    return {k: v for k, v in changes.items() if k in names}
