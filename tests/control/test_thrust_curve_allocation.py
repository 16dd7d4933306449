"""Allocation on thrust curves (rovd.control.allocation with rovd.control.thrust_curve): the
commands deliver the wrench asked at the measured supply voltage, and the limits (so the
saturation flags) follow the voltage."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rovd.config import ConfigError, ThrustersConfig, load_config
from rovd.config.thrusters import T200_VOLTAGE_EXPONENT
from rovd.control.allocation import Allocator
from tests.conftest import ROOT
from tests.control.test_thrust_curve import DEAD, KGF, t200_like

COMMAND, THRUST = t200_like()
S = math.sqrt(0.5)
# A vectored frame of eight thrusters (four horizontal at 45° at the corners, four vertical),
# the shape of the BlueROV2 Heavy; the exact positions do not matter here.
LAYOUT = [
    ((0.16, -0.11, 0.0), (S, S, 0.0)),
    ((0.16, 0.11, 0.0), (S, -S, 0.0)),
    ((-0.16, -0.11, 0.0), (S, -S, 0.0)),
    ((-0.16, 0.11, 0.0), (S, S, 0.0)),
    ((0.12, -0.22, 0.0), (0.0, 0.0, 1.0)),
    ((0.12, 0.22, 0.0), (0.0, 0.0, 1.0)),
    ((-0.12, -0.22, 0.0), (0.0, 0.0, 1.0)),
    ((-0.12, 0.22, 0.0), (0.0, 0.0, 1.0)),
]


def heavy(saturation: str = "scale") -> ThrustersConfig:
    curve = {"voltage": 16.0, "command": COMMAND, "thrust": THRUST}
    units = [
        {"name": f"t{k}", "node_id": k + 1, "position": p, "direction": d, "curve": curve}
        for k, (p, d) in enumerate(LAYOUT)
    ]
    return ThrustersConfig(backend="loopback", saturation=saturation, unit=units)


def true_t200(u: float, volts: float) -> float:
    """The smooth curve the table samples (the truth between its points)."""
    x = max(abs(u) - DEAD, 0.0) / (1.0 - DEAD)
    f = (5.25 if u > 0 else -4.1) * KGF * min(x, 1.0) ** 2
    return f * (volts / 16.0) ** T200_VOLTAGE_EXPONENT


small = st.floats(-20.0, 20.0)
wrench = st.tuples(small, small, small, small.map(lambda v: v * 0.1)).map(np.array)


@settings(max_examples=200)
@given(wrench)
def test_the_commands_deliver_the_wrench_at_14_volts(tau):
    a = Allocator(heavy())
    a.set_supply(14.0)
    alloc = a.allocate(tau)
    assert alloc.valid and not alloc.saturated.any()
    u = alloc.currents
    assert np.all(np.abs(u) <= 1.0)
    # through the table's own curve at 14 V: the wrench asked, to rounding
    curve = a.curves[0]
    f_table = np.array([curve.thrust(float(uj), 14.0) for uj in u])
    np.testing.assert_allclose(a.b @ f_table, tau, atol=1e-9)
    np.testing.assert_allclose(a.forces_for(u), f_table, atol=0.0)
    # through the smooth truth: within the table's interpolation error, a quadratic's chord
    # error F'' h^2 / 8 per thruster (h the table's step in throttle)
    h = (1.0 - DEAD) / 8
    err = 2 * 5.25 * KGF / (1 - DEAD) ** 2 * h**2 / 8 * (14.0 / 16.0) ** T200_VOLTAGE_EXPONENT
    f_true = np.array([true_t200(float(uj), 14.0) for uj in u])
    bound = np.abs(a.b).sum(axis=1) * err
    assert np.all(np.abs(a.b @ f_true - tau) <= bound + 1e-9)
    # the command follows the voltage: at 14 V more throttle than the table's 16 V asks
    b16 = Allocator(heavy()).allocate(tau).currents
    assert np.all(np.abs(u) >= np.abs(b16) - 1e-12)


def surge_capacity(a: Allocator) -> float:
    """The most surge the scale allocation gives at ``a``'s supply."""
    return float(a.allocate(np.array([1e4, 0.0, 0.0, 0.0])).tau_delivered[0])


@pytest.mark.parametrize("mode", ["scale", "priority"])
def test_saturation_follows_the_14_volt_limits(mode):
    a = Allocator(heavy(mode))
    cap16 = surge_capacity(a)
    a.set_supply(14.0)
    cap14 = surge_capacity(a)
    g = (14.0 / 16.0) ** T200_VOLTAGE_EXPONENT
    assert cap14 == pytest.approx(cap16 * g, rel=1e-12)
    np.testing.assert_allclose(a.f_max, 5.25 * KGF * g, rtol=1e-15)
    np.testing.assert_allclose(a.f_min, -4.1 * KGF * g, rtol=1e-15)
    # a surge between the two capacities: more than 14 V can give, less than 16 V
    tau = np.array([0.5 * (cap14 + cap16), 0.0, 0.0, 0.0])
    at14 = a.allocate(tau)
    assert at14.saturated[0] and at14.tau_delivered[0] == pytest.approx(cap14, rel=1e-9)
    assert np.max(np.abs(at14.currents)) == pytest.approx(1.0)  # the limit reached is full
    a.set_supply(16.0)
    at16 = a.allocate(tau)
    assert not at16.saturated.any()
    np.testing.assert_allclose(at16.tau_delivered, tau, atol=1e-9)
    a.set_supply(None)  # the table's voltage
    assert surge_capacity(a) == cap16


