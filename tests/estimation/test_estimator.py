"""The Estimator end to end: a moving vehicle, sensor bytes from the encoders at Table V rates
and precisions, decoded by the drivers, estimated at the 100 Hz control rate."""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, field

import numpy as np
import pytest
from rovd.drivers.kvh import KvhDriver, encode_attitude, encode_hdt
from rovd.drivers.ln200 import GYRO_SCALE, Ln200Driver, encode_frame
from rovd.drivers.paro import ParoDriver, encode_reply
from rovd.drivers.sharps import SharpsDriver, encode_psimssb

from rovd.config import EstimationConfig, load_config
from rovd.estimation import Estimator
from rovd.estimation.freshness import FreshnessRule
from rovd.frames import world_to_body

RHO, G, ATM = 998.0, 9.80665, 101_325.0
DRIFT = math.radians(1.0) / 60.0  # LN-200 heading drift [rad/s]
W = 0.3925


def truth(t: float) -> tuple[np.ndarray, np.ndarray]:
    """World positions and world rates of the Table VI trajectories (heading offset 0.3 rad)."""
    x = np.array(
        [
            0.5 * math.cos(W * t),
            0.25 * math.cos(W * t),
            5.0 + 0.2 * math.cos(0.524 * t),
            0.3 + 0.785 * math.cos(W * t),
        ]
    )
    xd = np.array(
        [
            -0.5 * W * math.sin(W * t),
            -0.25 * W * math.sin(W * t),
            -0.2 * 0.524 * math.sin(0.524 * t),
            -0.785 * W * math.sin(W * t),
        ]
    )
    return x, xd


@dataclass
class Bench:
    """Sensor emulation at Table V rates; bytes go through the real decoders."""

    rng: np.random.Generator
    sharps_until: float = math.inf
    drivers: dict = field(default_factory=dict)
    _ln_counts: int = 0
    _ln_seq: int = 0

    def __post_init__(self) -> None:
        self.drivers = {
            "sharps": SharpsDriver("loop://"),
            "paro": ParoDriver("loop://", water_density=RHO, gravity=G, atmosphere_pa=ATM),
            "kvh": KvhDriver("loop://"),
            "ln200": Ln200Driver("loop://"),
        }

    def gyro_heading(self, t: float) -> float:
        return truth(t)[0][3] - 0.3 - 1.0 + DRIFT * t  # misaligned by 1.3 rad at start

    def emit(self, k: int, t: float) -> None:
        """Sensor output at tick k (100 Hz): SHARPS 10 Hz, Paro 8 Hz (every 12.5 ticks), KVH
        and LN-200 20 Hz."""
        x, _ = truth(t)
        n = self.rng.normal
        if k % 10 == 0 and t < self.sharps_until:
            frame = encode_psimssb(x[0] + n(0, 0.005), x[1] + n(0, 0.005), x[2] + n(0, 0.005))
            self.drivers["sharps"].feed(frame, t)
        if k == 0 or (k * 8) // 100 != ((k - 1) * 8) // 100:
            p = ATM + RHO * G * (x[2] + n(0, 0.007))
            self.drivers["paro"].feed(encode_reply(p), t)
        if k % 5 == 0:
            kvh = x[3] + n(0, math.radians(0.5))
            self.drivers["kvh"].feed(encode_hdt(kvh) + encode_attitude(0.01, -0.02, kvh), t)
            target = round(self.gyro_heading(t) / GYRO_SCALE)
            dz = (target - self._ln_counts) * GYRO_SCALE
            self._ln_counts = target
            self._ln_seq += 1
            self.drivers["ln200"].feed(encode_frame((0.0, 0.0, dz), seq=self._ln_seq), t)

    def latest(self) -> dict:
        return {name: d.latest for name, d in self.drivers.items()}


def _run(est: Estimator, bench: Bench, duration: float):
    rows = []
    for k in range(int(duration * 100)):
        t = k / 100.0
        bench.emit(k, t)
        rows.append((t, est.update(bench.latest(), t)))
    return rows


