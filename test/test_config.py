"""
Parameter files read as rcl reads them, and keys no node of the suite declares refused.

The scalar table gives the type and value rcl's parser gives each plain scalar; one test
checks the table against rcl itself (an rclpy context given the file with ``--params-file``),
another the C-library rules (strtoll, strtod) against this machine's libc.
"""

import ctypes
import ctypes.util
import math
import re
import subprocess
import sys

import numpy as np
import pytest

from tractor_pitch_ros.config import (
    load_params, load_ros_parameters, rcl_scalar, read_parameter_file, shipped_config_path)
from tractor_pitch_ros.core.errors import ParameterError

INF, NAN = math.inf, math.nan

# (YAML text after "key: ", the type rcl gives, its value)
SCALARS = [
    ('2.5e3', float, 2500.0), ('1e5', float, 1e5), ('1E5', float, 1e5), ('.5', float, 0.5),
    ('-.5', float, -0.5), ('+.5', float, 0.5), ('1.', float, 1.0), ('2500.0', float, 2500.0),
    ('08', float, 8.0), ('0x1p3', float, 8.0), ('9223372036854775808', float, 2.0 ** 63),
    ('.inf', float, INF), ('-.Inf', float, -INF), ('+.INF', float, INF), ('inf', float, INF),
    ('Infinity', float, INF), ('.nan', float, NAN), ('nan', float, NAN),
    ('2500', int, 2500), ('+1', int, 1), ('-7', int, -7), ('017', int, 15), ('0x1F', int, 31),
    ('-0x10', int, -16), ('-9223372036854775808', int, -2 ** 63),
    ('true', bool, True), ('True', bool, True), ('yes', bool, True), ('Y', bool, True),
    ('ON', bool, True), ('false', bool, False), ('no', bool, False), ('n', bool, False),
    ('Off', bool, False),
    ('1e400', str, '1e400'), ('1e-400', str, '1e-400'), ('1_000', str, '1_000'),
    ('0o17', str, '0o17'), ('0b11', str, '0b11'), ('-.nan', str, '-.nan'), ('.', str, '.'),
    ('~', str, '~'), ('null', str, 'null'), ('2024-01-01', str, '2024-01-01'),
    ('1:30', str, '1:30'), ("'2.5e3'", str, '2.5e3'), ('"1"', str, '1'),
    ('!!str 12', str, '12'), ('!!float 1', int, 1), ('hub', str, 'hub'),
    ('[1, 2]', list, [1, 2]), ('[1.5, .5]', list, [1.5, 0.5]), ('[a, "1"]', list, ['a', '1']),
    ('[yes, off]', list, [True, False]), ('[]', type(None), None),
]
"""Checked against rcl in :func:`test_the_table_is_what_rcl_gives`."""


def write(tmp_path, body, name='params.yaml'):
    path = tmp_path / name
    path.write_text(body)
    return path


def one_file(tmp_path):
    lines = [f'    k{i}: {text}' for i, (text, _, _) in enumerate(SCALARS)]
    return write(tmp_path, '/**:\n  ros__parameters:\n' + '\n'.join(lines) + '\n')


def same(value, expected):
    if isinstance(expected, float) and math.isnan(expected):
        return isinstance(value, float) and math.isnan(value)
    return type(value) is type(expected) and value == expected


@pytest.mark.parametrize('text, kind, value', SCALARS)
def test_each_scalar_reads_as_rcl_reads_it(tmp_path, text, kind, value):
    path = write(tmp_path, f'/**:\n  ros__parameters:\n    v: {text}\n')
    [section] = read_parameter_file(path)
    got = section.values['v']
    assert type(got) is kind
    assert same(got, value), got


