"""The lock-step bench's calendar: bench time 0 as a Unix time."""

EPOCH = 1_766_361_600.0
"""[s] Unix time of bench time 0 in a lock-step run (2025-12-22 00:00 UTC): the DVL's
microsecond stamps and the USBL's GGA time are Unix UTC, and the lock-step runner maps its
simulated stamps back with the same constant (``UsblDriver.utc_of``). The real-time bench sets
each emulator's ``epoch`` to the wall clock of its own t = 0 instead."""
