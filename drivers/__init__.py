"""Hardware I/O behind interfaces: serial sensor protocols and CAN amplifier backends.

Nothing here imports :mod:`rovd`; the daemon adapts its config to the parameters asked for.
"""
