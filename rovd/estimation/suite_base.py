"""What every sensor suite's estimator offers the daemon, written once.

A suite (``[estimation] suite``, :func:`rovd.estimation.make_estimator`) turns its sensors'
measurements into a :class:`~rovd.estimation.estimator.VehicleState`. The daemon, the status
and the bench ask each the same questions, answered here by the rules every suite shares: the
one freshness rule (:mod:`.freshness`), the suspect rule (:mod:`.beliefs`), and the intake of
the latest measurement per sensor, each exactly once. A suite supplies ``ingest`` and ``state``
and sets ``freshness``, ``beliefs`` and ``_last_t`` in its constructor.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping
from typing import TYPE_CHECKING

from rovd.drivers.measurement import Measurement
from rovd.estimation.beliefs import Belief, Beliefs
from rovd.estimation.freshness import Freshness, Verdict

if TYPE_CHECKING:
    from rovd.estimation.estimator import VehicleState


class SuiteEstimator:
    """Base of the suites' estimators: freshness, beliefs and the measurement intake."""

    freshness: Freshness
    beliefs: Beliefs
    _last_t: dict[str, float]

    # ---- freshness (the one rule, :mod:`.freshness`) -------------------------------------

    def verdict(self, sensor: str, now: float) -> Verdict:
        """Freshness of ``sensor`` at ``now``: stale or not, why, ages."""
        return self.freshness.verdict(sensor, now)

    def stale_sensors(self, names: Iterable[str], now: float) -> list[str]:
        """The sensors among ``names`` that are stale (silent or frozen) at ``now``."""
        return self.freshness.stale(names, now)

    # ---- beliefs (the suspect rule, :mod:`.beliefs`) -------------------------------------

    def suspect_sensors(self, names: Iterable[str], now: float) -> dict[str, str]:
        """The sensors among ``names`` whose output is physically impossible as of their latest
        measurement (before ``now``), each with the reason."""
        return self.beliefs.suspect_sensors(names)

    def belief(self) -> Belief:
        """Heading offset, gate refusals, restarts and suspect sensors (see :class:`Belief`)."""
        return self.beliefs.belief()

    # ---- input and output -----------------------------------------------------------------

    def update(self, measurements: Mapping[str, Measurement | None], now: float) -> VehicleState:
        """Take each sensor's latest measurement (new ones only) and return the state at ``now``."""
        for name, m in measurements.items():
            if m is None:
                continue
            last = self._last_t.get(name)
            if last is None or m.t > last:
                self.ingest(m)
        return self.state(now)

    def ingest(self, m: Measurement) -> None:  # pragma: no cover - each suite has its own
        """Process one measurement (each exactly once, in arrival order per sensor)."""
        raise NotImplementedError

    def state(self, now: float) -> VehicleState:  # pragma: no cover - each suite has its own
        """The state at ``now`` [s], every filter extrapolated to it (no filter is changed)."""
        raise NotImplementedError
