"""Pick a thruster backend by its config name (lazy: a backend's module loads only if asked).

Not only CAN: ``pwm`` is the sysfs PWM backend of :mod:`rovd.drivers.pwm` (ESCs), behind the
same :class:`~.base.ThrusterBackend` seam; each class builds itself from the whole thrusters
config (:meth:`~.base.ThrusterBackend.from_config`), taking the link it needs.
"""

from __future__ import annotations

import importlib
from typing import Any

from .base import BackendParams, ThrusterBackend

BACKENDS: dict[str, tuple[str, str]] = {
    "cia402": ("rovd.drivers.can.cia402", "Cia402Backend"),
    "loopback": ("rovd.drivers.can.loopback", "LoopbackBackend"),
    "pwm": ("rovd.drivers.pwm.backend", "PwmBackend"),
    "vesc": ("rovd.drivers.can.vesc", "VescBackend"),
}
"""Backend name → (module, class); each class has ``from_config(cfg, **kwargs)``."""


def make_backend(cfg: BackendParams, **kwargs: Any) -> ThrusterBackend:
    """The backend ``cfg.backend`` for ``cfg.unit`` on its link (rovd's ThrustersConfig fits).

    ``kwargs`` go to the backend (e.g. ``clock=``). Raises ValueError for an unknown name.
    """
    try:
        module, name = BACKENDS[cfg.backend]
    except KeyError:
        raise ValueError(
            f"unknown thruster backend {cfg.backend!r}; available: {sorted(BACKENDS)}"
        ) from None
    cls: type[ThrusterBackend] = getattr(importlib.import_module(module), name)
    return cls.from_config(cfg, **kwargs)