def test_state_tracks_truth_in_all_dofs() -> None:
    est = Estimator(EstimationConfig())
    bench = Bench(np.random.default_rng(5))
    rows = _run(est, bench, 240.0)
    ex, ev = [], []
    for t, s in rows:
        if t < 20.0:
            continue
        assert s.all_valid, (t, s.valid)
        x, xd = truth(t)
        u, v = world_to_body(xd[0], xd[1], x[3])
        ex.append(s.x - x)
        ev.append(s.v - np.array([u, v, xd[2], xd[3]]))
    ex_rms = np.sqrt(np.mean(np.square(ex), axis=0))
    ev_rms = np.sqrt(np.mean(np.square(ev), axis=0))
    assert ex_rms[:2] == pytest.approx([0, 0], abs=0.005)  # SHARPS 5 mm
    assert ex_rms[2] < 0.01  # depth 7 mm, filtered and lag-compensated
    assert np.max(np.abs(np.array(ex)[:, 3])) < math.radians(1.5)  # drift bounded by the reset
    assert ev_rms[:3] == pytest.approx([0, 0, 0], abs=0.02)
    assert ev_rms[3] < 0.005
    assert est.gyro_reset is not None and est.gyro_reset.resets >= 4
    last = rows[-1][1]
    assert last.pitch == pytest.approx(math.radians(0.01 * 180 / math.pi), abs=math.radians(0.06))
    assert last.roll == pytest.approx(-0.02, abs=math.radians(0.06))


def test_validity_alignment_and_staleness() -> None:
    est = Estimator(EstimationConfig(), {"sharps": FreshnessRule(0.5)})
    bench = Bench(np.random.default_rng(6), sharps_until=30.0)
    rows = dict(_run(est, bench, 32.0))
    first = rows[0.0]
    assert not first.valid[3]  # LN-200 heading not yet aligned to the KVH
    assert not first.valid[0] and not first.valid[1]  # no heading: no body frame
    s = rows[29.0]
    assert s.all_valid
    s = rows[31.0]  # SHARPS silent since t = 29.9
    assert list(s.valid) == [False, False, True, True]
    assert s.age[0] == pytest.approx(31.0 - 29.9, abs=1e-9)
    assert math.isfinite(s.x[0])  # the estimate is still reported, flagged invalid


def test_each_measurement_used_once() -> None:
    est = Estimator()
    d = SharpsDriver("loop://")
    d.feed(encode_psimssb(1.0, 2.0, 3.0), 1.0)
    for now in (1.0, 1.01, 1.02):
        est.update({"sharps": d.latest, "paro": None}, now)
    assert est.kf["x1"].accepted == 1


def test_kvh_heading_source_unwraps_through_north() -> None:
    est = Estimator(EstimationConfig(heading_source="kvh"))
    d = KvhDriver("loop://")
    heading = math.radians(355.0)
    for k in range(200):  # turning at +5 deg/s through 360 deg
        t = k * 0.05
        d.feed(encode_hdt(heading + math.radians(5.0) * t), t)
        s = est.update({"kvh": d.latest}, t)
    assert s.valid[3]
    assert s.x[3] == pytest.approx(math.radians(-5.0 + 5.0 * 9.95), abs=math.radians(1.0))
    assert s.v[3] == pytest.approx(math.radians(5.0), rel=0.05)


def test_from_shipped_config() -> None:
    cfg = load_config("config/jhurov.toml")
    est = Estimator.from_config(cfg)
    for name, rule in cfg.sensors.freshness_rules().items():
        assert est.freshness.sensors[name].rule == FreshnessRule(**rule)
    assert est.depth_filter.filter.cutoff_hz == 1.0 and est.depth_filter.filter.sample_rate_hz == 8
    assert est.gyro_reset is not None and est.gyro_reset.interval_s == 60.0


