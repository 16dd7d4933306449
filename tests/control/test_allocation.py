"""Allocation (rovd.control.allocation): round trip, saturation keeps direction, priority,
asymmetry."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovd.config import ConfigError, ThrustersConfig, load_config
from rovd.config.thrusters import configuration_matrix
from rovd.control.allocation import Allocator, weighted_pinv
from tests.conftest import ROOT

finite = st.floats(-500.0, 500.0, allow_nan=False, allow_infinity=False)
tau4 = st.tuples(finite, finite, finite, finite).map(np.array)


def test_matrix_of_shipped_layout(thr_cfg):
    b = np.array(configuration_matrix(thr_cfg.unit))
    assert b.shape == (4, 5)
    # aft port thruster pushing forward: surge +1, yaw = x*dy - y*dx = +0.35 (turns to starboard)
    np.testing.assert_allclose(b[:, 0], [1, 0, 0, 0.35])
    np.testing.assert_allclose(b[:, 1], [1, 0, 0, -0.35])
    np.testing.assert_allclose(b[:, 2], [0, 1, 0, 0.10])


def test_pinv_is_right_inverse_and_weighted(thr_cfg):
    b = np.array(configuration_matrix(thr_cfg.unit))
    np.testing.assert_allclose(b @ weighted_pinv(b), np.eye(4), atol=1e-12)
    # a heavier weight on the port vertical shifts heave onto the starboard one
    w = [1, 1, 1, 4, 1]
    f = weighted_pinv(b, w) @ np.array([0, 0, 10.0, 0])
    assert f[4] == pytest.approx(4 * f[3])
    assert f[3] + f[4] == pytest.approx(10.0)


@given(tau4.map(lambda t: t * 0.05))  # small enough never to saturate
def test_round_trip_unsaturated(thr_cfg, tau):
    alloc = Allocator(thr_cfg).allocate(tau)
    assert alloc.valid
    np.testing.assert_allclose(alloc.tau_delivered, tau, atol=1e-9)
    assert not alloc.saturated.any()
    # through the amplifier model and back: f = k_t i reproduces the forces
    a = Allocator(thr_cfg)
    np.testing.assert_allclose(a.forces_for(alloc.currents), alloc.forces, atol=1e-9)
    np.testing.assert_allclose(a.b @ a.forces_for(alloc.currents), tau, atol=1e-9)


def test_currents_are_f_over_kt(thr_cfg):
    a = Allocator(thr_cfg)
    alloc = a.allocate(np.array([20.0, 0, -10.0, 0]))
    # surge 20 N split over the two aft thrusters, forward k_t = 10 N/A -> 1 A each
    np.testing.assert_allclose(alloc.currents[:2], [1.0, 1.0])
    # heave -10 N (up) on the verticals, in reverse: -5 N / 7.5 N/A each
    np.testing.assert_allclose(alloc.currents[3:], [-5 / 7.5, -5 / 7.5])
    assert alloc.currents[2] == 0.0


@settings(max_examples=200)
@given(tau4.map(lambda t: t * 20.0))  # up to 10 kN: mostly saturating
def test_scale_keeps_direction_and_limits(thr_cfg, tau):
    a = Allocator(thr_cfg)
    alloc = a.allocate(tau)
    assert np.all(np.abs(alloc.currents) <= a.i_limit + 1e-12)
    assert np.all(alloc.forces <= a.f_max + 1e-9) and np.all(alloc.forces >= a.f_min - 1e-9)
    s = alloc.scale[tau != 0]
    if s.size:
        assert np.allclose(s, s[0])  # one factor for every DOF
        np.testing.assert_allclose(
            alloc.tau_delivered, s[0] * tau, atol=1e-6 * (1 + abs(tau).max())
        )
    # flagged exactly the DOFs that got less than commanded
    big = np.abs(tau) > 1e-6  # below that, "less than commanded" is round-off
    short = np.abs(alloc.tau_delivered) < np.abs(tau) * (1 - 1e-6)
    np.testing.assert_array_equal(alloc.saturated[big], short[big])


def test_saturation_flags_and_scale_value(thr_cfg):
    a = Allocator(thr_cfg)
    # 400 N surge needs 20 A per aft thruster; the limit is 10 A (100 N) -> s = 0.5
    alloc = a.allocate(np.array([400.0, 0.0, 20.0, 0.0]))
    assert alloc.scale[0] == pytest.approx(0.5)
    np.testing.assert_allclose(alloc.tau_delivered, [200.0, 0.0, 10.0, 0.0], atol=1e-9)
    np.testing.assert_array_equal(alloc.saturated, [True, False, True, False])
    np.testing.assert_allclose(alloc.currents[:2], [10.0, 10.0])


def test_asymmetric_limits(thr_cfg):
    a = Allocator(thr_cfg)
    # forward: 2 x 100 N available; reverse: 2 x 75 N
    fwd = a.allocate(np.array([1000.0, 0, 0, 0]))
    rev = a.allocate(np.array([-1000.0, 0, 0, 0]))
    assert fwd.tau_delivered[0] == pytest.approx(200.0)
    assert rev.tau_delivered[0] == pytest.approx(-150.0)
    # both at the full current limit, of opposite sign
    np.testing.assert_allclose(fwd.currents[:2], [10.0, 10.0])
    np.testing.assert_allclose(rev.currents[:2], [-10.0, -10.0])
    # 160 N forward fits, 160 N reverse does not
    assert not a.allocate(np.array([160.0, 0, 0, 0])).saturated[0]
    assert a.allocate(np.array([-160.0, 0, 0, 0])).saturated[0]


def test_priority_serves_heave_first(thr_cfg):
    cfg = thr_cfg.model_copy(update={"saturation": "priority"})
    a = Allocator(cfg)
    # heave 150 N down (verticals 75 N each, of 100 N) and a yaw the aft pair cannot fully give
    tau = np.array([150.0, 0.0, 150.0, 50.0])
    alloc = a.allocate(tau)
    assert alloc.scale[2] == 1.0 and not alloc.saturated[2]  # heave in full
    assert alloc.scale[3] == 1.0  # yaw (second) in full: needs ±71 N of the aft pair
    assert alloc.saturated[0] and 0 < alloc.scale[0] < 1  # surge gets what is left
    np.testing.assert_allclose(alloc.tau_delivered, alloc.scale * tau, atol=1e-9)
    # under uniform scaling, heave would have been cut too
    assert Allocator(thr_cfg).allocate(tau).saturated[2]


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_tau_gives_zero_currents(thr_cfg, bad):
    alloc = Allocator(thr_cfg).allocate(np.array([10.0, bad, 0.0, 0.0]))
    assert not alloc.valid
    assert np.all(alloc.currents == 0.0) and np.all(np.isfinite(alloc.currents))
    assert alloc.saturated.all()


def test_bad_shape_refused(thr_cfg):
    with pytest.raises(ValueError, match="shape"):
        Allocator(thr_cfg).allocate(np.zeros(3))


def test_rank_deficient_geometry_refused(thr_cfg):
    raw = thr_cfg.model_dump()
    for u in raw["unit"]:
        if u["name"] == "lateral":
            u["direction"] = (1.0, 0.0, 0.0)  # no sway thruster left
    with pytest.raises(ValueError, match="rank"):
        ThrustersConfig.model_validate(raw)


def test_config_errors_name_the_field(tmp_path):
    src = tmp_path / "x.toml"
    text = (ROOT / "config" / "jhurov.toml").read_text()
    text = text.replace("k_t_reverse = 7.5", "k_t_reverse = -1", 1)
    src.write_text(text)
    with pytest.raises(ConfigError, match=r"thrusters\.unit\.0\.k_t_reverse"):
        load_config(src)


def test_configs_without_thrusters_still_validate(tmp_path):
    text = (ROOT / "config" / "jhurov.toml").read_text()
    src = tmp_path / "no_thrusters.toml"
    src.write_text(text.split("\n# Thrusters (paper §IV")[0])
    cfg = load_config(src)
    assert cfg.thrusters.unit == [] and cfg.thrusters.backend == "cia402"
    with pytest.raises(ValueError, match="no thrusters configured"):
        Allocator(cfg.thrusters)


def _matrix_form(a: Allocator, tau: np.ndarray) -> dict[str, np.ndarray]:
    """The allocation in matrix form (numpy, as the module docstring writes it): the reference
    the per-tick plain-float path is held to."""
    from rovd.control.allocation import _max_step

    if a.mode == "scale":
        f = a.pinv @ tau
        s = _max_step(np.zeros(a.n), f, a.f_min, a.f_max)
        f = s * f
        scale = np.where(tau != 0.0, s, 1.0)
    else:
        f = np.zeros(a.n)
        scale = np.ones(4)
        for k in a.order:
            if tau[k] == 0.0:
                continue
            step = a.pinv[:, k] * tau[k]
            s = _max_step(f, step, a.f_min, a.f_max)
            f = f + s * step
            scale[k] = s
    f = np.clip(f, a.f_min, a.f_max)
    return {
        "currents": a.currents_for(f),
        "forces": f,
        "tau_delivered": a.b @ f,
        "scale": scale,
        "saturated": (scale < 1.0 - 1e-9) & (tau != 0.0),
    }


@settings(max_examples=300, deadline=None)
@given(
    tau4.map(lambda t: t * np.array([1.0, 1.0, 1.0, 0.3])), st.sampled_from(["scale", "priority"])
)
def test_plain_float_path_agrees_with_the_matrix_form(thr_cfg, tau, mode):
    a = Allocator(thr_cfg.model_copy(update={"saturation": mode}))
    got = a.allocate(tau)
    want = _matrix_form(a, tau)
    for k in ("currents", "forces", "tau_delivered", "scale"):
        np.testing.assert_allclose(getattr(got, k), want[k], rtol=1e-12, atol=1e-12, err_msg=k)
    np.testing.assert_array_equal(got.saturated, want["saturated"])
