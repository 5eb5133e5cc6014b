"""
The tyres' radial compliance in the estimator's pitch dynamics (``tyre_dynamics``).

The filter's pitch block (:meth:`VehicleModel.pitch_block`) against central differences of
the simulator's body equations (the truth the block is written after), its steady state
against Eqs. (25) and (39), its rigid-tyre limit against Eq. (25), and the pitch relation.
"""

import sys
from pathlib import Path

import numpy as np
import pytest

from tractor_pitch_ros.config import load_params
from tractor_pitch_ros.core.antidive import AxleForces
from tractor_pitch_ros.core.errors import ParameterError
from tractor_pitch_ros.core.estimator import EstimatorSettings, PitchEstimator
from tractor_pitch_ros.core.models.pseudo import pitch_relation_row
from tractor_pitch_ros.core.params import GRAVITY_M_S2
from tractor_pitch_ros.core.pitch import steady_pitch_rad, tyre_pitch_rad
from tractor_pitch_ros.core.state import KN, MM, MRAD, N_STATES, X
from tractor_pitch_ros.core.vehicle import PITCH_BLOCK, VehicleModel
from tractor_pitch_ros.sim.tractor import STATE_NAMES, SimParams, TractorModel

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'bench'))
import report_accuracy as report  # noqa: E402 - the bench script's evaluation

SIM_BLOCK = [STATE_NAMES.index(n) for n in ('phi', 'phi_rate', 'd_r', 'd_r_rate', 'd_f')]
SCALE = np.array([MRAD, MRAD, MM, MM, MM])                 # SI per internal unit


def sim_state(y_block: np.ndarray) -> list[float]:
    """Return a rolling truth state (20 m/s, no slip or force) with the block ``y_block``."""
    params = load_params()
    y = [0.0] * len(STATE_NAMES)
    y[STATE_NAMES.index('v')] = 20.0
    y[STATE_NAMES.index('w_f')] = 20.0 / params.front_wheel_radius_m
    y[STATE_NAMES.index('w_r')] = 20.0 / params.rear_wheel_radius_m
    for i, value in zip(SIM_BLOCK, y_block):
        y[i] = value
    return y


@pytest.mark.parametrize('implement_kg', [0.0, 800.0])
@pytest.mark.parametrize('damping', [3000.0, 500.0])
def test_the_pitch_block_is_the_simulators_body_by_central_differences(implement_kg, damping):
    params = load_params().replace(implement_mass_kg=implement_kg)
    truth = TractorModel(params, SimParams(front_tyre_damping_n_s_m=damping,
                                           rear_tyre_damping_n_s_m=damping))
    model = VehicleModel.from_params(params, tyre_dynamics=True, tyre_damping_n_s_m=damping)
    a, _, b_a = model.pitch_block()
    rng = np.random.default_rng(3)
    y0 = rng.uniform(-1.0, 1.0, 5) * SCALE * [5.0, 20.0, 5.0, 20.0, 5.0]

    def rhs(y_block: np.ndarray, actuator_n: float = 0.0) -> np.ndarray:
        deriv, _ = truth.derivatives(sim_state(y_block), 0.0, 0.0, 0.0, 0.0, actuator_n)
        return np.array(deriv)[SIM_BLOCK]

    numeric = np.empty((5, 5))
    for j in range(5):
        step = np.zeros(5)
        step[j] = 1e-3 * SCALE[j]
        numeric[:, j] = (rhs(y0 + step) - rhs(y0 - step)) / (2.0 * step[j])
    np.testing.assert_allclose(a, numeric * SCALE[None, :] / SCALE[:, None], rtol=1e-6,
                               atol=1e-9 * np.abs(a).max())
    actuator = (rhs(y0, 50.0) - rhs(y0, -50.0)) / 100.0 / SCALE
    np.testing.assert_allclose(b_a, actuator, rtol=1e-6, atol=1e-12)


