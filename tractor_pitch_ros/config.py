"""
ROS 2 parameter YAML files, read as rcl reads them: the shipped paper tractor and user configs.

The same file serves the nodes (``--ros-args --params-file``) and the CLIs (``--config``), so
the CLIs read it with the rules of rcl's parser (``rcl_yaml_param_parser``, ``get_value`` in
``parse.c``), not PyYAML's: a file means the same to both. For each plain scalar, in order:

- tagged ``!!str``, or single- or double-quoted: a string;
- ``true``/``True``/``TRUE``, ``yes``/``Yes``/``YES``, ``y``/``Y``, ``on``/``On``/``ON`` (and
  the ``false``/``no``/``n``/``off`` spellings): a bool;
- all of it an integer for C's ``strtoll(value, 0)`` within int64: an integer (so ``017`` is
  octal 15 and ``0x1F`` is 31);
- one of ``.nan .NaN .NAN``, ``[+-].inf .Inf .INF``, or all of it a double for C's ``strtod``
  without overflow or underflow (``2.5e3``, ``1e5``, ``.5``, ``-.5``, ``1.``, ``inf``,
  ``nan``, ``08``, hex floats): a double;
- anything else a string (``1_000``, ``0o17``, ``~``, ``null``, ``1e400``).

Other tags are ignored (``!!float 1`` is the integer 1). A sequence is an array of scalars of
one type; nested mappings under ``ros__parameters`` give dotted names (``a: {b: 1}`` is
``a.b``); a key given twice keeps its last value; aliases, empty plain values and sequences
mixing types are errors, as in rcl. rcl leaves a parameter given an empty sequence or mapping
unset: here its value is ``None``. rcl flattens nested sequences; here they are refused.

Sections (node names, ``/**``) are checked against the nodes of the suite
(:mod:`tractor_pitch_ros.node_parameters`): a key that no node the section applies to declares
is an error naming the key and the closest known name, e.g. ``config.yaml:
/**/ros__parameters/mas_kg: unknown parameter; did you mean mass_kg?``.
"""

from __future__ import annotations

import math
import re
import sys
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any, Iterator, Optional

import yaml

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import TractorParams
from tractor_pitch_ros.node_parameters import (
    ESTIMATOR_NODE, SUITE_NODES, closest, undeclared, unknown_hint)

PAPER_TRACTOR_YAML = 'paper_tractor.yaml'

PARAMS_KEY = 'ros__parameters'

# libyaml's parser when PyYAML has it (rcl parses with libyaml too).
_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)

_STR_TAG = 'tag:yaml.org,2002:str'
_QUOTED = ("'", '"')
_TRUE = frozenset('y Y yes Yes YES true True TRUE on On ON'.split())
_FALSE = frozenset('n N no No NO false False FALSE off Off OFF'.split())
_SPECIAL_DOUBLES = frozenset('.nan .NaN .NAN .inf .Inf .INF +.inf +.Inf +.INF -.inf -.Inf -.INF'
                             .split())
_C_SPACE = ' \t\n\v\f\r'
_INT64 = (-(1 << 63), (1 << 63) - 1)

# What C's strtoll(value, &end, 0) and strtod (glibc, "C" locale) read, the whole text.
_STRTOLL = re.compile(r'([+-]?)(?:0[xX]([0-9a-fA-F]+)|(0[0-7]*)|([1-9][0-9]*))')
_STRTOD_DEC = re.compile(r'[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?')
_STRTOD_HEX = re.compile(r'[+-]?0[xX](?:[0-9a-fA-F]+\.?[0-9a-fA-F]*|\.[0-9a-fA-F]+)'
                         r'(?:[pP][+-]?[0-9]+)?')
_STRTOD_WORD = re.compile(r'[+-]?(?:inf(?:inity)?|nan(?:\([0-9A-Za-z_]*\))?)', re.IGNORECASE)


def _strtoll(text: str) -> Optional[int]:
    """C's ``strtoll(text, &end, 0)`` when it reads all of ``text`` without overflow."""
    match = _STRTOLL.fullmatch(text.lstrip(_C_SPACE))
    if match is None:
        return None
    sign, hex_digits, octal, decimal = match.groups()
    if hex_digits is not None:
        value = int(hex_digits, 16)
    elif octal is not None:
        value = int(octal, 8)
    else:
        value = int(decimal)
    value = -value if sign == '-' else value
    return value if _INT64[0] <= value <= _INT64[1] else None