@pytest.mark.ros
def test_the_table_is_what_rcl_gives(tmp_path):
    rclpy = pytest.importorskip('rclpy')
    from rclpy.node import Node
    path = one_file(tmp_path)
    context = rclpy.Context()
    rclpy.init(context=context, args=['--ros-args', '--params-file', str(path)])
    try:
        node = Node('rcl_oracle', context=context)
        # What rcl parsed for this node (automatic declaration refuses the unset [] entry).
        overrides = node._parameter_overrides
        [section] = read_parameter_file(path)
        for i, (text, _, _) in enumerate(SCALARS):
            rcl_value = overrides[f'k{i}'].value
            rcl_value = list(rcl_value) if isinstance(rcl_value, (list, tuple)) or hasattr(
                rcl_value, 'tolist') else rcl_value
            assert same(section.values[f'k{i}'], rcl_value), (text, rcl_value)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def _libc():
    libc = ctypes.CDLL(ctypes.util.find_library('c'), use_errno=True)
    libc.strtod.restype = ctypes.c_double
    libc.strtod.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p)]
    libc.strtoll.restype = ctypes.c_longlong
    libc.strtoll.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p), ctypes.c_int]
    return libc


def c_value(libc, text):
    """Return what rcl's get_value makes of a plain scalar, with this machine's libc."""
    raw = text.encode()
    for parse in (lambda end: libc.strtoll(raw, end, 0), lambda end: libc.strtod(raw, end)):
        end = ctypes.c_char_p()
        ctypes.set_errno(0)
        value = parse(ctypes.byref(end))
        if ctypes.get_errno() == 0 and raw and end.value == b'':
            return value
    return text


def test_the_number_rules_agree_with_the_c_library_on_random_text():
    libc = _libc()
    rng = np.random.default_rng(11)
    alphabet = list('0123456789.eE+-xXpPabcfinINFNA_ ')
    texts = [''.join(rng.choice(alphabet, size=rng.integers(1, 7))) for _ in range(5000)]
    texts += ['4.9406564584124654e-324', '2.2250738585072014e-308', '1e-310', '0x1p-1080',
              '0x1p2000', '0x.8', '1.8e308', '-0', '00', '0e-999', 'NAN(abc)', 'infin']
    for text in texts:
        if text.lower().strip() in ('y', 'n', 'yes', 'no', 'on', 'off', 'true', 'false') or \
                text.lstrip('+-') in ('.inf', '.Inf', '.INF', '.nan', '.NaN', '.NAN'):
            continue  # the words rcl reads before the C library
        assert same(rcl_scalar(text), c_value(libc, text)), text


def test_nested_maps_give_dotted_names_and_a_repeated_key_keeps_its_last_value(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    a:\n      b: 1\n      c: {d: x}\n'
                 '    e: 1\n    e: 2.5e3\n')
    [section] = read_parameter_file(path)
    assert section.values == {'a.b': 1, 'a.c.d': 'x', 'e': 2500.0}


@pytest.mark.parametrize('body, message', [
    ('/**:\n  ros__parameters:\n    v: &x 1\n    w: *x\n', 'line 4: aliases'),
    ('/**:\n  ros__parameters:\n    v:\n', r'line 3: /\*\*/ros__parameters/v: no value'),
    ('/**:\n  ros__parameters:\n    v: [1, 2.0]\n',
     "a sequence of integer values holds the double '2.0'"),
    ('/**:\n  ros__parameters:\n    v: [[1]]\n', 'a value is a scalar or a sequence of scalars'),
    ('ros__parameters:\n  v: 1\n', 'no node name before ros__parameters'),
    ('- a list\n', 'must map node names to ros__parameters'),
    ('node:\n  other: 1\n', 'node/other: expected a mapping with ros__parameters'),
    ('[1, 2\n', 'is not valid YAML'),
])
def test_what_rcl_refuses_is_one_line_naming_the_file_and_line(tmp_path, body, message):
    path = write(tmp_path, body)
    with pytest.raises(ParameterError, match=message) as info:
        read_parameter_file(path)
    assert str(path) in str(info.value) and '\n' not in str(info.value)