def steady_block(model: VehicleModel, forces: AxleForces) -> np.ndarray:
    """Steady pitch block (internal units) under constant axle forces (hub brakes: M_bf)."""
    a, b_x, _ = model.pitch_block()
    x = np.zeros(N_STATES)
    x[X.F] = forces.total_n / KN
    x[X.Bf] = forces.braking_front_n / KN
    # M_f' = tau_f M_f - M_bf (4x4, hub brakes): the brake torque that leaves M_f'.
    x[X.Mbf] = (model.front_hub_ratio * model.front_radius_m * forces.braking_front_n
                - forces.front_driveline_torque_nm) / KN
    return -np.linalg.solve(a, b_x @ x) if model.tyre_dynamics else \
        np.r_[-np.linalg.solve(a[:2, :2], (b_x @ x)[:2]), 0.0, 0.0, 0.0]


@pytest.mark.parametrize('forces', [AxleForces(8000.0, 4000.0, 300.0),
                                    AxleForces(3000.0, 9000.0, -200.0)])
def test_the_steady_state_is_eq_25_plus_eq_39_where_eq_39_is_exact(forces):
    # Massless wheels and the shipped l_f = l k_tr / (k_tf + k_tr): Eq. (39) is the exact
    # load-transfer pitch, and the block's steady body pitch is Table 4's sum.
    params = load_params().replace(front_wheel_inertia_kg_m2=0.0, rear_wheel_inertia_kg_m2=0.0)
    compliant = VehicleModel.from_params(params, tyre_dynamics=True)
    rigid = VehicleModel.from_params(params)
    expected = steady_pitch_rad(params, forces) + tyre_pitch_rad(params, forces.total_n)
    np.testing.assert_allclose(steady_block(compliant, forces)[0] * MRAD, expected, rtol=1e-6)
    np.testing.assert_allclose(steady_block(rigid, forces)[0] * MRAD,
                               steady_pitch_rad(params, forces), rtol=1e-9)


def test_elsewhere_the_steady_tyre_pitch_is_the_exact_load_transfer_one():
    # With an implement l_f moves: Eq. (39) then underestimates the tyres' part, the block
    # keeps dZ_f (1/k_tf + 1/k_tr) / l with dZ_f = Q / l + F_zf.
    params = load_params().replace(implement_mass_kg=800.0, front_wheel_inertia_kg_m2=0.0,
                                   rear_wheel_inertia_kg_m2=0.0)
    forces = AxleForces(7000.0, 9000.0, 300.0)
    model = VehicleModel.from_params(params, tyre_dynamics=True)
    y = steady_block(model, forces)
    transfer = forces.total_n * params.body().cg_height_m / params.wheelbase_m
    np.testing.assert_allclose(y[4] * MM * model.front_tyre_stiffness_n_m, transfer, rtol=1e-9)
    np.testing.assert_allclose(-y[2] * MM * model.rear_tyre_stiffness_n_m, transfer, rtol=1e-9)
    exact = transfer * (1.0 / model.front_tyre_stiffness_n_m
                        + 1.0 / model.rear_tyre_stiffness_n_m) / params.wheelbase_m
    np.testing.assert_allclose(y[0] * MRAD, steady_pitch_rad(params, forces) + exact, rtol=1e-9)
    assert exact > 1.1 * tyre_pitch_rad(params, forces.total_n)


@pytest.mark.parametrize('dt_s', [0.01, 0.1, 1.0])
def test_stiff_tyres_tend_to_eq_25(dt_s):
    params = load_params().replace(front_tyre_stiffness_n_m=5e9, rear_tyre_stiffness_n_m=5e9)
    stiff = VehicleModel.from_params(params, tyre_dynamics=True)
    rigid = VehicleModel.from_params(params)
    (phi, rate), (phi_25, rate_25) = (stiff.suspension_force_response(dt_s)[:2],
                                      rigid.suspension_force_response(dt_s)[:2])
    np.testing.assert_allclose(phi, phi_25, rtol=2e-3)
    # The rate within 0.2 % of its peak (0.018 mrad/s per N at 0.1 s).
    np.testing.assert_allclose(rate, rate_25, atol=4e-5)