def test_a_depth_jump_makes_the_paro_suspect_and_x3_invalid_until_consistent_again() -> None:
    """A depth 0.3 m off for 1 s (8 samples) at rest: x3's 0.29 m/s² bound cannot reach it in
    that time; the sensor is suspect from the fifth sample, x3 not valid, one WARNING; after,
    the samples agree with the track again."""
    cfg = load_config("config/jhurov.toml")
    est = Estimator.from_config(cfg)
    d = ParoDriver("loop://", water_density=RHO, gravity=G, atmosphere_pa=ATM)
    rng = np.random.default_rng(2)
    rows = []
    for k in range(120):  # 8 Hz for 15 s
        t = k / 8.0
        depth = 5.0 + rng.normal(0.0, 0.007) + (0.3 if 80 <= k < 88 else 0.0)
        d.feed(encode_reply(ATM + RHO * G * depth), t)
        s = est.update({"paro": d.latest}, t)
        rows.append((k, bool(s.valid[2]), est.suspect_sensors(["paro", "sharps"], t), s.x[2]))
    assert all(v and not sus for k, v, sus, _ in rows if 20 <= k < 84)
    suspect = [k for k, _, sus, _ in rows if sus]
    assert suspect and suspect[0] == 84 and suspect[-1] == 87  # the fifth sample, to the end
    assert all(not v for k, v, _, _ in rows if 84 <= k <= 87)
    assert "x3: 5 fixes in a row unreachable" in rows[84][2]["paro"]
    assert all(abs(x - 5.0) < 0.05 for k, _, _, x in rows if k >= 20)  # never adopted
    assert all(v for k, v, _, _ in rows if k >= 88)
    warnings = [e for lvl, e in est.events if lvl == logging.WARNING]
    assert len(warnings) == 1 and warnings[0].startswith("paro suspect (x3: ")
    assert any(lvl == logging.INFO and "paro consistent again" in e for lvl, e in est.events)
    b = est.belief()
    assert b.refused[2] == 8 and b.restarts == (0, 0, 0, 0) and b.suspect == {}


class GapBench(Bench):
    """The LN-200's frames from ``gap`` lost (their angle with them), the vehicle turning."""

    gap: tuple[float, float] = (40.0, 41.0)

    def emit(self, k: int, t: float) -> None:
        if k % 5 == 0 and self.gap[0] <= t < self.gap[1]:
            self._ln_counts = round(self.gyro_heading(t) / GYRO_SCALE)  # the angle is lost
            self._ln_seq += 1
            kvh = truth(t)[0][3] + self.rng.normal(0, math.radians(0.5))
            self.drivers["kvh"].feed(encode_hdt(kvh) + encode_attitude(0.01, -0.02, kvh), t)
            return
        super().emit(k, t)


def test_a_gap_in_the_gyro_heading_re_aligns_it_instead_of_blaming_the_compass() -> None:
    """The LN-200 silent for 1 s while the vehicle turns: the integral lost that rotation, so
    the compass-gyro difference jumps. That is the gyro's continuity lost, not a wrong compass:
    the heading is re-aligned, absolutely, as at the start."""
    est = Estimator(EstimationConfig())
    rows = dict(_run(est, GapBench(np.random.default_rng(8)), 50.0))
    assert not any("kvh suspect" in e for _, e in est.events)
    assert any("ln200: back after a gap" in e for _, e in est.events)
    assert not rows[41.1].valid[3]  # re-aligning: 20 compass samples
    assert all(s.valid[3] for t, s in rows.items() if t >= 42.5)
    err = [abs(s.x[3] - truth(t)[0][3]) for t, s in rows.items() if t >= 42.5]
    assert max(err) < math.radians(1.5)


def test_a_sensor_back_from_a_frozen_spell_restarts_its_filter_not_a_suspect() -> None:
    """The SHARPS repeats one fix for 1.5 s while the vehicle moves on at 0.3 m/s: the filter
    took the repeats as a vehicle at rest, so the live fixes after the spell are judged against
    no track at all: they restart the filter instead of making the sensor suspect."""
    est = Estimator(accel_max={"x1": 1.88, "x2": 1.88, "x3": 0.29, "x4": 1.46})
    d = SharpsDriver("loop://")
    rng = np.random.default_rng(1)
    frozen = None
    for k in range(100):  # 10 Hz
        t = k / 10.0
        x = 0.3 * t
        frame = encode_psimssb(x + rng.normal(0, 0.005), 0.0, 3.0)
        if 50 <= k < 65:
            frame = frozen = frozen or frame  # the same bytes again
        d.feed(frame, t)
        est.update({"sharps": d.latest}, t)
    assert not any("suspect" in e for _, e in est.events), est.events
    assert est.kf["x1"].predict(9.9)[0] == pytest.approx(0.3 * 9.9, abs=0.02)
