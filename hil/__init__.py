"""The hardware-in-the-loop bench: plant simulator, sensor and amplifier emulators."""
