"""
Message builders of the estimator node: numeric output, RViz markers, diagnostics values.

The numeric output is a ``sensor_msgs/JointState`` used as the stamped, name-indexed array of
common_interfaces (as the input contract uses it for slip): ``name[i]`` names a quantity,
``position[i]`` is its value, ``velocity`` and ``effort`` are empty (not carried). The names
are the CSV column names of ``tractor-pitch analyze`` (``bf_share``, ...) plus the forces
and moments, each followed by its ``_std`` entry, all in SI units on the wire (REP-103): an
angle the CSV carries in degrees (``gamma_deg``, ``pitch_deg``) is here in radians, named
``*_rad``. An undefined quantity (alpha and gamma before braking, paper Fig. 10) is NaN.
The controller's feedforward is also a ``geometry_msgs/WrenchStamped`` on
``pitch_feedforward`` (:class:`FeedforwardOutput`). The field-by-field table is in
``docs/node.md``.
"""

from __future__ import annotations

import math
import operator
import struct
from typing import Any, Iterable

from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from sensor_msgs.msg import JointState
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from tractor_pitch_ros.core.outputs import CSV_COLUMNS, EXTRA_COLUMNS
from tractor_pitch_ros.core.params import TractorParams

OUTPUT_TOPIC = 'pitch_estimate'
"""Numeric output (relative, remappable)."""
MARKER_TOPIC = 'pitch_markers'
"""RViz markers (relative, remappable)."""
FEEDFORWARD_TOPIC = 'pitch_feedforward'
"""The controller's feedforward, a WrenchStamped in the front axle frame (relative)."""
DIAGNOSTICS_TOPIC = '/diagnostics'
"""Diagnostics, absolute as the diagnostics aggregator expects."""


def wire_name(column: str) -> str:
    """Return the message name of a CSV column: ``*_deg(_std)`` becomes ``*_rad(_std)``."""
    for deg, rad in (('_deg', '_rad'), ('_deg_std', '_rad_std')):
        if column.endswith(deg):
            return column[:-len(deg)] + rad
    return column


def csv_name(name: str) -> tuple[str, float]:
    """Invert :func:`wire_name`: the CSV column of a message name and its factor to it."""
    for rad, deg in (('_rad', '_deg'), ('_rad_std', '_deg_std')):
        if name.endswith(rad):
            return name[:-len(rad)] + deg, 180.0 / math.pi
    return name, 1.0


VALUE_FIELDS: tuple[tuple[str, str], ...] = tuple(
    (wire_name(column), attribute) for column, attribute in
    tuple((column, column) for column in CSV_COLUMNS[1:]) + tuple(EXTRA_COLUMNS.items()))
"""(message name, ``Estimate`` attribute) of each quantity: the names are the CSV columns of
``tractor-pitch analyze`` (the shared columns, then the estimator's extra ones, forces named
as in ``truth.csv``), angles in radians as ``*_rad``; each is followed by ``<name>_std``."""

STATUS_FIELDS: tuple[str, ...] = ('alpha_defined', 'regime')
"""Status entries: ``alpha_defined`` 1/0; ``regime`` +1 braking, -1 traction, 0 coasting."""

REGIME_CODES = {'braking': 1.0, 'traction': -1.0, 'coasting': 0.0}

OUTPUT_NAMES: tuple[str, ...] = tuple(
    n for name, _ in VALUE_FIELDS for n in (name, f'{name}_std')) + STATUS_FIELDS
"""The ``name`` array of every numeric output message, in this fixed order."""


_ATTRIBUTES = tuple(a for _, attribute in VALUE_FIELDS for a in (attribute, f'{attribute}_std'))
_VALUES = operator.attrgetter(*_ATTRIBUTES)
_DEGREE_SLOTS = tuple(i for i, a in enumerate(_ATTRIBUTES) if a.endswith(('_deg', '_deg_std')))
"""Positions of the values the ``Estimate`` holds in degrees (sent in radians)."""
_RAD_PER_DEG = math.pi / 180.0


