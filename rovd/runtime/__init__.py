"""The running daemon: the fixed-rate asyncio loop (``daemon``), its clocks, real-time options,
signal handling, logging format and the run log."""
