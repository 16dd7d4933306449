"""Operations: the JSON command interface (messages, handler, ZeroMQ server), telemetry and
systemd notification, hooked into the daemon's tick by ``operations.Operations``."""
