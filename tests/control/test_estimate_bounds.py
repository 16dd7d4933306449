"""Physical ranges of the adaptive estimates: one rule for the projection, saved files and
``params set``."""

import json
import logging

import numpy as np
import pytest

from rovd.config import ConfigError, RovdConfig, deep_merge, load_config
from rovd.control.allocation import Allocator
from rovd.control.controllers import Law, TrackingController
from rovd.control.core import ControlCore
from rovd.ops.handler import CommandHandler


class Target:
    def __init__(self, cfg: RovdConfig):
        self.core = ControlCore(cfg, Allocator(cfg.thrusters))

    def status(self) -> dict:
        return {}


def cfg_with(jhurov_path, over: dict) -> RovdConfig:
    return RovdConfig.model_validate(deep_merge(load_config(jhurov_path).model_dump(), over))


def test_default_bounds_follow_the_model_and_the_thrusters(jhurov_path):
    cfg = load_config(jhurov_path)
    lo, hi = cfg.psi_bounds("x3")
    m, d_q, d_l, _b = cfg.vehicle.model["x3"].psi
    assert lo == (0.0, 0.0, 0.0, -200.0)  # two vertical thrusters of 10 N/A x 10 A
    assert hi == pytest.approx((10 * m, 10 * (d_q + d_l), 10 * (d_q + d_l), 200.0))


def test_configured_bounds_win_and_bad_ones_are_refused(jhurov_path, tmp_path):
    over = {
        "vehicle": {"bounds": {"x3": {"m": [800.0, 3200.0]}}},
        "control": {"dof": {"x3": {"psi0": [1600.0, 0.0, 0.0, 0.0]}}},
    }
    cfg = cfg_with(jhurov_path, over)
    assert cfg.psi_bounds("x3")[0][0] == 800.0 and cfg.psi_bounds("x3")[1][0] == 3200.0
    # The model and psi0 must lie inside; low above high is refused.
    for over in (
        {"vehicle": {"bounds": {"x3": {"m": [2000.0, 3200.0]}}}},  # model m = 1603 outside
        {"vehicle": {"bounds": {"x3": {"b": [1.0, -1.0]}}}},
        {"control": {"dof": {"x1": {"psi0": [-5.0, 0.0, 0.0, 0.0]}}}},
    ):
        with pytest.raises(ValueError):
            cfg_with(jhurov_path, over)
    (tmp_path / "o.toml").write_text(
        "[vehicle.bounds.x2]\nd_l = [0.0, 0.0]\n[control.dof.x2]\ngamma = [1.0, 1.0, 1.0, 1.0]\n"
    )
    with pytest.raises(ConfigError, match=r"gamma adapts d_l but its range is \[0, 0\]"):
        load_config(jhurov_path, [tmp_path / "o.toml"])


def test_psi_problem_names_the_value(jhurov_path):
    cfg = load_config(jhurov_path)
    assert cfg.psi_problem("x1", [266.0, 1000.0, 0.0, 0.0]) is None
    assert "m = 1e+300 outside" in cfg.psi_problem("x1", [1e300, 1e300, 0, 1e300])
    assert "m = -500 outside" in cfg.psi_problem("x3", [-500.0, -2000.0, 0.0, 0.0])
    assert "d_q = -2000" in cfg.psi_problem("x3", [500.0, -2000.0, 0.0, 0.0])
    assert "m = nan" in cfg.psi_problem("x3", [float("nan"), 0.0, 0.0, 0.0])


def test_projection_keeps_an_adapting_estimate_in_range():
    ctl = TrackingController(
        int(Law.ANL), 500.0, 200.0, [5000.0, 1e5, 0.0, 100.0], 0.0, [266.0, 1173.0, 0.0, 0.0],
        psi_min=[0.0, 0.0, 0.0, -50.0], psi_max=[500.0, 2000.0, 0.0, 50.0],
    )  # fmt: skip
    for _ in range(2000):  # a persistent error drives every estimate one way
        ctl.step(0.0, 0.5, 2.0, -1.0, 0.01)
    np.testing.assert_array_equal(ctl.psi, [500.0, 2000.0, 0.0, 50.0])
    for _ in range(4000):
        ctl.step(0.0, 0.5, -2.0, 1.0, 0.01)  # dv < 0: d_q and b fall, m (a_d dv > 0) not
    np.testing.assert_array_equal(ctl.psi, [500.0, 0.0, 0.0, -50.0])