def _si_values(estimate: Any) -> list[float]:
    """Return the values of :data:`VALUE_FIELDS` and their std, angles in radians."""
    values = list(_VALUES(estimate))
    for i in _DEGREE_SLOTS:
        values[i] *= _RAD_PER_DEG
    return values


def estimate_values(estimate: Any) -> list[float]:
    """
    Build the ``position`` array for :data:`OUTPUT_NAMES` from an ``Estimate``.

    The estimate's quantities are floats, NaN where undefined (one C-level attribute fetch:
    this runs at the IMU rate).
    """
    values = _si_values(estimate)
    values.append(1.0 if estimate.alpha_defined else 0.0)
    values.append(REGIME_CODES.get(estimate.regime, math.nan))
    return values


def stamp_from_seconds(stamp_s: float) -> Time:
    """Convert float seconds to a ``builtin_interfaces/Time``, rounded to the nanosecond."""
    total_ns = int(round(stamp_s * 1e9))
    return Time(sec=total_ns // 1_000_000_000, nanosec=total_ns % 1_000_000_000)


class NumericOutput:
    """
    Builder of the controller output as the serialised (CDR) ``JointState`` ``publish`` takes.

    At the IMU rate, rclpy's conversion of a ``JointState`` message costs more than the rest
    of the output: it checks the 36 floats in Python and converts the 36 names to C strings
    for every message. Only the stamp and the values change, so the bytes before the
    values (frame id, names, counts, alignment) are laid out once, and each output is one
    ``struct`` pack. The layout is rclpy's own (``serialize_message``, whose padding bytes
    are left uninitialised; here they are zero), and the bytes deserialise to the same
    message (tested), so a subscriber cannot tell the difference.
    """

    def __init__(self, frame_id: str) -> None:
        # Little-endian CDR (XCDR1): a 4-byte encapsulation header, then the payload, in
        # which each primitive is aligned to its size, counted from the payload's start.
        payload = bytearray(8)  # header.stamp: int32 sec, uint32 nanosec

        def align(size: int) -> None:
            payload.extend(bytes(-len(payload) % size))

        def string(text: str) -> None:
            raw = text.encode()
            align(4)
            payload.extend(struct.pack('<I', len(raw) + 1) + raw + b'\0')

        string(frame_id)
        align(4)
        payload.extend(struct.pack('<I', len(OUTPUT_NAMES)))
        for name in OUTPUT_NAMES:
            string(name)
        align(4)
        payload.extend(struct.pack('<I', len(OUTPUT_NAMES)))  # position count
        align(8)
        self._fixed = bytes(payload[8:])
        # Then the values, and the (empty) velocity and effort counts.
        self._cdr = struct.Struct(f'<4siI{len(self._fixed)}s{len(OUTPUT_NAMES)}dII')

    def __call__(self, estimate: Any, stamp: Time) -> bytes:
        """Serialise ``estimate``, stamped with the input time ``stamp``."""
        return self._cdr.pack(b'\x00\x01\x00\x00', stamp.sec, stamp.nanosec, self._fixed,
                              *_si_values(estimate), 1.0 if estimate.alpha_defined else 0.0,
                              REGIME_CODES.get(estimate.regime, math.nan), 0, 0)


def values_by_name(msg: JointState) -> dict[str, float]:
    """Invert :class:`NumericOutput` for consumers: quantity name -> value."""
    return dict(zip(msg.name, msg.position))


class FeedforwardOutput:
    """
    Builder of ``pitch_feedforward``, a serialised (CDR) ``geometry_msgs/WrenchStamped``.

    In the front axle frame ``frame_id`` (x forward, z up, REP-103): ``wrench.force.z`` is
    the front force that holds the body level, N (positive lifts the body's front: Q / l
    plus the tyres' part, ``Estimate.level_front_force_n``); ``wrench.torque.y`` is the
    pitch moment Q about the rear axle O, N m (positive about +y, nose down, Eq. 25); the
    other components are 0. As :class:`NumericOutput`, the bytes before the values are laid
    out once; they deserialise to the same message (tested).
    """

    def __init__(self, frame_id: str) -> None:
        raw = frame_id.encode()
        payload = bytearray(8)  # header.stamp
        payload.extend(struct.pack('<I', len(raw) + 1) + raw + b'\0')
        payload.extend(bytes(-len(payload) % 8))  # the Vector3 doubles align to 8
        self._fixed = bytes(payload[8:])
        self._cdr = struct.Struct(f'<4siI{len(self._fixed)}s6d')

    def __call__(self, estimate: Any, stamp: Time) -> bytes:
        """Serialise the feedforward of ``estimate``, stamped with the input time."""
        return self._cdr.pack(b'\x00\x01\x00\x00', stamp.sec, stamp.nanosec, self._fixed,
                              0.0, 0.0, estimate.level_front_force_n,
                              0.0, estimate.pitch_moment_nm, 0.0)


# --- RViz markers ---------------------------------------------------------------------------

MARKER_NS = 'pitch_estimator'
LINE_ID, POLE_ID, POLE_100_ID, BODY_ID, BODY_REST_ID, LABEL_ID = range(6)


def _color(r: float, g: float, b: float, a: float = 1.0) -> ColorRGBA:
    return ColorRGBA(r=r, g=g, b=b, a=a)


def _marker(kind: int, marker_id: int, stamp: Time, frame_id: str) -> Marker:
    marker = Marker()
    marker.header.stamp = stamp
    marker.header.frame_id = frame_id
    marker.ns = MARKER_NS
    marker.id = marker_id
    marker.type = kind
    marker.action = Marker.ADD
    marker.pose.orientation.w = 1.0
    return marker


def _delete(marker_id: int, stamp: Time, frame_id: str) -> Marker:
    marker = _marker(Marker.CUBE, marker_id, stamp, frame_id)
    marker.action = Marker.DELETE
    return marker


def _finite(*values: Any) -> bool:
    return all(v is not None and math.isfinite(v) for v in values)


def _rotate(x: float, z: float, phi: float) -> tuple[float, float]:
    """Rotation about +y by phi (REP-103: positive takes +x towards -z, nose down)."""
    return x * math.cos(phi) + z * math.sin(phi), -x * math.sin(phi) + z * math.cos(phi)


def _body_outline(params: TractorParams) -> list[tuple[float, float]]:
    """Side view of the body about O: rear axle to front axle, up to twice the CG height."""
    r_r = params.rear_wheel_radius_m
    l_w = params.wheelbase_m
    top = 2.0 * params.body().cg_height_m - r_r
    bottom = params.front_wheel_radius_m - r_r
    return [(-0.2, bottom), (l_w + 0.2, bottom), (l_w + 0.2, top), (-0.2, top), (-0.2, bottom)]


def markers(params: TractorParams, estimate: Any, stamp: Time, frame_id: str,
            pitch_scale: float) -> MarkerArray:
    """
    Draw the 100 % line, the actual pole and the predicted body attitude, side view.

    ``frame_id`` is the vehicle frame with its origin at the rear axle centre O (the paper's
    pitch pole, Fig. 1), x forward, z up: the ground is at z = -R_r, the front wheel centre at
    (l, R_f - R_r). The 100 % line passes h_0 above the front contact point and rises towards
    the rear at gamma (Eq. 27); the actual pole A sits l_sf behind the front wheel centre at
    height h_sf. The body outline is rotated by the predicted pitch times ``pitch_scale``
    (a fraction of a degree is invisible at scale 1), about O; its rest position is grey.
    """
    r_r = params.rear_wheel_radius_m
    x_front = params.wheelbase_m
    l_sf = params.pole_distance_m
    out = MarkerArray()

    gamma_deg, h0_m = estimate.gamma_deg, estimate.h0_m
    if _finite(gamma_deg, h0_m):
        line = _marker(Marker.LINE_STRIP, LINE_ID, stamp, frame_id)
        line.scale.x = 0.02
        line.color = _color(0.1, 0.8, 0.1)
        gamma = math.radians(gamma_deg)
        length = 3.0 * l_sf
        start = (x_front, h0_m - r_r)
        end = (x_front - length * math.cos(gamma), h0_m - r_r + length * math.sin(gamma))
        line.points = [Point(x=start[0], z=start[1]), Point(x=end[0], z=end[1])]
        out.markers.append(line)
    else:
        out.markers.append(_delete(LINE_ID, stamp, frame_id))

    pole = _marker(Marker.SPHERE, POLE_ID, stamp, frame_id)
    pole.pose.position.x = x_front - l_sf
    pole.pose.position.z = params.pole_height_m - r_r
    pole.scale.x = pole.scale.y = pole.scale.z = 0.06
    pole.color = _color(0.2, 0.4, 1.0)
    out.markers.append(pole)

    if _finite(estimate.hsf_100_m):
        pole_100 = _marker(Marker.SPHERE, POLE_100_ID, stamp, frame_id)
        pole_100.pose.position.x = x_front - l_sf
        pole_100.pose.position.z = estimate.hsf_100_m - r_r
        pole_100.scale.x = pole_100.scale.y = pole_100.scale.z = 0.04
        pole_100.color = _color(0.1, 0.8, 0.1)
        out.markers.append(pole_100)
    else:
        out.markers.append(_delete(POLE_100_ID, stamp, frame_id))

    outline = _body_outline(params)
    rest = _marker(Marker.LINE_STRIP, BODY_REST_ID, stamp, frame_id)
    rest.scale.x = 0.01
    rest.color = _color(0.6, 0.6, 0.6, 0.8)
    rest.points = [Point(x=x, z=z) for x, z in outline]
    out.markers.append(rest)

    pitch_deg = estimate.pitch_pred_deg
    if _finite(pitch_deg):
        phi = math.radians(pitch_deg) * pitch_scale
        body = _marker(Marker.LINE_STRIP, BODY_ID, stamp, frame_id)
        body.scale.x = 0.025
        body.color = _color(1.0, 0.5, 0.0)
        body.points = [Point(x=px, z=pz) for px, pz in (_rotate(x, z, phi) for x, z in outline)]
        out.markers.append(body)
    else:
        out.markers.append(_delete(BODY_ID, stamp, frame_id))

    label = _marker(Marker.TEXT_VIEW_FACING, LABEL_ID, stamp, frame_id)
    label.pose.position.x = 0.5 * x_front
    label.pose.position.z = 2.0 * params.body().cg_height_m - r_r + 0.3
    label.scale.z = 0.08
    label.color = _color(1.0, 1.0, 1.0)
    label.text = label_text(estimate, pitch_scale)
    out.markers.append(label)
    return out


def _fmt(value: Any, spec: str) -> str:
    return 'undefined' if value is None or math.isnan(value) else format(value, spec)


def label_text(estimate: Any, pitch_scale: float) -> str:
    """One-glance text of the estimate for the RViz label."""
    return (f'front share {_fmt(estimate.bf_share, ".3f")}  alpha {_fmt(estimate.alpha, ".2f")}'
            f'  gamma {_fmt(estimate.gamma_deg, ".1f")} deg\n'
            f'h_sf 100 % {_fmt(estimate.hsf_100_m, ".3f")} m  anti-dive '
            f'{_fmt(estimate.anti_dive_pct, ".0f")} %  pitch '
            f'{_fmt(estimate.pitch_pred_deg, ".3f")} deg (drawn x{pitch_scale:g})')


def flatten(prefix: str, value: Any) -> Iterable[tuple[str, str]]:
    """Key/value strings of a (nested) health record for ``diagnostic_msgs/KeyValue``."""
    if hasattr(value, '__dataclass_fields__'):
        value = {name: getattr(value, name) for name in value.__dataclass_fields__}
    if isinstance(value, dict):
        for key, item in value.items():
            yield from flatten(f'{prefix}.{key}' if prefix else str(key), item)
    elif isinstance(value, (list, tuple, frozenset, set)):
        items = sorted(value, key=str) if isinstance(value, (set, frozenset)) else list(value)
        if all(isinstance(v, (str, int, float)) for v in items):
            yield prefix, ', '.join(str(v) for v in items)
        else:
            for i, item in enumerate(items):
                yield from flatten(f'{prefix}.{i}', item)
    elif isinstance(value, float):
        yield prefix, f'{value:.6g}'
    else:
        yield prefix, str(value)
