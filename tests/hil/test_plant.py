"""The bench plant: eq. (3) per DOF in the body frame, world kinematics, thrust lag."""

import math

import numpy as np
import pytest
from rovd.hil.plant import Plant, ThrustLag

from rovd.control.model import PlantParams, rk4_step

PARAMS = PlantParams.from_rows(
    [
        [266.3, 1173.4, 0, -1.96],
        [424.6, 2120.9, 0, 1.73],
        [1603.3, 1766.84, 0, -31.01],
        [98.04, 187.1, 0, 0.1197],
    ]
)


def test_at_zero_heading_each_dof_is_the_decoupled_model():
    plant = Plant(PARAMS, eta0=[0, 0, 2.0, 0])
    x = np.array([0, 0, 2.0, 0.0])
    v = np.zeros(4)
    tau = np.array([40.0, -20.0, 31.01, 0.0])  # no yaw torque beyond buoyancy: heading ~ 0
    lp = PARAMS.lumped()
    for _ in range(500):
        plant.step(tau + np.array([0, 0, 0, 0.1197]), 0.01)
        x, v = rk4_step(lp, x, v, tau + np.array([0, 0, 0, 0.1197]), 0.01)
    np.testing.assert_allclose(plant.eta, x, atol=1e-9)
    np.testing.assert_allclose(plant.nu, v, atol=1e-12)


def test_surge_moves_the_vehicle_along_its_heading():
    plant = Plant(PARAMS, eta0=[0, 0, 0, math.pi / 2], nu0=[0.1, 0, 0, 0])
    plant.step([-1.96, 1.73, -31.01, 0.1197], 0.01)  # tau = b cancels buoyancy in every DOF
    # Heading 90 deg: body x (surge) points along world y.
    assert plant.eta[1] == pytest.approx(0.001, rel=1e-2)
    assert abs(plant.eta[0]) < 1e-6
    np.testing.assert_allclose(plant.world_velocity[:2], [0.0, plant.nu[0]], atol=1e-9)


def test_thrust_lag_is_first_order():
    lag = ThrustLag(2, 0.1)
    f = None
    for _ in range(10):
        f = lag.step(np.array([10.0, -10.0]), 0.01)
    assert f[0] == pytest.approx(10 * (1 - math.exp(-1.0)), rel=1e-9)
    assert ThrustLag(1, 0.0).step(np.array([3.0]), 0.01)[0] == 3.0