def test_undo_adaptation_takes_back_the_last_update_and_recomputes_tau():
    ctl = TrackingController(int(Law.ANL), 500.0, 200.0, [5000.0, 1e5, 0.0, 1.0], 0.0, [1, 1, 0, 0])
    before = ctl.psi.copy()
    out = ctl.step(0.1, 0.2, 0.3, 0.0, 0.01)
    assert not np.array_equal(ctl.psi, before)
    held = ctl.undo_adaptation(np.array(True))
    np.testing.assert_array_equal(ctl.psi, before)
    assert held.tau_ff == pytest.approx(0.0)  # the estimates before were zero
    assert held.tau == pytest.approx(out.tau_p + out.tau_d)


def _handler(jhurov_path, tmp_path, doc):
    path = tmp_path / "estimates.json"
    path.write_text(json.dumps(doc))
    anl = {d: {"controller": "ANL"} for d in ("x1", "x2", "x3", "x4")}
    cfg = cfg_with(jhurov_path, {"ops": {"params_file": str(path)}, "control": {"dof": anl}})
    target = Target(cfg)  # as at start: every estimate is its psi0
    return CommandHandler(target, cfg.ops), target, path


GOOD = [266.0, 1173.0, 0.0, -2.0]


@pytest.mark.parametrize(
    ("doc", "words"),
    [
        ({"vehicle": "JHUROV", "psi": {"x1": [1e300, 1e300, 0, 1e300]}}, "x1: m = 1e+300"),
        ({"vehicle": "JHUROV", "psi": {"x1": GOOD, "x3": [-500, -2000, 0, 0]}}, "x3: m = -500"),
        ({"vehicle": "other ROV", "psi": {"x1": GOOD}}, "saved for vehicle 'other ROV'"),
    ],
)
def test_saved_estimates_out_of_range_or_of_another_vehicle_are_refused(
    jhurov_path, tmp_path, caplog, doc, words
):
    h, target, path = _handler(jhurov_path, tmp_path, doc)
    before = target.core.controller.psi.copy()
    with (
        caplog.at_level(logging.WARNING, logger="rovd.ops.messages"),
        pytest.raises(Exception, match="configured initial estimates") as e,
    ):
        h.params.load(path)
    assert words in str(e.value.message)
    np.testing.assert_array_equal(target.core.controller.psi, before)  # nothing set
    warn = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert warn and words in warn[0].getMessage()
    assert "starting from the configured initial estimates" in warn[0].getMessage()


def test_saved_estimates_in_range_load(jhurov_path, tmp_path):
    h, target, path = _handler(jhurov_path, tmp_path, {"vehicle": "JHUROV", "psi": {"x1": GOOD}})
    assert h.params.load(path) == ["x1"]
    assert target.core.controller.psi[0].tolist() == GOOD


def test_params_set_out_of_range_is_refused_and_changes_nothing(jhurov_path, tmp_path, caplog):
    h, target, _ = _handler(jhurov_path, tmp_path, {"vehicle": "JHUROV", "psi": {}})
    before = target.core.controller.psi.copy()
    raw = {"cmd": "params", "action": "set", "dof": "x3", "psi": [1600.0, -1.0, 0.0, 0.0]}
    with caplog.at_level(logging.WARNING, logger="rovd.ops.messages"):
        r = h.handle(json.dumps(raw), None, 0.0)
    assert r["error"]["code"] == "refused" and "d_q = -1 outside" in r["error"]["message"]
    np.testing.assert_array_equal(target.core.controller.psi, before)
    assert any("d_q = -1" in rec.getMessage() for rec in caplog.records)
    with pytest.raises(ValueError, match="x3: m = -1"):
        target.core.set_psi("x3", [-1.0, 0.0, 0.0, 0.0])  # the core refuses it too
