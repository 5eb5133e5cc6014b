"""
One measurement model per input role, and the registry of the roles the estimator reads.

Each module holds one input's model (:class:`~.base.InputModel`): its sample type, its checks,
its rows as a function of the prior state and of the sample's age, and its staleness limit.
:data:`INPUT_MODELS` lists them in :data:`ROLE_ORDER`, the order in which samples with equal
stamps are assimilated; :mod:`~.pseudo` holds the model relations applied at every update.
A new input is a model module here, one entry in :data:`INPUT_MODELS` and its topic in
:mod:`tractor_pitch_ros.bag.contract`.
"""

from __future__ import annotations

from tractor_pitch_ros.core.models.base import InputModel
from tractor_pitch_ros.core.models.brake_torque import BrakeTorqueModel
from tractor_pitch_ros.core.models.ground_speed import GroundSpeedModel
from tractor_pitch_ros.core.models.imu import ImuModel
from tractor_pitch_ros.core.models.suspension_force import SuspensionForceModel
from tractor_pitch_ros.core.models.wheel_slip import WheelSlipModel
from tractor_pitch_ros.core.models.wheel_torque import WheelTorqueModel

INPUT_MODELS: tuple[type[InputModel], ...] = (
    WheelTorqueModel, BrakeTorqueModel, WheelSlipModel, GroundSpeedModel, SuspensionForceModel,
    ImuModel)
"""The input models, in the order samples with equal stamps are assimilated (IMU last)."""

ROLE_ORDER: tuple[str, ...] = tuple(model.role for model in INPUT_MODELS)
"""Input roles; buffered samples with equal stamps are assimilated in this order."""

__all__ = ['INPUT_MODELS', 'ROLE_ORDER', 'InputModel']
