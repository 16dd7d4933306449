"""Parts of the daemon's status reply (``rovctl status``): the estimator's beliefs, each sensor.

Read on the loop's thread between ticks (the status command is applied at a tick boundary), so
the numbers are the last tick's.
"""

from __future__ import annotations

from typing import Any

from rovd import DOFS
from rovd.estimation import DvlUsblEstimator, Estimator


def belief_status(estimator: Estimator | DvlUsblEstimator) -> dict[str, Any]:
    """The estimator's beliefs: heading offset and its last correction [rad], drift resets
    (accepted, refused), gate refusals and filter restarts per DOF, suspect sensors; and, from
    the last tick's state, each DOF's position σ [m | rad] (null where not estimated), the DOFs
    that are degraded and why, and those the estimator itself holds invalid and why."""
    belief = estimator.belief()
    state = estimator.last_state
    return {
        "suite": estimator.config.suite,
        "sigma": {} if state is None else dict(zip(DOFS, state.sigma.tolist(), strict=True)),
        "degraded": {} if state is None else dict(state.degraded),
        "why_invalid": {} if state is None else dict(state.why_invalid),
        "heading_offset": belief.heading_offset,
        "heading_correction": belief.heading_correction,
        "compass_disagreement": belief.compass_disagreement,
        "gyro_resets": belief.resets,
        "gyro_resets_refused": belief.resets_refused,
        "gate_refused": dict(zip(DOFS, belief.refused, strict=True)),
        "filter_restarts": dict(zip(DOFS, belief.restarts, strict=True)),
        "suspect": belief.suspect,
    }


def sensor_status(
    estimator: Estimator | DvlUsblEstimator, name: str, driver: Any, now: float
) -> dict[str, Any]:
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
