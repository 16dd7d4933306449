"""The campaign's cases for a DVL/USBL/AHRS vehicle (``config/hil-bluerov2-heavy.toml``).

The JHUROV's cases (``cases.all_cases``) name its SHARPS, LN-200 and CiA 402 amplifiers; a
bench that emulates the second vehicle's navigation gets these instead (``cases_for``): the
faults of the bench's ``Fault`` kinds on the DVL, USBL and AHRS lines, each with what a safe
daemon must end in (``cases.Case.expect``):

- the DVL losing the seabed (``bottom_lock``, 10 s) or its line (dropout): x1/x2 degrade
  (dead reckoning stops, the USBL fixes alone hold them), no fault (``continue``);
- a burst of USBL outliers (5 m, every fix for 5 s): the gate refuses them, control goes on;
- the USBL silent for 8 s (past its 5 s ``stale_after_s``): x1/x2 degrade to DVL dead
  reckoning, whose σ stays far under ``sigma_bound_m`` that long, so they stay valid and
  control goes on (``continue``; the suite decides validity by σ, not by the USBL's age);
- a USBL backlog (``stall``: fixes held, then sent at once): old fixes are applied at their
  time of validity or refused as too old, control goes on;
- the AHRS frozen or silent: heading lost, reported (``detect``) / its safe state;
- random bytes on the DVL line: counted and skipped (``continue``).
"""

from __future__ import annotations

from .cases import Case, sensor_case


def nav_cases() -> list[Case]:
    C = Case
    return [
        C(
            "nav/dvl-bottom-lock-10s",
            "nav",
            sensor_case("dvl", "bottom_lock", 10, 12),
            "continue",
            True,
        ),
        C("nav/dvl-silence", "nav", sensor_case("dvl", "dropout", 3, 5), "continue"),
        C(
            "nav/dvl-random-bytes",
            "nav",
            sensor_case("dvl", "garbage", 2, 3, rate_hz=20),
            "continue",
        ),
        C(
            "nav/usbl-outlier-burst-5m",
            "nav",
            sensor_case("usbl", "outlier", 5, 7, probability=1.0, magnitude=5.0),
            "continue",
            True,
        ),
        C("nav/usbl-backlog", "nav", sensor_case("usbl", "stall", 3, 5), "continue"),
        C("nav/usbl-silence", "nav", sensor_case("usbl", "dropout", 8, 10), "continue", True),
        C("nav/ahrs-frozen", "nav", sensor_case("ahrs", "frozen", 3, 4), "detect"),
        C("nav/ahrs-silence", "nav", sensor_case("ahrs", "dropout", 2, 3), "safe", True),
    ]


def cases_for(emulated: list[str]) -> list[Case]:
    """The campaign's cases for a bench emulating ``emulated`` (``HilConfig.emulate``): the
    JHUROV's when it has the SHARPS, else the DVL/USBL/AHRS vehicle's."""
    from .cases import all_cases

    return all_cases() if "sharps" in emulated else nav_cases()
