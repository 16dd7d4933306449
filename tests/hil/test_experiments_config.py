"""The bench's defaults have one owner: config/hil.toml writes each beside its source, and the
model's defaults (hil/config.py) must be the same numbers, so a bench built without the file
(``HilConfig()``) is the bench the results were taken on."""

import tomllib
from pathlib import Path

import numpy as np
import pytest
from rovd.hil.config import ActuatorConfig, HilConfig
from rovd.hil.plant import ThrusterTruth
from rovd.hil.sensors import SharpsEmulator, Truth

from rovd.config import load_config
from rovd.control.allocation import Allocator

FILE = Path(__file__).resolve().parents[2] / "config" / "hil.toml"


def _leaves(d: dict, prefix: str = "") -> dict[str, object]:
    out: dict[str, object] = {}
    for k, v in d.items():
        if isinstance(v, dict) and v:
            out |= _leaves(v, f"{prefix}{k}.")
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_file_writes_every_default_and_agrees_with_the_model():
    raw = tomllib.loads(FILE.read_text())
    in_file = _leaves(raw)
    defaults = _leaves(HilConfig().model_dump())
    # What TOML cannot write (None) or an empty collection (no model error, no faults) is the
    # only thing the file may leave out.
    unwritten = {k for k, v in defaults.items() if v is None or v in ({}, [])}
    assert set(in_file) == set(defaults) - unwritten, "hil.toml and HilConfig list other fields"
    for k, v in in_file.items():
        want = defaults[k]
        got = list(v) if isinstance(v, list) else v
        want = list(want) if isinstance(want, tuple) else want
        assert got == want, f"{k}: hil.toml {got!r} but HilConfig default {want!r}"


def test_every_value_in_the_file_has_its_source_beside_it():
    """Each assignment of a physical value carries its source (a comment) on its own line."""
    for n, line in enumerate(FILE.read_text().splitlines()):
        s = line.strip()
        if not s or s.startswith(("#", "[")):
            continue
        key = s.split("=")[0].strip()
        if key in ("vehicle_config", "interface", "channel"):
            continue  # names, not physical values
        assert "#" in s, f"line {n + 1}: {key} has no source beside it"


def test_default_thruster_truth_is_the_allocators_model_exactly(jhurov_path):
    """With dead band 0, ratio 1 and no lag, the truth is the static model the daemon uses."""
    allocator = Allocator(load_config(jhurov_path).thrusters)
    truth = ThrusterTruth.of(allocator, HilConfig().actuators)
    rng = np.random.default_rng(3)
    for _ in range(20):
        i = rng.uniform(-12.0, 12.0, allocator.n)
        np.testing.assert_array_equal(truth.step(i, 0.005), allocator.forces_for(i))


def test_dead_band_and_reverse_ratio_act_on_the_truth():
    k_t, k_r = np.array([10.0, 10.0, 10.0]), np.array([7.5, 7.5, 7.5])
    truth = ThrusterTruth(k_t, k_r, ActuatorConfig(dead_band_a=0.5, reverse_ratio=0.8))
    f = truth.step(np.array([0.4, 2.5, -2.5]), 0.005)
    np.testing.assert_allclose(f, [0.0, 20.0, -2.0 * 7.5 * 0.8])


def test_sharps_latency_delays_each_fix_by_its_age():
    cfg = HilConfig(sensors={"sharps": {"latency_s": 0.1, "sigma_m": 0.0}})
    emu = SharpsEmulator(cfg, np.random.default_rng(0))
    eta, nu = np.array([1.0, 2.0, 3.0, 0.0]), np.zeros(4)
    sent = [t for k in range(0, 61) if emu.poll(Truth((t := k * 0.005), eta, nu))]
    # Fixes measured at 0.0, 0.1, 0.2 s arrive at 0.1, 0.2, 0.3 s.
    assert sent == pytest.approx([0.1, 0.2, 0.3])
