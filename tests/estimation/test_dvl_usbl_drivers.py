"""The DVL/USBL suite on the drivers' own output: bytes from the encoders the bench's emulators
use (wrz and wrp reports, GGA with its UTC time, $VNYMR), decoded by the drivers, estimated. What
the contract says reaches the estimator does: NaN without bottom lock, the fix's age from its
UTC, the dead-reckoning report ignored, the gyro rate."""

from __future__ import annotations

import math

import numpy as np
from rovd.drivers.ahrs import AhrsDriver, encode_vnymr
from rovd.drivers.dvl import DvlDriver, encode_wrp, encode_wrz
from rovd.drivers.geodesy import LocalTangentPlane
from rovd.drivers.paro import ParoDriver, encode_reply
from rovd.drivers.usbl import UsblDriver, encode_gga

from tests.estimation.dvl_usbl_sim import make, settings

LAT0, LON0 = 47.6, -122.3
EPOCH = 1_700_000_000.0  # Unix UTC of the bench's t = 0
RHO, G, ATM = 998.0, 9.80665, 101_325.0


def test_the_drivers_output_runs_the_suite():
    dvl = DvlDriver("loop://", check_version=False)
    usbl = UsblDriver("loop://", origin_lat=LAT0, origin_lon=LON0)
    usbl.utc_of = lambda t: EPOCH + t  # the lock-step bench's clock
    ahrs = AhrsDriver("loop://")
    paro = ParoDriver("loop://")
    plane = LocalTangentPlane(LAT0, LON0)
    est = make(settings(dvl_mount_yaw=0.0))
    rng = np.random.default_rng(3)
    latency, lost = 0.6, (30.0, 36.0)
    queue: list[tuple[float, object, bytes]] = []
    psi, speed = 0.5, 0.2  # cruising north-east-ish along the heading
    for k in range(int(45.0 / 0.01)):
        t = k * 0.01
        n, e = speed * t * math.cos(psi), speed * t * math.sin(psi)
        if k % 10 == 0:
            ok = not lost[0] <= t < lost[1]
            us = int((EPOCH + t) * 1e6)
            v = speed + rng.normal(0, 0.01)
            cov = [1e-4, 0, 0, 0, 1e-4, 0, 0, 0, 1e-4]
            queue.append((t, dvl, encode_wrz(v, 0.0, 0.0, ok, 8.0, 0.01, cov, us, us, 100.0)))
        if k % 20 == 5:  # its dead-reckoning report in between: not a velocity
            queue.append((t, dvl, encode_wrp(t, 9.0, 9.0, 0.0, 1.0, 0.0, 0.0, 30.0)))
        if k % 100 == 0:  # fix at t, arriving 0.6 s later, its UTC time of day inside
            lat, lon, _ = plane.to_geodetic(n + rng.normal(0, 0.15), e + rng.normal(0, 0.15), 0)
            frame = encode_gga(lat, lon, (EPOCH + t) % 86400.0)
            queue.append((t + latency, usbl, frame))
        if k % 2 == 0:
            yaw = math.degrees(psi + rng.normal(0, 0.001))
            queue.append((t, ahrs, encode_vnymr(yaw, 0.0, 0.0, gyro=(0.0, 0.0, 0.001))))
        if k % 12 == 0:
            pa = ATM + RHO * G * (10.0 + rng.normal(0, 0.005))
            queue.append((t, paro, encode_reply(pa)))
        for item in [q for q in queue if q[0] <= t + 1e-9]:
            queue.remove(item)
            for m in item[1].feed(item[2], item[0]):  # type: ignore[attr-defined]
                est.ingest(m)
        s = est.state(t)
        if k == 2900:
            assert np.hypot(s.x[0] - n, s.x[1] - e) < 0.1 and s.valid.all()
            assert abs(s.v[0] - speed) < 0.02 and abs(s.v[1]) < 0.02  # surge, not sway
            assert s.x_dot[3] == 0.001  # the gyro's rate, not the filter's
            assert s.degraded == {}
        if k == 3500:  # no bottom lock: NaN from the driver, never a zero velocity
            assert s.degraded["x1"] == "dvl: no bottom lock, position from USBL fixes alone"
            assert s.valid[:2].all() and abs(s.v[0] - speed) < 0.05
    assert est.counts["usbl_age_out_of_range"] == 0  # every age came from the GGA time
    assert abs(est.horizontal.hist[-1].t - (44.9 - 0.1)) < 0.2
    assert np.hypot(s.x[0] - n, s.x[1] - e) < 0.15  # degraded at most as recovering
    assert s.degraded.get("x1", "dvl: velocity back").startswith("dvl: velocity back")
    assert est.horizontal.rejected == 0
    degraded = [e for _, e in est.events if e.startswith("x1, x2 degraded")]
    assert degraded[0] == "x1, x2 degraded: dvl: no bottom lock, position from USBL fixes alone"
    assert all("recovering" in e for e in degraded[1:])  # then, lock back, recovering
