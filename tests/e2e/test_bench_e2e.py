"""End to end: ``rov-hil`` and ``rovd`` as two processes over ptys and CAN frames.

Both run inside a private network namespace (``rovd.hil.netns``: ``unshare -n`` as root) where CAN
travels as python-can ``udp_multicast`` on loopback only. CI runs as root on a kernel without
SocketCAN, which is exactly the case this harness exists for.
"""

import json
import os
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from rovd.hil.metrics import read_csv

ROOT = Path(__file__).resolve().parents[2]


# The emulated drives share this host with the daemon: a host stall this long silences them for
# as long as the daemon's amplifier watch allows (3 status periods of 50 ms, less the phase of
# one), so the daemon's fault would be right and the run says nothing about what it tests.
VOID_STALL_S = 0.08


def experiment(out: Path, controller: str, traj: str, duration: float, faults=()) -> dict:
    """One two-process trial; run once more if the bench reports that its emulated drives
    stalled (the run is void, not failed); a second void run fails the test."""
    r = _experiment_once(out, controller, traj, duration, faults)
    stalls = r["bench"].get("amplifier_stalls_s", [])
    if any(s >= VOID_STALL_S for s in stalls):
        r = _experiment_once(out.with_name(out.name + "-again"), controller, traj, duration, faults)
        again = r["bench"].get("amplifier_stalls_s", [])
        assert not any(s >= VOID_STALL_S for s in again), (
            f"the emulated drives stalled in both runs ({stalls}, {again} s): host overloaded"
        )
    return r


def _experiment_once(out: Path, controller: str, traj: str, duration: float, faults) -> dict:
    if os.geteuid() != 0:
        pytest.fail("the end-to-end tests need root for a private network namespace (unshare -n)")
    cmd = [
        sys.executable,
        "-m",
        "rovd.hil.experiments.trial",
        "--controller",
        controller,
        "--traj",
        traj,
        "--duration",
        str(duration),
        "--out",
        str(out),
    ]
    for f in faults:
        cmd += ["--fault", f]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=duration + 150)
    assert p.returncode == 0, p.stdout[-1500:] + p.stderr[-3000:]
    return json.loads((out / "result.json").read_text())


def test_nl_tracks_table_vi_x1_and_beats_pd(tmp_path):
    nl = experiment(tmp_path / "nl", "NL", "x1", 30.0)
    pd = experiment(tmp_path / "pd", "PD", "x1", 30.0)
    for r in (nl, pd):
        assert r["rovd_rc"] == 0
        assert r["norms"]["x1"]["seconds"] >= 30.0  # at least 30 s of the trajectory proper
        assert r["final_truth_currents"] == [0.0] * 5  # the amplifiers' own applied current
        modes = set(read_csv(Path(r["out"]) / "run.csv")["mode"])
        assert "fault" not in modes, modes
    x_nl = nl["norms"]["x1"]["x_err"]
    x_pd = pd["norms"]["x1"]["x_err"]
    # Bound: with an exact model NL leaves only what sensing and timing add. SHARPS noise is
    # 5 mm (Table V) before filtering, and ~20 ms of sample age at the 0.2 m/s peak speed of
    # Table VI x1 costs ~4 mm; 20 mm is 4 % of the 0.5 m amplitude and well under PD's error
    # (~60 mm in simulation, §III-G).
    assert x_nl < 0.020, nl["norms"]
    assert x_nl < 0.5 * x_pd, (nl["norms"], pd["norms"])
    assert nl["norms"]["x1"]["v_err"] < pd["norms"]["x1"]["v_err"]


def test_losing_sensors_disables_dofs_then_the_heavy_vehicle_ascends(tmp_path):
    # SHARPS goes silent at 8 s of bench time: x1, x2 lose their state and are disabled (zero
    # force) while x3, x4 go on; the depth sensor follows at 14 s: with every position sensor
    # stale the heavy vehicle (b3 = -31 N) must not be left to sink at zero thrust: heave goes
    # open loop on its model's ascent force (daemon.failsafe.depth_lost = "ascend"), heading
    # holds on the gyro, and no amplifier is cut.
    r = experiment(
        tmp_path / "cut", "NL", "x1", 8.0, faults=["dropout:sharps@8", "dropout:paro@14"]
    )
    log = (Path(r["out"]) / "rovd.log").read_text()
    log = "\n".join(ln for ln in log.splitlines() if "canopen" not in ln)
    assert "x1 disabled: sharps stale" in log, log
    assert "x2 disabled: sharps stale" in log, log
    assert "x3 disabled: paro stale" in log, log
    assert "ascending open loop" in log, log
    assert not [ln for ln in log.splitlines() if "fault:" in ln], log
    run = read_csv(Path(r["out"]) / "run.csv")
    truth = read_csv(Path(r["out"]) / "truth.csv")
    i_dis = np.flatnonzero(run["x1_en"] == 0)
    i_dis = i_dis[i_dis > np.flatnonzero(run["x1_en"] > 0)[0]]  # disabled after being enabled
    assert i_dis.size and np.all(run["x1_tau"][i_dis] == 0.0)
    assert np.any(run["x3_en"][i_dis] > 0)  # heave still held while sway/surge are off
    safe = np.flatnonzero((run["mode"] == "safe") & (run["x3_en"] == 0))
    assert safe.size > 100  # the rest of the run: heave open loop
    assert np.all(run["x3_tau"][safe] < -31.01)  # more upward than its weight
    assert np.all(run["x4_en"][safe] > 0)  # the heading still held
    # The truth: the vehicle is braked within 0.2 m (Table VI heave speed, 0.05 m/s^2) and then
    # rises; the amplifiers apply current all along.
    t_safe = run["t"][safe[0]]
    after = (truth["t_mono"] > t_safe) & (truth["t_mono"] < run["t"][-1] - 0.1)  # before the stop
    z = truth["eta2"][after]
    assert z.size > 50 and z.max() - z[0] < 0.2 and z[-1] < z.max()
    applied = np.array([truth[f"i{j}"] for j in range(5)])
    assert np.all(np.abs(applied[:, after]).max(axis=0) > 0.0)
    assert r["rovd_rc"] == 0


def test_lost_amplifier_trips_the_failsafe_and_its_own_timeout_zeroes_it(tmp_path):
    # Node 3 (the lateral thruster) falls off the bus at 8 s: no heartbeat, deaf to setpoints.
    # The daemon must notice within three heartbeat periods and zero every amplifier; the lost
    # one, which no longer hears us, zeroes itself on its command timeout.
    r = experiment(tmp_path / "amp", "NL", "x1", 2.0, faults=["amplifier_loss:3@8"])
    log = (Path(r["out"]) / "rovd.log").read_text()
    # whichever stops first, its heartbeat or its status PDOs (both watched, 3 periods each)
    assert re.search(r"fault: amplifier 3: (lost \(no heartbeat|status PDOs stopped)", log), log
    assert r["final_truth_currents"] == [0.0] * 5
    run = read_csv(Path(r["out"]) / "run.csv")
    fault = np.flatnonzero(run["mode"] == "fault")
    assert fault.size and np.all(np.array([run[f"i{j}"] for j in range(5)])[:, fault] == 0.0)
