"""rovd: model-based dynamic positioning of fully actuated underwater vehicles.

Implements the decoupled per-DOF plant model and the six trajectory-tracking controllers of
Smallwood & Whitcomb, "Model-Based Dynamic Positioning of Underwater Robotic Vehicles: Theory and
Experiment", IEEE J. Oceanic Eng. 29(1), 2004. SI units and radians everywhere inside.
"""

DOFS: tuple[str, ...] = ("x1", "x2", "x3", "x4")
"""The controlled degrees of freedom of Table I: surge, sway, heave, yaw."""

DOF_NAMES: dict[str, str] = {"x1": "surge", "x2": "sway", "x3": "heave", "x4": "yaw"}

SENSORS: tuple[str, ...] = ("sharps", "paro", "kvh", "ln200", "dvl", "usbl", "ahrs", "power")
"""Every sensor rovd has a driver for, in the order of the run log's per-sensor columns: the four
of Table V (the JHUROV), then today's navigation suite (Doppler velocity log, USBL fix, AHRS) and
the supply-voltage measurement. A vehicle config enables the ones it carries."""

__all__ = ["DOFS", "DOF_NAMES", "SENSORS"]
