"""The thrust-direction check on its own: eq. (3) per DOF as the truth, noisy velocities."""

import numpy as np
import pytest

from rovd import DOFS
from rovd.config import load_config
from rovd.control.allocation import Allocator
from rovd.control.model import PlantParams, rk4_step
from rovd.control.thrust_check import ThrustCheck, ThrustCheckParams

CFG = load_config("config/jhurov.toml")
ALLOC = Allocator(CFG.thrusters)
MODEL = [CFG.vehicle.model[d].psi for d in DOFS]
AMAX = [1.0, 1.0, 0.2, 2.0]
SIGMA_V = [0.011, 0.011, 0.014, 0.0017]  # the estimator's steady-state σ_v (Table V sensors)


def check(**kw) -> ThrustCheck:
    # The synthetic noise below has exactly the σ handed over: no margin for an optimistic σ.
    kw.setdefault("sigma_factor", 1.0)
    return ThrustCheck(ALLOC.b.tolist(), ALLOC.names, MODEL, AMAX, ThrustCheckParams(**kw))


def drive(chk: ThrustCheck, spin: np.ndarray, seconds: float = 30.0, seed: int = 0, noise=1.0):
    """A vehicle under a PD-like hold around a slowly moving target, the thrusters' true force
    ``spin * f``; velocities to the check with Gaussian noise of the estimator's σ (low-passed
    over ~0.3 s, as the filter's error is). Returns the first verdict's time and the verdict."""
    rng = np.random.default_rng(seed)
    lp = PlantParams.from_rows(MODEL).lumped()
    x, v = np.zeros(4), np.zeros(4)
    err = np.zeros(4)
    h = 0.01
    for k in range(int(seconds / h)):
        t = k * h
        target = np.array([0.3, 0.2, 0.2, 0.4]) * np.sin(0.39 * t + np.arange(4))
        tau = np.array([500, 500, 600, 250]) * (target - x) - np.array([200, 200, 800, 100]) * v
        tau += np.array(MODEL)[:, 3]  # the buoyancy b of eq. (3), fed forward
        alloc = ALLOC.allocate(tau)
        err = 0.97 * err + 0.24 * rng.normal(size=4) * SIGMA_V  # σ ≈ SIGMA_V, τ_c ≈ 0.3 s
        doubt = chk.update(t, (v + noise * err).tolist(), [True] * 4, alloc.forces, SIGMA_V)
        if doubt is not None:
            return t, doubt
        x, v = rk4_step(lp, x, v, ALLOC.b @ (spin * alloc.forces), h)
    return None, None


def test_a_healthy_vehicle_raises_no_doubt():
    for seed in range(3):
        _, doubt = drive(check(), np.ones(5), seed=seed)
        assert doubt is None, doubt


def test_the_reversed_lateral_thruster_is_named_with_the_dofs_it_serves():
    spin = np.ones(5)
    spin[2] = -1.0
    t, doubt = drive(check(), spin)
    assert doubt is not None
    assert doubt.thrusters == ("lateral",)
    assert doubt.dofs == ("x2", "x4")  # its column: sway, and yaw by its 0.1 m lever arm
    assert doubt.gain < 0 and "lateral pushes the wrong way" in doubt.reason
    assert t < 10.0  # the warm-up is 5 s


def test_parallel_thrusters_are_named_together():
    spin = np.ones(5)
    spin[3] = -1.0  # vertical_port: the same column as vertical_starboard (pure heave)
    _, doubt = drive(check(), spin, seconds=60.0)
    assert doubt is not None
    assert set(doubt.thrusters) == {"vertical_port", "vertical_starboard"}
    assert doubt.dofs == ("x3",)


def test_an_aft_thruster_is_told_from_the_other():
    spin = np.ones(5)
    spin[1] = -1.0
    _, doubt = drive(check(), spin)
    assert doubt is not None and doubt.thrusters == ("aft_starboard",)
    assert doubt.dofs == ("x1", "x4")


def test_no_verdict_without_a_valid_state_and_reset_forgets():
    spin = np.ones(5)
    spin[2] = -1.0
    chk = check()
    _, doubt = drive(chk, spin)
    assert doubt is not None
    chk.reset()
    assert chk.doubt is None
    # An invalid state every few ticks: the window never fills, no verdict.
    for k in range(3000):
        ok = k % 50 != 0
        assert (
            chk.update(k * 0.01, [0.5, -0.5, 0.1, 0.2], [ok] * 4, [0, 0, 100, 0, 0], SIGMA_V)
            is None
        )


def test_a_velocity_jump_no_thrust_can_make_restarts_the_window():
    def run(accel_max):
        exact = ThrustCheckParams(model_error=0.0, velocity_lag_s=0.0)  # nothing but noise
        chk = ThrustCheck(ALLOC.b.tolist(), ALLOC.names, MODEL, accel_max, exact)
        forces = [0.0, 0.0, 50.0, 0.0, 0.0]  # the lateral pushes +50 N ...
        for k in range(1000):
            # ... while the estimate says sway went to -2 m/s for 0.2 s (a filter restart)
            v = [0.0, -2.0 if 700 <= k < 720 else 0.0, 0.0, 0.0]
            chk.update(k * 0.01, v, [True] * 4, forces, SIGMA_V)
        return chk.doubt

    assert run(AMAX) is None
    assert run([1e6] * 4) is not None  # without the physical bound the jump is believed


def test_bad_geometry_is_refused():
    with pytest.raises(ValueError, match="4 x 5"):
        ThrustCheck(ALLOC.b.tolist()[:3], ALLOC.names, MODEL, AMAX)
