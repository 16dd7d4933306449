"""Which sensors the estimator does not believe, why, and what changed (the suspect rule's
bookkeeping; the rule itself is the filters': :mod:`.velocity`'s physics gate and
:mod:`.gyro_reset`'s drift bound).

A sensor is **suspect** while a filter it feeds calls its fixes physically impossible (or, for
the KVH, while the gyro reset calls the compass impossible). Each change becomes an event for
the daemon to log: a WARNING when a sensor becomes suspect or a filter adopts a relocation, INFO
when it is consistent again or a drift reset is refused.
"""

from __future__ import annotations

import logging
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

from rovd import SENSORS
from rovd.estimation.gyro_reset import GyroDriftReset
from rovd.estimation.velocity import KalmanVelocity

_DOFS = ("x1", "x2", "x3", "x4")
_UNITS = ("m", "m", "m", "rad")


@dataclass(slots=True)  # not frozen: built on every logged tick, and frozen costs 2x
class Belief:
    """What the estimator believes about its sensors (status, telemetry, run log; plain numbers).

    heading_offset: the gyro-reset offset [rad] in x4; heading_correction: the last accepted
    reset's change of it [rad]; compass_disagreement: the last check's compass - gyro mean
    minus the offset [rad]; resets_refused: drift resets refused (compass suspect); refused,
    restarts: per DOF, fixes the gate refused and filter restarts (relocations adopted);
    suspect: sensor -> reason, for the sensors suspect now.
    """

    heading_offset: float
    heading_correction: float
    compass_disagreement: float
    resets: int
    resets_refused: int
    refused: tuple[int, int, int, int]
    restarts: tuple[int, int, int, int]
    suspect: dict[str, str]

    def suspect_flags(self) -> list[bool]:
        """Per sensor of ``SENSORS``: suspect now."""
        return [n in self.suspect for n in SENSORS]


class Beliefs:
    """The suspect sensors of one estimator, from its filters.

    Args:
        kf: DOF -> its Kalman filter (x1..x4 order).
        gyro_reset: the heading's drift reset, or None.
        feeds: sensor -> the indices of the DOFs whose filters it feeds.
        dof_feeds: per DOF, the filters fed by its source sensor.
        max_rejects: DOF -> outliers in a row before its filter restarts (for the event text).
        gated: the filters' gate has a physical bound (a restart adopts a relocation).
        events: where the events go, (logging level, line), drained by the daemon.
    """

    def __init__(
        self,
        kf: Mapping[str, KalmanVelocity],
        gyro_reset: GyroDriftReset | None,
        feeds: Mapping[str, tuple[int, ...]],
        dof_feeds: Sequence[tuple[int, ...]],
        max_rejects: Mapping[str, int],
        gated: bool,
        events: list[tuple[int, str]],
    ) -> None:
        self.kf = kf
        self.gyro_reset = gyro_reset
        self._feeds = feeds
        self._dof_feeds = dof_feeds
        self._max_rejects = max_rejects
        self._gated = gated
        self.events = events
        self.suspect: dict[str, str] = {}  # sensor -> reason, suspect now

    def suspect_sensors(self, names: Iterable[str]) -> dict[str, str]:
        """The sensors among ``names`` that are suspect now, each with the reason."""
        if not self.suspect:
            return {}
        return {n: self.suspect[n] for n in names if n in self.suspect}

    def belief(self) -> Belief:
        """Heading offset, gate refusals, restarts and suspect sensors (see :class:`Belief`)."""
        gr = self.gyro_reset
        k1, k2, k3, k4 = self.kf.values()  # _DOFS order; plain numbers, no comprehension
        refused = (k1.rejected, k2.rejected, k3.rejected, k4.rejected)
        restarts = (k1.restarts, k2.restarts, k3.restarts, k4.restarts)
        suspect = dict(self.suspect) if self.suspect else {}
        if gr is None:
            return Belief(0.0, 0.0, 0.0, 0, 0, refused, restarts, suspect)
        return Belief(
            gr.offset(k4.t),
            gr.last_correction,
            gr.disagreement,
            gr.resets,
            gr.refused,
            refused,
            restarts,
            suspect,
        )

    def reasons(self, sensor: str) -> str:
        """Why ``sensor`` is suspect now ("" when it is not)."""
        why = [
            f"{_DOFS[i]}: {self.kf[_DOFS[i]].suspect_reason}"
            for i in self._feeds.get(sensor, ())
            if self.kf[_DOFS[i]].suspect
        ]
        gr = self.gyro_reset
        if sensor == "kvh" and gr is not None and gr.suspect:
            why.append(gr.suspect_reason)
        return "; ".join(why)

    def track(self, sensor: str, restarts: list[int], refused: int) -> None:
        """Events for what the latest measurement of ``sensor`` changed, given the restart
        counts of its filters and the gyro reset's refusals from before it."""
        why = self.reasons(sensor)
        was = self.suspect.get(sensor)
        idx = self._feeds.get(sensor, ())
        restarted = [
            i for i, r in zip(idx, restarts, strict=True) if self.kf[_DOFS[i]].restarts > r
        ]
        if restarted:
            if self._gated:
                jumps = [
                    f"{_DOFS[i]} {self.kf[_DOFS[i]].relocation[1]:+.3g} {_UNITS[i]} after "
                    f"{self.kf[_DOFS[i]].relocation[0]:.2f} s"
                    for i in restarted
                ]
                how = "a motion the vehicle can have made, adopted: " + ", ".join(jumps)
            else:
                how = f"{self._max_rejects[_DOFS[idx[0]]]} outliers in a row"
            self.events.append((logging.WARNING, f"{sensor}: filter restarted ({how})"))
        if why and was is None:
            dofs = [d for d, f in zip(_DOFS, self._dof_feeds, strict=True) if set(f) & set(idx)]
            what = (
                f"{', '.join(dofs)} not valid until it is consistent again"
                if dofs
                else "drift resets refused, the heading runs on the gyro"
            )
            self.events.append((logging.WARNING, f"{sensor} suspect ({why}): {what}"))
        elif not why and was is not None and not restarted:
            self.events.append((logging.INFO, f"{sensor} consistent again (was: {was})"))
        gr = self.gyro_reset
        if sensor == "kvh" and gr is not None and gr.refused > refused:
            self.events.append(
                (logging.INFO, f"gyro drift reset refused: {sensor} suspect ({why or was})")
            )
        if why:
            self.suspect[sensor] = why
        else:
            self.suspect.pop(sensor, None)
