"""
A new input touches three places and its test: shown with a throwaway one.

The three: its topic in the contract (``bag/contract.py``), one model module in
``core/models/`` and its line in ``INPUT_MODELS`` (``core/models/__init__.py``). An input
that drives the process model rather than measuring a state touches the scheduler too:
``front_suspension_force`` (the actuator's force in Eq. 25) is such an input, and added the
input response to ``core/vehicle.py``, its use in the prediction to ``core/estimator.py`` and
the predicted pitch's term to ``core/outputs.py``.

A drawbar load cell (``drawbar_force``, geometry_msgs/msg/WrenchStamped, ``wrench.force.x``:
the total longitudinal braking force on the tractor, N) is added here as a real input would
be, but inside the test: its sample type and measurement model (what would be one module of
``core/models/``), its topic in the contract's registry (monkeypatched here), its entry in
``INPUT_MODELS``. Nothing else changes: ``analyze``'s reader picks the topic up, decodes it
with the contract's decoder, the estimator assimilates it, the node finds its message class.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Optional

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from tractor_pitch_ros.bag import contract
from tractor_pitch_ros.cli.analyze import bag_samples
from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core import models
from tractor_pitch_ros.core.ekf import Rows
from tractor_pitch_ros.core.estimator import PitchEstimator
from tractor_pitch_ros.core.models.base import InputModel, Prior, SensorFacts
from tractor_pitch_ros.core.state import KN, X

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
FORCE_N = 12_000.0
"""The load cell's constant reading in the bag: 12 kN of braking force."""


# --- what would be core/models/drawbar_force.py ---------------------------------------------
@dataclass(frozen=True)
class DrawbarForceSample:
    """``drawbar_force``: total longitudinal braking force on the tractor, N (+ opposes motion)."""

    stamp_s: float
    force_n: float


class DrawbarForceModel(InputModel):
    """A load cell of the total braking force: measured = KN F (N), 50 N of noise."""

    role = 'drawbar_force'
    sample_type = DrawbarForceSample
    stale_setting = 'stale_brake_s'
    noise_n = 50.0

    def assimilate(self, sample: DrawbarForceSample, age_s: float, prior: Prior,
                   facts: SensorFacts, rows: Rows) -> Optional[str]:
        """One row on F (the sample's age moves it back along F')."""
        if not math.isfinite(sample.force_n):
            return 'not_finite'
        value = KN * (prior.x[X.F] - prior.x[X.Fd] * age_s)
        rows.add((X.F, X.Fd), [KN, -KN * age_s], sample.force_n - value, self.noise_n ** 2,
                 self.role)
        return None


# --- what would be its entry in bag/contract.py --------------------------------------------
def drawbar_force_sample(msg: Any, origin_ns: int = 0) -> DrawbarForceSample:
    """Decode a ``drawbar_force`` WrenchStamped."""
    return DrawbarForceSample((contract.stamp_ns(msg) - origin_ns) * 1e-9,
                              float(msg.wrench.force.x))


SPEC = contract.TopicSpec('drawbar_force', 'geometry_msgs/msg/WrenchStamped',
                          'drawbar load cell (wrench.force.x, N)', DrawbarForceSample,
                          drawbar_force_sample)


@pytest.fixture
def with_drawbar_input(monkeypatch):
    """Register the new input as its module, its registry line and its contract entry do."""
    monkeypatch.setitem(contract.INPUT_TOPICS, 'drawbar_force', SPEC)
    monkeypatch.setattr(models, 'INPUT_MODELS',
                        models.INPUT_MODELS[:-1] + (DrawbarForceModel,) + models.INPUT_MODELS[-1:])


def write_bag(path, with_load_cell: bool) -> None:
    """One second of braking: IMU at 500 Hz, the load cell at 100 Hz."""
    mass = 2500.0
    msg = TYPESTORE.types
    with Writer(path, version=8) as writer:
        imu = writer.add_connection('/imu', 'sensor_msgs/msg/Imu', typestore=TYPESTORE)
        cell = writer.add_connection('/drawbar_force', 'geometry_msgs/msg/WrenchStamped',
                                     typestore=TYPESTORE)
        for k in range(1, 501):
            ns = 1_000_000_000 + k * 2_000_000
            header = msg['std_msgs/msg/Header'](
                stamp=msg['builtin_interfaces/msg/Time'](sec=ns // 10 ** 9,
                                                         nanosec=ns % 10 ** 9),
                frame_id='base_link')
            vec = msg['geometry_msgs/msg/Vector3']
            sample = msg['sensor_msgs/msg/Imu'](
                header=header, orientation=msg['geometry_msgs/msg/Quaternion'](
                    x=0.0, y=0.0, z=0.0, w=1.0),
                orientation_covariance=np.array([-1.0] + [0.0] * 8),
                angular_velocity=vec(x=0.0, y=0.0, z=0.0),
                angular_velocity_covariance=np.zeros(9),
                linear_acceleration=vec(x=-FORCE_N / mass, y=0.0, z=9.81),
                linear_acceleration_covariance=np.zeros(9))
            writer.write(imu, ns, TYPESTORE.serialize_cdr(sample, 'sensor_msgs/msg/Imu'))
            if with_load_cell and k % 5 == 0:
                wrench = msg['geometry_msgs/msg/WrenchStamped'](
                    header=header, wrench=msg['geometry_msgs/msg/Wrench'](
                        force=vec(x=FORCE_N, y=0.0, z=0.0),
                        torque=vec(x=0.0, y=0.0, z=0.0)))
                writer.write(cell, ns, TYPESTORE.serialize_cdr(
                    wrench, 'geometry_msgs/msg/WrenchStamped'))


def run(bag) -> PitchEstimator:
    estimator = PitchEstimator(load_params())
    for sample in bag_samples(bag):
        estimator.process(sample)
    return estimator


def test_a_new_input_flows_from_the_bag_through_the_contract_into_the_filter(
        with_drawbar_input, tmp_path):
    write_bag(tmp_path / 'with', with_load_cell=True)
    write_bag(tmp_path / 'without', with_load_cell=False)
    used, unused = run(tmp_path / 'with'), run(tmp_path / 'without')
    health = used.health().inputs
    # 100 samples; the last, stamped with the last IMU tick, waits for a later tick.
    assert health['drawbar_force'].accepted == 99 and not health['drawbar_force'].rejected
    assert unused.health().inputs['drawbar_force'].accepted == 0
    force, force_sd = used.health().state['F']
    assert abs(force * KN - FORCE_N) < 3 * force_sd * KN
    # The load cell's 50 N beat what the accelerometer alone tells (its bias, the pitch).
    assert force_sd < 0.5 * unused.health().state['F'][1]


def test_the_node_finds_the_message_class_of_a_new_input(with_drawbar_input):
    from geometry_msgs.msg import WrenchStamped

    from tractor_pitch_ros.nodes.estimator_node import message_class
    assert message_class(contract.INPUT_TOPICS['drawbar_force'].msgtype) is WrenchStamped