def test_the_pitch_relation_drops_eq_39_when_the_tyres_are_in_the_dynamics():
    params = load_params()
    rigid = pitch_relation_row(VehicleModel.from_params(params))
    compliant = pitch_relation_row(VehicleModel.from_params(params, tyre_dynamics=True))
    assert rigid[X.F] < 0.0 and compliant[X.F] == 0.0
    np.testing.assert_array_equal(np.delete(rigid, X.F), np.delete(compliant, X.F))
    estimator = PitchEstimator(params, EstimatorSettings(tyre_dynamics=1))
    assert estimator.model.tyre_dynamics
    assert PITCH_BLOCK == (X.phi, X.dphi, X.zr, X.dzr, X.zf)


def test_the_massless_front_node_needs_a_damper():
    params = load_params().replace(front_suspension_damping_n_s_m=0.0)
    with pytest.raises(ParameterError, match='tyre_damping_n_s_m > 0'):
        VehicleModel.from_params(params, tyre_dynamics=True, tyre_damping_n_s_m=0.0)


@pytest.mark.parametrize('driveline', ['4x4', '4x2'])
def test_the_spin_reaction_drive_is_the_blocks_own_wheel_inertia_term(driveline):
    # The block takes the wheels' spin as rolling, w' = v'/R (per kN of F): the drive per
    # rad/s^2 of extra spin must be that term's, so a rolling extra spin reproduces it.
    params = load_params().replace(driveline=driveline)
    model = VehicleModel.from_params(params, tyre_dynamics=True)
    massless = VehicleModel.from_params(params.replace(
        front_wheel_inertia_kg_m2=0.0, rear_wheel_inertia_kg_m2=0.0), tyre_dynamics=True)
    inertia_term = model.pitch_block()[1][:, X.F] - massless.pitch_block()[1][:, X.F]
    front, rear = model.spin_reaction_drive()
    np.testing.assert_allclose(
        front * model.front_spin_per_force * KN + rear * model.rear_spin_per_force * KN,
        inertia_term, rtol=1e-9, atol=1e-12)
    assert VehicleModel.from_params(params).spin_reaction_drive()[0].tolist() == [0.0] * 5


def test_a_braking_build_up_spins_the_wheels_down_faster():
    model = VehicleModel.from_params(load_params(), tyre_dynamics=True)
    x = np.zeros(N_STATES)
    x[X.v], x[X.F], x[X.cf], x[X.cr] = 15.0, 8.0, 0.1, 0.1
    x[X.Fd] = 50.0                                      # kN/s
    front, rear = model.spin_reaction_rates(x.tolist())
    # 4x4: one slip change for the geared axles, kappa' = -F' / (F_zf/c_f + F_zr/c_r).
    expected = -15.0 * 50e3 / (10.0 * params_weight_n()) / model.rear_radius_m
    np.testing.assert_allclose(rear, expected, rtol=1e-9)
    np.testing.assert_allclose(front / rear, model.front_spin_per_force
                               / model.rear_spin_per_force, rtol=1e-12)
    x[X.Fd] = 0.0
    assert model.spin_reaction_rates(x.tolist()) == (0.0, 0.0)


def params_weight_n() -> float:
    """Return the shipped tractor's weight, N (the sum of the axle loads)."""
    return load_params().body().mass_kg * GRAVITY_M_S2


def test_with_an_implement_the_split_no_longer_swings_with_the_bodys_ringing():
    # 800 kg rear implement, -0.5 g, production sensors, seed 0: the body rings on the
    # compliant tyres through the steady phase; rigid tyres in the model read the gyro's
    # ringing as a B_f oscillation (p95 0.142, sd 0.050), the tyre model follows it as the
    # body's own mode (0.056, 0.026).
    errors = {}
    for tyres in (0, 1):
        run = report.run_case('production', 'brake', -0.5, 0, implement_kg=800.0,
                              settings=EstimatorSettings(tyre_dynamics=tyres))
        errors[tyres] = run.errors['bf_share'][np.isfinite(run.errors['bf_share'])]
    assert np.percentile(np.abs(errors[1]), 95) < 0.6 * np.percentile(np.abs(errors[0]), 95)
    assert errors[1].std() < 0.6 * errors[0].std()