@pytest.mark.parametrize('body, message', [
    ('/**:\n  ros__parameters:\n    mas_kg: 4000.0\n',
     '/**/ros__parameters/mas_kg: unknown parameter; did you mean mass_kg?'),
    ('pitch_estimator:\n  ros__parameters:\n    rate: 2.0\n',
     'pitch_estimator/ros__parameters/rate: unknown parameter; bag_replay declares it, '
     'pitch_estimator does not'),
    ('/**:\n  ros__parameters:\n    zzzz: 1\n',
     '/**/ros__parameters/zzzz: unknown parameter: no node of the suite declares it'),
    ('/**:\n  ros__parameters:\n    accel_noise_m_s: 1.0\n',
     '/**/ros__parameters/accel_noise_m_s: unknown parameter; did you mean accel_noise_m_s2?'),
    ('pitch_estimater:\n  ros__parameters:\n    mass_kg: 2.5e3\n',
     'pitch_estimater: no node of the suite has this name (they are pitch_estimator, '
     'bag_replay, tractor_sim, suspension_controller, or /** for all); did you mean '
     'pitch_estimator?'),
])
def test_a_key_no_node_of_the_suite_declares_is_refused_with_the_closest_name(
        tmp_path, body, message):
    path = write(tmp_path, body)
    with pytest.raises(ParameterError, match=re.escape(f'{path}: {message}')):
        load_ros_parameters(path)


def test_a_section_of_a_node_outside_the_suite_is_skipped(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    mass_kg: 2.5e3\n'
                 'robot_state_publisher:\n  ros__parameters:\n    publish_frequency: 50.0\n')
    assert load_ros_parameters(path) == {'mass_kg': 2500.0}


def test_every_node_of_the_suite_reads_its_sections_of_one_file(tmp_path):
    path = write(tmp_path, '/**:\n  ros__parameters:\n    mass_kg: 2.5e3\n    use_sim_time: true\n'
                 '/tractor/pitch_estimator:\n  ros__parameters:\n    mass_kg: 3e3\n'
                 '    accel_noise_m_s2: 1e-1\n    frame_id: base_link\n'
                 'bag_replay:\n  ros__parameters:\n    rate: 2.0\n    topics: [/imu]\n')
    values = load_ros_parameters(path)
    assert values == {'mass_kg': 3000.0, 'use_sim_time': True, 'accel_noise_m_s2': 0.1,
                      'frame_id': 'base_link'}
    assert load_ros_parameters(path, 'bag_replay') == {
        'mass_kg': 2500.0, 'use_sim_time': True, 'rate': 2.0, 'topics': ['/imu']}
    assert load_params(path).mass_kg == 3000.0


def test_the_shipped_config_passes_the_check():
    assert load_params(shipped_config_path()).mass_kg == 2500.0


@pytest.mark.parametrize('argv', [
    ['line'], ['simulate', '--out', 'OUT'], ['analyze', 'BAG', '--out', 'OUT/x.csv']])
def test_every_cli_refuses_a_typo_in_one_line_with_status_2(tmp_path, argv):
    write(tmp_path, '/**:\n  ros__parameters:\n    mas_kg: 4000.0\n', 'config.yaml')
    argv = [a.replace('OUT', str(tmp_path / 'out')).replace('BAG', str(tmp_path))
            for a in argv]
    result = subprocess.run([sys.executable, '-m', 'tractor_pitch_ros.cli', *argv,
                             '--config', 'config.yaml'], cwd=tmp_path, capture_output=True,
                            text=True, check=False)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [
        f'tractor-pitch {argv[0]}: error: config.yaml: /**/ros__parameters/mas_kg: unknown '
        f'parameter; did you mean mass_kg?']
    assert not (tmp_path / 'out').exists()


def test_a_cli_takes_the_doubles_rcl_takes(tmp_path, capsys):
    from tractor_pitch_ros.cli import main
    path = write(tmp_path, '/**:\n  ros__parameters:\n    mass_kg: 2.5e3\n'
                 '    driveline: 4x2\n    pole_height_m: .45\n')
    assert main(['line', '--config', str(path), '--json']) == 0
    assert '"hsf_m": 0.45' in capsys.readouterr().out
