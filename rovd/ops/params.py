"""The ``params`` command: the adaptive estimates Ψ̂ = [m, d_q, d_l, b] (eq. 9) as the operator
handles them: read, set, reset to ``psi0``, saved to and loaded from ``ops.params_file``.

Only a disabled adaptive DOF takes a new Ψ̂ (a new estimate steps τ); every estimate set or
loaded is first checked against its physical range (``RovdConfig.psi_bounds``, the adaptation's
projection), and a file is refused whole. The file is written atomically.
"""

from __future__ import annotations

import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from rovd import DOFS
from rovd.config.base import Finite
from rovd.config.vehicle import DofName
from rovd.control.core import ControlCore
from rovd.ops.messages import CommandError, ErrorCode, ParamsReq

log = logging.getLogger("rovd.command")


class ParamsFile(BaseModel):
    """``ops.params_file``: saved adaptive estimates Ψ̂ = [m, d_q, d_l, b] per DOF."""

    model_config = ConfigDict(extra="forbid")

    version: int = 1
    vehicle: str
    psi: dict[DofName, tuple[Finite, Finite, Finite, Finite]]


class Estimates:
    """The ``params`` command on the core ``core()`` returns (the daemon's, read at each use);
    ``params_file``: ``ops.params_file`` (None: save and load are refused)."""

    def __init__(self, core: Callable[[], ControlCore], params_file: str | None):
        self._core = core
        self.params_file = params_file

    @property
    def core(self) -> ControlCore:
        return self._core()

    def command(self, req: ParamsReq) -> dict[str, Any] | None:
        """Apply a ``params`` request (get, set, reset, save, load); the reply's extra fields.

        Raises:
            CommandError: the DOF is not adaptive or is enabled, an estimate out of range, no
                ``ops.params_file``, or the file could not be written or read.
        """
        if req.action == "get":
            return None
        if req.action == "save":
            path = self._path()
            try:
                self.save(path)
            except OSError as e:
                raise CommandError(ErrorCode.REFUSED, f"{path}: {e.strerror}", "action") from None
            log.info("saved adaptive estimates to %s", path)
            return {"params_file": str(path)}
        if req.action == "load":
            path = self._path()
            loaded = self.load(path)
            return {"params_file": str(path), "loaded": loaded}
        dofs = [req.dof] if req.dof is not None else self._adaptive_dofs()
        if req.action == "set":
            if req.dof is None:
                raise CommandError(ErrorCode.BAD_REQUEST, "dof: params set needs a DOF", "dof")
            if req.psi is None:
                raise CommandError(
                    ErrorCode.BAD_REQUEST, "psi: params set needs [m, d_q, d_l, b]", "psi"
                )
        for d in dofs:
            self._check_target(d)
        if req.action == "set":
            problem = self.core.cfg.psi_problem(req.dof, req.psi)
            if problem is not None:
                log.warning("refused params set %s: %s", req.dof, problem)
                raise CommandError(ErrorCode.REFUSED, f"{req.dof}: {problem}", "psi")
        for d in dofs:
            psi = req.psi if req.action == "set" else self.core.cfg.control.dof[d].psi0  # type: ignore[index]
            self.core.set_psi(d, psi)  # type: ignore[arg-type]
            log.info("%s Ψ̂ of %s: %s", req.action, d, self.core.settings(d).psi)
        return None

    def _adaptive_dofs(self) -> list[str]:
        return [d for d in DOFS if self.core.settings(d).adaptive]

    def _check_target(self, dof: str) -> None:
        settings = self.core.settings(dof)
        if not settings.adaptive:
            law = settings.law.label
            raise CommandError(
                ErrorCode.REFUSED,
                f"{dof} runs {law}, which has no adaptive estimates (AEL, ANL, εANL do)",
                "dof",
            )
        if self.core.enabled[DOFS.index(dof)]:
            raise CommandError(
                ErrorCode.REFUSED, f"{dof} is enabled: disable it first (a new Ψ̂ steps τ)", "dof"
            )

    def _path(self) -> Path:
        if not self.params_file:
            raise CommandError(ErrorCode.REFUSED, "no ops.params_file configured", "action")
        return Path(self.params_file)

    def save(self, path: Path) -> None:
        """Write every DOF's Ψ̂ to ``path`` atomically (a crash leaves the old file or the new)."""
        doc = ParamsFile(
            vehicle=self.core.cfg.vehicle.name,
            psi={d: tuple(self.core.settings(d).psi) for d in DOFS},
        )
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
        try:
            with os.fdopen(fd, "w") as f:
                f.write(doc.model_dump_json(indent=2) + "\n")
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def load(self, path: Path) -> list[str]:
        """Set Ψ̂ of every adaptive, disabled DOF from ``path``; the DOFs set.

        The file must be this vehicle's and every estimate in it inside its physical range
        (``RovdConfig.psi_bounds``, the adaptation's projection), else it is refused whole.

        Raises:
            CommandError: unreadable file, one that fails validation, another vehicle's, or an
                estimate out of range (nothing is set; logged at WARNING with the value).
        """
        try:
            doc = ParamsFile.model_validate_json(path.read_bytes())
        except OSError as e:
            raise CommandError(ErrorCode.REFUSED, f"{path}: {e.strerror}", "action") from None
        except ValidationError as e:
            first = e.errors(include_url=False)[0]
            where = ".".join(map(str, first["loc"]))
            raise CommandError(
                ErrorCode.REFUSED, f"{path}: {where}: {first['msg']}", "action"
            ) from None
        cfg = self.core.cfg
        problem = None
        if doc.vehicle != cfg.vehicle.name:
            problem = f"saved for vehicle {doc.vehicle!r}, this is {cfg.vehicle.name!r}"
        else:
            for d, psi in doc.psi.items():
                why = cfg.psi_problem(d, psi)
                if why is not None:
                    problem = f"{d}: {why} (vehicle.bounds)"
                    break
        if problem is not None:
            self._refuse(path, problem)
        done = []
        for d, psi in doc.psi.items():
            if self.core.settings(d).adaptive and not self.core.enabled[DOFS.index(d)]:
                self.core.set_psi(d, psi)
                done.append(d)
        log.info("loaded Ψ̂ of %s from %s", ",".join(done) or "no DOF", path)
        return done

    def _refuse(self, path: Path, problem: str) -> None:
        """Log and raise the refusal of a parameter file; nothing has been set."""
        at_psi0 = all(
            np.array_equal(settings.psi, self.core.cfg.control.dof[d].psi0)  # type: ignore[index]
            for d in DOFS
            if (settings := self.core.settings(d)).adaptive
        )
        keep = (
            "starting from the configured initial estimates (control.dof.*.psi0)"
            if at_psi0
            else "the estimates in use are kept"
        )
        log.warning("refused saved estimates %s: %s; %s", path, problem, keep)
        raise CommandError(ErrorCode.REFUSED, f"{path}: {problem}; {keep}", "action")
