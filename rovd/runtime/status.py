"""Parts of the daemon's status reply (``rovctl status``): the estimator's beliefs, each sensor.

Read on the loop's thread between ticks (the status command is applied at a tick boundary), so
the numbers are the last tick's.
"""

from __future__ import annotations

from typing import Any

from rovd import DOFS
from rovd.estimation import Estimator


def belief_status(estimator: Estimator) -> dict[str, Any]:
    """The estimator's beliefs: heading offset and its last correction [rad], drift resets
    (accepted, refused), gate refusals and filter restarts per DOF, suspect sensors."""
    belief = estimator.belief()
    return {
        "heading_offset": belief.heading_offset,
        "heading_correction": belief.heading_correction,
        "compass_disagreement": belief.compass_disagreement,
        "gyro_resets": belief.resets,
        "gyro_resets_refused": belief.resets_refused,
        "gate_refused": dict(zip(DOFS, belief.refused, strict=True)),
        "filter_restarts": dict(zip(DOFS, belief.restarts, strict=True)),
        "suspect": belief.suspect,
    }


def sensor_status(estimator: Estimator, name: str, driver: Any, now: float) -> dict[str, Any]:
    """Sensor ``name``'s counters (its driver's), its freshness at ``now`` [s] (the estimator's
    one rule) and whether its output is physically impossible (``suspect``: the reason, or "")."""
    verdict = estimator.verdict(name, now)
    return {
        "stale": verdict.stale,
        "why": verdict.reason,
        "suspect": estimator.suspect_sensors((name,), now).get(name, ""),
        "age_s": driver.health.age(now),
        "unchanged_s": verdict.unchanged_s,
        "accepted": driver.health.accepted,
        "rejected": dict(driver.health.rejected),
        "reconnects": driver.health.reconnects,
        "last_error": driver.last_error,
    }
