"""Configuration: the shipped file loads, each kind of bad value is refused by file and path."""

import math

import pytest

from rovd.config import ConfigError, load_config


def write(tmp_path, text: str, name="bad.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def with_change(jhurov_path, tmp_path, old: str, new: str):
    text = jhurov_path.read_text()
    assert old in text, old
    return write(tmp_path, text.replace(old, new, 1))


def test_shipped_config_is_the_paper(jhurov_path):
    cfg = load_config(jhurov_path)
    assert cfg.vehicle.model["x1"].psi == (266.3, 1173.4, 0.0, -1.96)
    assert cfg.vehicle.model["x4"].psi == (98.04, 187.1, 0.0, 0.1197)
    x3 = cfg.control.dof["x3"]
    assert (x3.kp, x3.kd, x3.gamma) == (600.0, 800.0, (5e4, 5e6, 0.0, 1.0))  # Tables VI, VII
    assert cfg.trajectory["x4"].amplitude == pytest.approx(math.radians(45))
    sim_x1 = cfg.sim_control("x1")  # Table IV differs from Table VII in γ4 only
    assert sim_x1.gamma == (5000.0, 1e5, 0.0, 0.1)
    assert cfg.control.dof["x1"].gamma[3] == 0.01


def test_lumped_form_is_accepted_and_converted(jhurov_path, tmp_path):
    # Table III's lumped column for x1 (alpha = 1/m, beta = -d_q/m, mu = 0, nu = -b/m).
    p = with_change(
        jhurov_path,
        tmp_path,
        "m = 266.3\nd_q = 1173.4\nd_l = 0.0\nb = -1.96",
        "alpha = 0.003755\nbeta = -4.406\nmu = 0.0\nnu = 0.007358",
    )
    m, d_q, d_l, b = load_config(p).vehicle.model["x1"].psi
    assert m == pytest.approx(266.3, rel=1e-3)
    assert d_q == pytest.approx(1173.4, rel=1e-3)
    assert d_l == 0.0
    assert b == pytest.approx(-1.96, rel=1e-3)


BAD = [
    ("m = 266.3", "m = 0.0", "vehicle.model.x1", "greater than 0"),
    ("m = 424.6", "m = -3.0", "vehicle.model.x2", "greater than 0"),
    ("d_q = 1766.84", "d_q = -1.0", "vehicle.model.x3.d_q", "greater than or equal to 0"),
    ("kp = 250.0", "kp = 0.0", "control.dof.x4.kp", "greater than 0"),
    ("kd = 800.0", "kd = nan", "control.dof.x3.kd", "finite"),
    ("rate_hz = 100.0", "rate_hz = inf", "control.rate_hz", "finite"),
    (
        "omega = 0.524",
        "omega = 0.524\nfrequency = 2.0",
        "trajectory.x3.sinusoid.frequency",
        "unknown key",
    ),
    ("kp = 500.0", 'kp = "fast"', "control.dof.x1.kp", "valid number"),
    # Strict types: no silent coercion of bools and strings into numbers, or the reverse.
    ("kp = 500.0", "kp = true", "control.dof.x1.kp", "valid number (got True)"),
    ("kp = 500.0", 'kp = "500"', "control.dof.x1.kp", "valid number (got '500')"),
    ("rate_hz = 100.0", 'rate_hz = "100"', "control.rate_hz", "valid number"),
    ("telemetry_decimation = 1", "telemetry_decimation = 1.0", "ops.telemetry_decimation", "int"),
    ("telemetry_decimation = 1", 'telemetry_decimation = "1"', "ops.telemetry_decimation", "int"),
    ("telemetry_decimation = 1", "telemetry_decimation = true", "ops.telemetry_decimation", "int"),
    ("gain_ramp_s = 1.0", "gain_ramp_s = false", "ops.gain_ramp_s", "valid number"),
    ('name = "JHUROV"', "name = 7", "vehicle.name", "valid string"),
    (
        "gamma = [5.0e4, 5.0e6, 0.0, 1.0]",
        'gamma = [5.0e4, "5e6", 0.0, 1.0]',
        "control.dof.x3.gamma.1",
        "valid number",
    ),
    ('controller = "NL"', 'controller = "PID"', "control.dof.x1.controller", "PD"),
    (
        "gamma = [5.0e4, 5.0e6, 0.0, 1.0]",
        "gamma = [5.0e4, -1.0, 0.0, 1.0]",
        "control.dof.x3.gamma.1",
        "greater than or equal",
    ),
]


@pytest.mark.parametrize(("old", "new", "path", "words"), BAD)
def test_bad_values_name_the_file_and_field(jhurov_path, tmp_path, old, new, path, words):
    p = with_change(jhurov_path, tmp_path, old, new)
    with pytest.raises(ConfigError) as err:
        load_config(p)
    msg = str(err.value)
    assert str(p) in msg
    assert path in msg
    assert words in msg


def test_strict_bools_and_ints_filling_floats(jhurov_path, tmp_path):
    p = with_change(jhurov_path, tmp_path, "enabled = false", 'enabled = "false"')
    with pytest.raises(ConfigError, match=r"ops\.curve\.enabled.*valid boolean"):
        load_config(p)
    p = with_change(jhurov_path, tmp_path, "enabled = false", "enabled = 0")
    with pytest.raises(ConfigError, match=r"ops\.curve\.enabled.*valid boolean"):
        load_config(p)
    # An int may fill a float, and a TOML array a tuple.
    p = with_change(jhurov_path, tmp_path, "kp = 500.0", "kp = 500")
    cfg = load_config(p)
    assert cfg.control.dof["x1"].kp == 500.0 and isinstance(cfg.control.dof["x1"].kp, float)
    assert isinstance(cfg.control.dof["x3"].gamma, tuple)


def test_sim_override_is_validated_with_its_path(jhurov_path, tmp_path):
    p = with_change(jhurov_path, tmp_path, "[sim.control.x1]\n", "[sim.control.x1]\nkp = -5.0\n")
    with pytest.raises(ConfigError) as err:
        load_config(p)
    assert "sim.control.x1.kp" in str(err.value)
    assert str(p) in str(err.value)


def test_mixed_or_incomplete_model_forms_are_refused(jhurov_path, tmp_path):
    p = with_change(jhurov_path, tmp_path, "b = -1.96", "b = -1.96\nalpha = 0.1")
    with pytest.raises(ConfigError, match=r"vehicle\.model\.x1.*not both"):
        load_config(p)
    p = with_change(jhurov_path, tmp_path, "d_l = 0.0\nb = -1.96\n", "")
    with pytest.raises(ConfigError, match=r"vehicle\.model\.x1"):
        load_config(p)


def test_missing_file_and_syntax_error_name_the_file(tmp_path):
    with pytest.raises(ConfigError, match=r"nope\.toml: file not found"):
        load_config(tmp_path / "nope.toml")
    p = write(tmp_path, "[vehicle\nname = 1")
    with pytest.raises(ConfigError, match=r"bad\.toml: TOML syntax error"):
        load_config(p)


def test_overlay_merges_over_the_base(jhurov_path, tmp_path):
    over = write(tmp_path, "[sim.plant.x4]\nm = 200.0\nd_q = 100.0\nd_l = 0.0\nb = 0.0\n", "o.toml")
    cfg = load_config(jhurov_path, [over])
    assert cfg.sim_plant("x4").psi == (200.0, 100.0, 0.0, 0.0)
    assert cfg.vehicle.model["x4"].psi == (98.04, 187.1, 0.0, 0.1197)
    assert cfg.sim_plant("x1") == cfg.vehicle.model["x1"]


def test_waking_early_by_half_a_period_is_refused_naming_the_field(jhurov_path, tmp_path):
    text = "[control]\nrate_hz = 2000.0\n[daemon.realtime]\nwake_early_s = 0.0003\n"
    over = write(tmp_path, text, "o.toml")
    with pytest.raises(ConfigError, match=r"o\.toml.*daemon\.realtime\.wake_early_s"):
        load_config(jhurov_path, [over])
    ok = write(tmp_path, "[control]\nrate_hz = 2000.0\n[daemon.realtime]\nwake_early_s = 0.0001\n")
    assert load_config(jhurov_path, [ok]).daemon.realtime.wake_early_s == 0.0001
    # The default follows the rate: 0.3 ms, or a quarter period at the fastest rates allowed.
    for rate, early in ((100.0, 0.0003), (5000.0, 0.00005)):
        fast = write(tmp_path, f"[control]\nrate_hz = {rate}\n", "fast.toml")
        cfg = load_config(jhurov_path, [fast])
        assert cfg.daemon.realtime.wake_early(1.0 / rate) == pytest.approx(early)


def test_a_soft_fault_that_would_let_a_heavy_vehicle_sink_is_refused(jhurov_path, tmp_path):
    over = write(tmp_path, '[daemon.failsafe]\ndepth_lost = "stop"\n', "o.toml")
    with pytest.raises(ConfigError, match=r"o\.toml.*daemon\.failsafe\.depth_lost.*heavy"):
        load_config(jhurov_path, [over])
    ok = write(tmp_path, '[daemon.failsafe]\ndepth_lost = "stop"\nallow_sinking = true\n')
    assert load_config(jhurov_path, [ok]).daemon.failsafe.depth_lost == "stop"
    light = write(
        tmp_path, '[vehicle.model.x3]\nb = 5.0\n[daemon.failsafe]\ntracking = "stop"\n', "l.toml"
    )
    assert load_config(jhurov_path, [light]).daemon.failsafe.tracking == "stop"


def test_the_safe_depth_must_lie_in_the_band_and_the_box_be_ordered(jhurov_path, tmp_path):
    over = write(tmp_path, "[daemon.failsafe]\nsafe_depth = 12.0\n", "o.toml")
    with pytest.raises(ConfigError, match=r"daemon\.failsafe\.safe_depth \(12 m\)"):
        load_config(jhurov_path, [over])
    box = write(tmp_path, "[daemon.envelope]\nbox = [[5.0, -5.0], [-1.0, 1.0]]\n", "b.toml")
    with pytest.raises(ConfigError, match=r"b\.toml.*box: the x1 range"):
        load_config(jhurov_path, [box])
    cfg = load_config(jhurov_path)
    assert cfg.daemon.envelope.bounds(0) == (-20.0, 20.0) and cfg.daemon.envelope.bounds(2) == (
        0.5,
        10.0,
    )
    assert cfg.daemon.failsafe.safe_depth_in(cfg.daemon.envelope) == 0.5