def test_a_bad_supply_voltage_changes_nothing():
    a = Allocator(heavy())
    a.set_supply(15.0)
    before = a.f_max.copy(), a.allocate(np.array([30.0, 5.0, -10.0, 1.0])).currents
    for bad in (0.0, -14.0, math.nan, math.inf):
        with pytest.raises(ValueError, match="supply voltage"):
            a.set_supply(bad)
    assert a.supply == 15.0
    np.testing.assert_array_equal(a.f_max, before[0])
    np.testing.assert_array_equal(a.allocate(np.array([30.0, 5.0, -10.0, 1.0])).currents, before[1])


def test_currents_for_and_forces_for_are_each_others_inverse_on_a_curve():
    a = Allocator(heavy())
    a.set_supply(13.0)
    f = np.array([10.0, -5.0, 0.0, 1e-3, 30.0, -20.0, 2.0, -0.5])
    u = a.currents_for(f)
    assert u[2] == 0.0 and u[3] > DEAD
    np.testing.assert_allclose(a.forces_for(u), f, atol=1e-12)
    # beyond reach: clipped at full throttle, the force then the 13 V maximum
    assert a.currents_for([1e3] * 8)[0] == 1.0
    assert a.forces_for([1.0] * 8)[0] == pytest.approx(a.f_max[0], rel=1e-15)


def test_the_linear_vehicle_ignores_the_supply(thr_cfg):
    a, b = Allocator(thr_cfg), Allocator(thr_cfg)
    b.set_supply(11.0)
    tau = np.array([150.0, -20.0, 40.0, 12.0])
    x, y = a.allocate(tau), b.allocate(tau)
    for field in ("currents", "forces", "tau_delivered", "saturated", "scale"):
        np.testing.assert_array_equal(getattr(x, field), getattr(y, field))
    np.testing.assert_array_equal(a.f_max, b.f_max)


LINEAR_UNIT = "k_t = 10.0\nk_t_reverse = 7.5\ncurrent_limit = 10.0\nrated_current = 10.0\n"


def _jhurov_with_curves(tmp_path, thrust: str) -> Path:
    """The shipped vehicle with each thruster's k_t model written as a three-point curve."""
    text = (ROOT / "config" / "jhurov.toml").read_text()
    assert text.count(LINEAR_UNIT) == 5
    curve = f"curve = {{ voltage = 16.0, command = [-10.0, 0.0, 10.0], thrust = {thrust} }}\n"
    src = tmp_path / "curves.toml"
    # a curve's command is not a current: the commissioning pulse must say its size
    src.write_text(text.replace(LINEAR_UNIT, curve) + "\n[daemon.commission]\ncommand = 5.0\n")
    return src


def test_the_k_t_model_as_curves_in_toml_allocates_the_same(tmp_path, thr_cfg):
    cfg = load_config(_jhurov_with_curves(tmp_path, "[-75.0, 0.0, 100.0]")).thrusters
    linear, curved = Allocator(thr_cfg), Allocator(cfg)
    assert all(c is not None for c in curved.curves)
    np.testing.assert_array_equal(curved.f_max, linear.f_max)
    np.testing.assert_array_equal(curved.f_min, linear.f_min)
    for tau in ([20.0, 0, -10.0, 0], [400.0, 30.0, 20.0, -5.0], [-3.0, 1.0, 0.5, 0.2]):
        a, b = linear.allocate(np.array(tau)), curved.allocate(np.array(tau))
        np.testing.assert_allclose(b.currents, a.currents, rtol=1e-14, atol=1e-14)
        np.testing.assert_array_equal(b.saturated, a.saturated)


def test_a_bad_curve_in_toml_names_its_field(tmp_path):
    with pytest.raises(ConfigError, match=r"thrusters\.unit\.0\.curve.*decrease"):
        load_config(_jhurov_with_curves(tmp_path, "[-75.0, 0.0, -100.0]"))


def test_a_curve_vehicle_must_size_its_commissioning_pulse_in_its_command(tmp_path):
    src = _jhurov_with_curves(tmp_path, "[-75.0, 0.0, 100.0]")
    src.write_text(src.read_text().replace("[daemon.commission]\ncommand = 5.0\n", ""))
    with pytest.raises(ConfigError, match=r"daemon\.commission\.command is required"):
        load_config(src)


def test_the_commissioning_pulse_is_the_command_when_given():
    from rovd.config.daemon import CommissionConfig
    from rovd.control.commission import Commissioning

    b = [[1.0], [0.0], [0.0], [0.0]]
    model = [[100.0, 10.0, 0.0, 0.0]] * 4
    amps = Commissioning(b, ["t"], model, [1.0], CommissionConfig(), 0.0)
    throttle = Commissioning(b, ["t"], model, [1.0], CommissionConfig(command=0.2), 0.0)
    assert amps.current == [1.0]  # 5 A clipped to the limit: why curves must give command
    assert throttle.current == [0.2]
