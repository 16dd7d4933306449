"""The run log's CSV row: its header (:func:`columns`) and a record's fields (:func:`csv_fields`).

One header line, then one row per logged tick, in the same order; ``rovd report`` and
``rovd logconvert`` read it back by these names.
"""

from __future__ import annotations

from rovd import DOFS, SENSORS
from rovd.records.tick import TickRecord

PER_DOF = (
    "en",
    "trk",
    "x_d",
    "v_d",
    "x",
    "v",
    "dx",
    "dv",
    "tau",
    "tau_ff",
    "tau_p",
    "tau_d",
    "sat",
    "m_hat",
    "d_q_hat",
    "d_l_hat",
    "b_hat",
)


def columns(n_thrusters: int) -> list[str]:
    """Header of the run log. t: the loop's monotonic time [s]; t_utc: the same instant as UTC
    wall-clock time [s since 1970, POSIX]; lateness_us: wake-up minus the first grid point not
    yet served (missed ticks included); compute_us: wake-up to the last setpoint sent; send_us:
    the CAN send alone; sample_age_ms: age, when the setpoints leave, of the oldest sample that
    arrived since the previous tick (NaN when none did). The estimator's beliefs after the
    currents: heading_offset, heading_correction [rad] (the gyro-reset offset in x4 and the last
    accepted reset's change of it); x*_refused, x*_restarts (fixes the Kalman gate refused and
    filter restarts so far, per DOF); suspect_<sensor> (1 while the sensor's output is
    physically impossible)."""
    cols = ["t", "t_utc", "mode", "lateness_us", "compute_us", "send_us", "sample_age_ms"]
    cols += ["missed"]
    cols += [f"{d}_{c}" for d in DOFS for c in PER_DOF]
    cols += [f"i{j}" for j in range(n_thrusters)]
    cols += ["heading_offset", "heading_correction"]
    cols += [f"{d}_refused" for d in DOFS] + [f"{d}_restarts" for d in DOFS]
    cols += [f"suspect_{n}" for n in SENSORS]
    return cols


def csv_fields(rec: TickRecord) -> list[str]:
    """The CSV row of a record, in :func:`columns` order."""
    row = [
        f"{rec.t:.6f}",
        "nan" if rec.t_utc is None else f"{rec.t_utc:.6f}",
        rec.mode,
        f"{rec.lateness_us:.1f}",
        f"{rec.compute_us:.1f}",
        f"{rec.send_us:.1f}",
        f"{rec.sample_age_ms:.3f}",
        str(rec.missed),
    ]
    for i in range(4):
        row += [
            str(int(rec.enabled[i])),
            str(int(rec.tracking[i])),
            *(
                f"{a[i]:.6g}"
                for a in (
                    rec.x_d,
                    rec.v_d,
                    rec.x,
                    rec.v,
                    rec.dx,
                    rec.dv,
                    rec.tau,
                    rec.tau_ff,
                    rec.tau_p,
                    rec.tau_d,
                )
            ),
            str(int(rec.saturated[i])),
            *(f"{p:.6g}" for p in rec.psi[i]),
        ]
    row += [f"{c:.4f}" for c in rec.currents]
    row += [f"{rec.heading_offset:.6g}", f"{rec.heading_correction:.6g}"]
    row += [str(n) for n in rec.refused] + [str(n) for n in rec.restarts]
    row += [str(int(s)) for s in rec.suspect]
    return row
