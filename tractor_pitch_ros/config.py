"""
ROS 2 parameter YAML files: the shipped paper tractor and user configs.

The same file serves the nodes (``--ros-args --params-file``) and the CLIs (``--config``).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.params import TractorParams

PAPER_TRACTOR_YAML = 'paper_tractor.yaml'

# libyaml's safe loader when PyYAML has it (10x faster: 2 instead of 25 ms a file here).
_SAFE_LOADER = getattr(yaml, 'CSafeLoader', yaml.SafeLoader)


def load_ros_parameters(path: str | Path) -> dict[str, Any]:
    """Read a ROS 2 parameter YAML file and merge the ``ros__parameters`` of every section."""
    path = Path(path)
    try:
        document = yaml.load(path.read_text(encoding='utf-8'), Loader=_SAFE_LOADER)
    except OSError as err:
        raise ParameterError(f'cannot read parameter file {path}: {err.strerror}') from err
    except yaml.YAMLError as err:
        raise ParameterError(f'parameter file {path} is not valid YAML: {err}') from err
    if not isinstance(document, dict):
        raise ParameterError(f'parameter file {path} must map node names to ros__parameters')
    merged: dict[str, Any] = {}
    for section, body in document.items():
        if not isinstance(body, dict) or not isinstance(body.get('ros__parameters'), dict):
            raise ParameterError(f'parameter file {path}: section {section!r} has no '
                                 f'ros__parameters mapping')
        merged.update(body['ros__parameters'])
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

    Keys that are not vehicle parameters (filter settings, topic names) are left for their
    owners, so one file configures the estimator node and the CLIs alike.
    """
    values = load_ros_parameters(shipped_config_path() if path is None else path)
    return TractorParams.from_mapping(values, strict=False)
