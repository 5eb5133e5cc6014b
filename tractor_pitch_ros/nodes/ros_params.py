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
import sys
from typing import Any, Callable, Mapping, Optional, Sequence

import rclpy
from rcl_interfaces.msg import (
    FloatingPointRange, IntegerRange, ParameterDescriptor, ParameterType)
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from tractor_pitch_ros.bag.player import set_realtime_priority
from tractor_pitch_ros.console import EXIT_USAGE
from tractor_pitch_ros.core.errors import ParameterError, TractorPitchError
from tractor_pitch_ros.core.fields import range_text
from tractor_pitch_ros.node_parameters import unknown_hint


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


def warn_undeclared_overrides(node: Node, suite_node: str) -> tuple[str, ...]:
    """
    Log at WARN, once, every parameter given to ``node`` that it does not declare.

    rclpy keeps what rcl parsed for the node in ``Node._parameter_overrides``: every key of
    the ``--params-file`` sections that apply to it (``/**``, its name, as rcl matches names
    with namespaces and wildcards), ``-p NAME:=VALUE`` and the ``parameter_overrides``
    argument, with rcl's types. It has no public accessor; reading the files named on the
    command line again would repeat rcl's section matching, so the node reads this one.
    A ``/**`` file may carry other nodes' keys: they are named, not refused.
    ``suite_node`` is the node's name in :data:`~tractor_pitch_ros.node_parameters.
    SUITE_NODES` (its name in the graph may be remapped). Returns the names.
    """
    names = tuple(sorted(n for n in node._parameter_overrides if not node.has_parameter(n)))
    for name in names:
        node.get_logger().warning(
            f'undeclared parameter {name} ignored (from --params-file or -p)'
            f'{unknown_hint(name, (suite_node,))}')
    return names


def descriptor_violation(node: Node, parameter: Parameter) -> Optional[str]:
    """
    Say why the declared parameter's descriptor refuses a change (read-only, type, range).

    The same checks rclpy makes after a node's pre-set callback, so that the callback sees
    (and counts) every rejection; a NaN is outside every range. None when it passes.
    """
    name, value = parameter.name, parameter.value
    desc = node.describe_parameter(name)
    if desc.read_only:
        return f'{name} is read-only; it is set at start-up'
    declared = node.get_parameter(name).type_
    if parameter.type_ != declared and not desc.dynamic_typing:
        return f'{name} must be of type {declared.name}, got {parameter.type_.name}'
    ranges = (desc.floating_point_range if parameter.type_ == Parameter.Type.DOUBLE
              else desc.integer_range if parameter.type_ == Parameter.Type.INTEGER else ())
    for allowed in ranges:
        low, high = sorted((allowed.from_value, allowed.to_value))
        if not low <= value <= high:
            return f'{name} = {value} is out of range: allowed [{low:g}, {high:g}]'
    return None


def apply_realtime_priority(node: Node) -> None:
    """
    Put every thread of this process under ``SCHED_FIFO`` if ``realtime_priority`` says so.

    On a core other processes share, a normal thread woken by a message may wait for the
    core for a scheduler slice (milliseconds: the 99th percentile of the latency); a
    real-time one preempts at once (:func:`~tractor_pitch_ros.bag.player.
    set_realtime_priority`). Call it after the node and its executor exist (their DDS
    threads do not inherit a policy set later). Without ``CAP_SYS_NICE`` the node runs on
    under normal scheduling and logs why.
    """
    priority = node.get_parameter('realtime_priority').value
    if not priority:
        return
    problem = set_realtime_priority(priority, all_threads=True)
    if problem:
        node.get_logger().warning(problem)
        return
    node.get_logger().info(f'threads under SCHED_FIFO, priority {priority}')


def declare_table(node: Node, table: Sequence[tuple[str, Any, str, bool, Any]]) -> None:
    """
    Declare a node's own parameters from its table of :mod:`tractor_pitch_ros.node_parameters`.

    Each row is (name, default, description, read_only, range or None); the type follows the
    default, and a range becomes the descriptor's integer or floating-point range.
    """
    for name, default, doc, read_only, bounds in table:
        desc = ParameterDescriptor(name=name, description=doc, read_only=read_only)
        if isinstance(default, list):
            desc.type = ParameterType.PARAMETER_STRING_ARRAY
        elif isinstance(default, str):
            desc.type = ParameterType.PARAMETER_STRING
        elif isinstance(default, bool):
            desc.type = ParameterType.PARAMETER_BOOL
        elif isinstance(default, int):
            desc.type = ParameterType.PARAMETER_INTEGER
            if bounds is not None:
                desc.integer_range = [IntegerRange(from_value=int(bounds[0]),
                                                   to_value=int(bounds[1]), step=1)]
        else:
            desc.type = ParameterType.PARAMETER_DOUBLE
            if bounds is not None:
                desc.floating_point_range = [FloatingPointRange(
                    from_value=bounds[0], to_value=bounds[1], step=0.0)]
        try:
            node.declare_parameter(name, default, desc)
        except ParameterException as err:
            raise ParameterError(parameter_error_text(name, err)) from err


def run_node(name: str, make_node: Callable[[], Node], serve: Callable[[Node], None],
             args: Optional[list[str]] = None) -> int:
    """
    Run a node's console script: init, build, serve, shut down; return the exit status.

    A malformed ``--ros-args`` (rclpy's RCLError) or a :class:`TractorPitchError` (bad
    parameters) is one line on stderr and :data:`EXIT_USAGE`; Ctrl-C or an external
    shutdown ends ``serve`` quietly with status 0.
    """
    try:
        rclpy.init(args=args)
    except RuntimeError as err:
        print(f'{name}: error: {str(err).split(", at ")[0]}', file=sys.stderr)
        return EXIT_USAGE
    node = None
    try:
        node = make_node()
        serve(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except TractorPitchError as err:
        print(f'{name}: error: {err}', file=sys.stderr)
        return EXIT_USAGE
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