def _strtod(text: str) -> Optional[float]:
    """C's ``strtod`` when it reads all of ``text`` and sets no ERANGE (overflow, underflow)."""
    body = text.lstrip(_C_SPACE)
    if _STRTOD_WORD.fullmatch(body):
        value = math.nan if 'nan' in body.lower() else math.inf
        return -value if body.startswith('-') else value
    if _STRTOD_DEC.fullmatch(body):
        value = float(body)
        mantissa = re.split('[eE]', body)[0]
    elif _STRTOD_HEX.fullmatch(body):
        digits = body.lstrip('+-')[2:]
        mantissa = re.split('[pP]', digits)[0]
        try:
            value = float.fromhex(body if 'p' in digits.lower() else body + 'p0')
        except OverflowError:
            return None
    else:
        return None
    if math.isinf(value):
        return None  # overflow
    if value == 0.0:
        return None if mantissa.strip('+-.0') else value  # underflow to zero
    if abs(value) < sys.float_info.min and 'x' not in body.lower() \
            and Fraction(body) != Fraction(value):
        return None  # glibc's underflow: an inexact subnormal
    return value


def rcl_scalar(value: str, style: Optional[str] = None, tag: Optional[str] = None) -> Any:
    """
    Return the parameter value rcl gives a YAML scalar: bool, int, float or str.

    ``style`` is the scalar's YAML style (``"'"``, ``'"'``, ``'|'``, ``'>'``; plain: None or
    ``''``), ``tag`` its explicit tag. The rules are in the module docstring.
    """
    if tag == _STR_TAG or style in _QUOTED:
        return value
    if value in _TRUE:
        return True
    if value in _FALSE:
        return False
    integer = _strtoll(value)
    if integer is not None:
        return integer
    if value in _SPECIAL_DOUBLES:
        number = math.nan if 'nan' in value.lower() else math.inf
        return -number if value.startswith('-') else number
    double = _strtod(value)
    return value if double is None else double


_TYPE_NAMES = {bool: 'bool', int: 'integer', float: 'double', str: 'string'}


@dataclass(frozen=True)
class Section:
    """One node section of a parameter file: its node name and its parameters, in order."""

    name: str
    values: dict[str, Any]

    @property
    def node(self) -> str:
        """Return the node name without its namespace (``*`` or ``**`` for wildcards)."""
        return self.name.rsplit('/', 1)[-1]

    def where(self, key: str) -> str:
        """Return the path of ``key`` in the file, e.g. ``/**/ros__parameters/mass_kg``."""
        return f'{self.name}/{PARAMS_KEY}/{key}'


class _Reader:
    """Walk a parameter file's YAML events as rcl's parser does (``parse_file_events``)."""

    def __init__(self, path: Path, text: str) -> None:
        self.path = path
        self.events = iter(list(yaml.parse(text, Loader=_LOADER)))  # syntax errors first
        self.sections: dict[str, Section] = {}

    def fail(self, event: Any, problem: str) -> ParameterError:
        return ParameterError(f'{self.path}: line {event.start_mark.line + 1}: {problem}')

    def next(self) -> Any:
        event = next(self.events)
        if isinstance(event, yaml.AliasEvent):
            raise self.fail(event, 'aliases (*name) are not supported (rcl refuses them)')
        return event

    def read(self) -> list[Section]:
        for event in self.events:
            if isinstance(event, yaml.MappingStartEvent):
                self.node_level(())
            elif isinstance(event, (yaml.ScalarEvent, yaml.SequenceStartEvent,
                                    yaml.AliasEvent)):
                raise self.fail(event, 'a parameter file must map node names to '
                                f'{PARAMS_KEY} mappings')
        return list(self.sections.values())

    def keys(self) -> Iterator[tuple[Any, str]]:
        """Yield the key events of the mapping just opened, until its end."""
        while True:
            event = self.next()
            if isinstance(event, yaml.MappingEndEvent):
                return
            if not isinstance(event, yaml.ScalarEvent):
                raise self.fail(event, 'keys must be plain names')
            yield event, event.value

    def node_level(self, names: tuple[str, ...]) -> None:
        for key_event, key in self.keys():
            value = self.next()
            if key == PARAMS_KEY:
                if not names:
                    raise self.fail(key_event, f'no node name before {PARAMS_KEY}')
                name = '/'.join(names)
                if not isinstance(value, yaml.MappingStartEvent):
                    raise self.fail(value, f'{name}: {PARAMS_KEY} must be a mapping of '
                                    f'parameter names to values')
                section = self.sections.setdefault(name, Section(name, {}))
                self.params_level(section, '')
            elif isinstance(value, yaml.MappingStartEvent):
                self.node_level(names + (key,))
            else:
                raise self.fail(value, f'{"/".join(names + (key,))}: expected a mapping with '
                                f'{PARAMS_KEY} (or a node name under this namespace)')

    def params_level(self, section: Section, prefix: str) -> None:
        for _, key in self.keys():
            name = prefix + key
            event = self.next()
            if isinstance(event, yaml.MappingStartEvent):
                before = len(section.values)
                self.params_level(section, name + '.')
                if len(section.values) == before:
                    section.values[name] = None  # rcl: an empty mapping sets nothing
            elif isinstance(event, yaml.SequenceStartEvent):
                section.values[name] = self.sequence(section, name)
            else:
                section.values[name] = self.scalar(section, name, event)

    def scalar(self, section: Section, name: str, event: Any) -> Any:
        if event.value == '' and event.style not in _QUOTED and event.tag != _STR_TAG:
            raise self.fail(event, f'{section.where(name)}: no value')
        return rcl_scalar(event.value, event.style, event.tag)

    def sequence(self, section: Section, name: str) -> Optional[list[Any]]:
        items: list[Any] = []
        while True:
            event = self.next()
            if isinstance(event, yaml.SequenceEndEvent):
                return items or None  # rcl: an empty sequence sets nothing
            if not isinstance(event, yaml.ScalarEvent):
                raise self.fail(event, f'{section.where(name)}: a value is a scalar or a '
                                f'sequence of scalars')
            item = self.scalar(section, name, event)
            if items and type(item) is not type(items[0]):
                raise self.fail(event, f'{section.where(name)}: a sequence of '
                                f'{_TYPE_NAMES[type(items[0])]} values holds the '
                                f'{_TYPE_NAMES[type(item)]} {event.value!r}: rcl wants one '
                                f'type (write 1.0 among doubles, quote strings)')
            items.append(item)


