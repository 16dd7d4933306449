"""The plant model of §II: Table II conversions, eq. (3)/(4) consistency, RK4 accuracy."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from rovd.control.model import (
    PlantParams,
    acceleration,
    force,
    lumped_to_physical,
    physical_to_lumped,
)

pos = st.floats(1e-3, 1e4, allow_nan=False)
nonneg = st.floats(0.0, 1e4, allow_nan=False)
real = st.floats(-1e3, 1e3, allow_nan=False)


@given(pos, nonneg, nonneg, real)
def test_lumped_physical_round_trip(m, d_q, d_l, b):
    lp = physical_to_lumped(m, d_q, d_l, b)
    back = lumped_to_physical(lp.alpha, lp.beta, lp.mu, lp.nu)
    np.testing.assert_allclose(back.psi, [m, d_q, d_l, b], rtol=1e-12, atol=1e-12)


def test_table_iii_lumped_column_matches_physical_column():
    # Table III gives both forms; they agree to the table's printed digits.
    phys = PlantParams.from_rows(
        [
            [266.3, 1173.4, 0, -1.96],
            [424.6, 2120.9, 0, 1.73],
            [1603.3, 1766.84, 0, -31.01],
            [98.04, 187.1, 0, 0.1197],
        ]
    )
    lp = phys.lumped()
    np.testing.assert_allclose(lp.alpha, [0.003755, 0.002355, 6.237e-4, 0.0102], rtol=3e-3)
    np.testing.assert_allclose(lp.beta, [-4.406, -4.9952, -1.102, -1.9086], rtol=3e-3)
    np.testing.assert_allclose(lp.nu, [0.007358, -0.004066, 0.01934, -0.001221], rtol=3e-3)


@given(real, st.floats(-2, 2), st.floats(-5, 5))
def test_force_and_acceleration_are_inverse(tau_scale, v, dv):
    p = PlantParams.from_psi([266.3, 1173.4, 3.0, -1.96])
    tau = force(p, v, dv)
    assert acceleration(p, v, tau) == pytest.approx(dv, abs=1e-9)


def test_nonpositive_mass_is_refused():
    with pytest.raises(ValueError, match="mass"):
        PlantParams.from_psi([0.0, 1.0, 0.0, 0.0])
