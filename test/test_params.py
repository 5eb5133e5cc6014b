"""Vehicle parameters: validation names the field, the value and the allowed range."""

import dataclasses

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params, load_ros_parameters, shipped_config_path
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import FIELD_NAMES, TractorParams

PAPER = load_params()


def test_the_shipped_config_is_the_papers_table_1():
    assert PAPER.mass_kg == 2500.0
    assert PAPER.wheelbase_m == 2.08
    np.testing.assert_allclose(PAPER.front_hub_ratio, 13 / 63)
    np.testing.assert_allclose(PAPER.rear_hub_ratio, 12 / 81)
    assert PAPER.front_suspension_stiffness_n_m == 2 * 50000.0


def test_the_shipped_config_sets_every_vehicle_parameter():
    assert set(load_ros_parameters(shipped_config_path())) == set(FIELD_NAMES)


def test_the_dataclass_defaults_are_the_shipped_config():
    np.testing.assert_allclose(
        [getattr(TractorParams(), n) for n in FIELD_NAMES if isinstance(getattr(PAPER, n), float)],
        [getattr(PAPER, n) for n in FIELD_NAMES if isinstance(getattr(PAPER, n), float)],
        rtol=1e-9)


@pytest.mark.parametrize('field, value, message', [
    ('mass_kg', -1.0, r'mass_kg = -1.0 kg is out of range: allowed \(0, 1e\+06\] kg'),
    ('pole_distance_m', 0.0, r'pole_distance_m = 0.0 m is out of range'),
    ('cg_to_front_axle_m', 2.5, r'cg_to_front_axle_m = 2.5 m puts the centre of gravity '
                                r'outside the wheelbase'),
    ('front_hub_ratio', 1.5, r'front_hub_ratio = 1.5 is out of range: allowed \(0, 1\]'),
    ('driveline', '6x6', r"driveline = '6x6' is not allowed: choose one of 4x4, 4x2"),
    ('cg_height_m', float('nan'), r'cg_height_m = nan m is out of range'),
    ('mass_kg', True, r'mass_kg must be a number'),
])
def test_invalid_values_name_the_field_value_and_range(field, value, message):
    with pytest.raises(ParameterError, match=message):
        PAPER.replace(**{field: value})


def test_an_implement_that_moves_the_cg_out_of_the_wheelbase_is_refused():
    with pytest.raises(ParameterError, match='implement_mass_kg = 9000.0 kg at implement_x_m'):
        PAPER.replace(implement_mass_kg=9000.0, implement_x_m=-3.0)


def test_unknown_keys_are_refused_in_strict_mode():
    with pytest.raises(ParameterError, match='unknown vehicle parameter'):
        TractorParams.from_mapping({'mass_kgg': 1.0})


def test_yaml_values_are_coerced_and_checked(tmp_path):
    path = tmp_path / 'tractor.yaml'
    path.write_text('/**:\n  ros__parameters:\n    mass_kg: 3000\n    driveline: 4x2\n'
                    '    frame_id: base_link\n')
    params = load_params(path)
    assert params.mass_kg == 3000.0 and isinstance(params.mass_kg, float)
    path.write_text('/**:\n  ros__parameters:\n    mass_kg: heavy\n')
    with pytest.raises(ParameterError, match="mass_kg must be a number in kg, got 'heavy'"):
        load_params(path)


@pytest.mark.parametrize('text, message', [
    ('[1, 2', 'is not valid YAML'),
    ('- a list', 'must map node names'),
    ('node:\n  other: 1\n', 'node/other: expected a mapping with ros__parameters'),
])
def test_broken_parameter_files_give_a_clear_error(tmp_path, text, message):
    path = tmp_path / 'bad.yaml'
    path.write_text(text)
    with pytest.raises(ParameterError, match=message):
        load_params(path)


def test_params_are_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PAPER.mass_kg = 1.0  # type: ignore[misc]