def read_parameter_file(path: str | Path) -> list[Section]:
    """
    Read a ROS 2 parameter file as rcl does: its node sections, in the file's order.

    Raises :class:`ParameterError` naming the file (and line) for anything rcl refuses.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding='utf-8')
    except OSError as err:
        raise ParameterError(f'cannot read parameter file {path}: {err.strerror}') from err
    except UnicodeDecodeError as err:
        raise ParameterError(f'parameter file {path} is not UTF-8 text') from err
    try:
        return _Reader(path, text).read()
    except yaml.YAMLError as err:
        raise ParameterError(f'parameter file {path} is not valid YAML: '
                             f'{" ".join(str(err).split())}') from err


def section_nodes(section: Section) -> tuple[str, ...]:
    """Return the nodes of the suite a section applies to (every one for ``/**`` or ``*``)."""
    if section.node in ('*', '**'):
        return tuple(SUITE_NODES)
    return (section.node,) if section.node in SUITE_NODES else ()


def check_sections(path: str | Path, sections: list[Section]) -> None:
    """
    Refuse a key that no node of the suite it applies to declares.

    The error is one line naming the file, the key's path and the closest known name. A
    whole-stack parameter file carries other nodes' sections too: a section for a node
    outside the suite is skipped, unless its name is so close to a suite node's that it is
    taken for a misspelling of it (``pitch_estimater``).
    """
    for section in sections:
        nodes = section_nodes(section)
        if not nodes:
            best = closest(section.node, SUITE_NODES)
            if best:
                raise ParameterError(
                    f'{path}: {section.name}: no node of the suite has this name (they are '
                    f'{", ".join(SUITE_NODES)}, or /** for all); did you mean {best}?')
            continue
        unknown = undeclared(list(section.values), nodes)
        if unknown:
            hint = unknown_hint(unknown[0], nodes) or ': no node of the suite declares it'
            raise ParameterError(f'{path}: {section.where(unknown[0])}: unknown parameter'
                                 f'{hint}')


def load_ros_parameters(path: str | Path, node: str = ESTIMATOR_NODE) -> dict[str, Any]:
    """
    Return the parameters a parameter file gives ``node``, after checking the whole file.

    The sections that apply to ``node`` (``/**``, ``*``, its name in any namespace) are merged
    in the file's order, a later value winning, as rcl does for a node.
    """
    sections = read_parameter_file(path)
    check_sections(path, sections)
    merged: dict[str, Any] = {}
    for section in sections:
        if node in section_nodes(section):
            merged.update(section.values)
    return merged


def shipped_config_path(name: str = PAPER_TRACTOR_YAML) -> Path:
    """Path of a YAML file shipped in ``config/`` (source tree or installed share dir)."""
    source = Path(__file__).resolve().parents[1] / 'config' / name
    if source.is_file():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        share = Path(get_package_share_directory('tractor_pitch_ros'))
    except (ImportError, LookupError, ValueError) as err:
        raise ParameterError(f'shipped config {name} not found next to the sources or in '
                             f'the ament index') from err
    return share / 'config' / name


def load_params(path: str | Path | None = None) -> TractorParams:
    """
    Vehicle parameters from a ROS parameter file; ``None`` means the shipped paper tractor.

    Keys that are not vehicle parameters (filter settings, node settings) are left for their
    owners, so one file configures the estimator node and the CLIs alike.
    """
    values = load_ros_parameters(shipped_config_path() if path is None else path)
    return TractorParams.from_mapping(values, strict=False)
