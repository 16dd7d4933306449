"""The CLI tests use the operations tests' fake daemon config."""

from tests.ops.conftest import cfg

__all__ = ["cfg"]
