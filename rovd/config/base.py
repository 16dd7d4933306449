"""Shared pieces of the configuration models: strict base model, finite numbers, errors."""

from __future__ import annotations

import math
import tomllib
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Any

from pydantic import AfterValidator, BaseModel, ConfigDict, Field, ValidationError, model_validator


def _finite(value: float) -> float:
    if not math.isfinite(value):
        raise ValueError("must be a finite number (NaN and infinity are refused)")
    return value


Finite = Annotated[float, AfterValidator(_finite)]
"""A float that is neither NaN nor infinite."""
Positive = Annotated[Finite, Field(gt=0)]
NonNegative = Annotated[Finite, Field(ge=0)]
NonPositive = Annotated[Finite, Field(le=0)]


def _takes_tuple(annotation: Any) -> bool:
    """True if a field of this type accepts a tuple (through Optional, unions, Annotated)."""
    if annotation is tuple:
        return True
    origin = typing.get_origin(annotation)
    if origin is tuple:
        return True
    if origin is Annotated:
        return _takes_tuple(typing.get_args(annotation)[0])
    if origin is typing.Union or origin is types.UnionType:
        return any(_takes_tuple(a) for a in typing.get_args(annotation))
    return False


class StrictModel(BaseModel):
    """Base of every config model: unknown keys and silent type coercion are refused.

    Strict types: a bool is not a number (``kp = true`` is refused), a string is not a number
    nor a bool (``kp = "500"``), a float is not an int (``decimation = 2.0``); an int may fill a
    float (``kp = 600``). A TOML array fills a fixed-length tuple field (TOML has no tuples).
    """

    model_config = ConfigDict(extra="forbid", strict=True, frozen=True, validate_default=True)

    @model_validator(mode="before")
    @classmethod
    def _arrays_to_tuples(cls, data: Any) -> Any:
        if not isinstance(data, dict):
            return data
        out = None
        for name, f in cls.model_fields.items():
            key = name if name in data else f.alias
            if key in data and isinstance(data[key], list) and _takes_tuple(f.annotation):
                out = dict(data) if out is None else out
                out[key] = tuple(data[key])
        return data if out is None else out


class ConfigError(ValueError):
    """A configuration file could not be read or failed validation.

    The message names the file and, for each problem, the dotted field path, e.g.
    ``config/jhurov.toml: control.dof.x1.kp: Input should be greater than 0 (got -1.0)``.
    """

    def __init__(self, source: str, problems: list[tuple[str, str]]):
        self.source = source
        self.problems = problems
        lines = [f"{source}: {loc}: {msg}" if loc else f"{source}: {msg}" for loc, msg in problems]
        super().__init__("\n".join(lines))


def format_loc(loc: tuple[Any, ...], prefix: str = "") -> str:
    parts = [str(p) for p in loc if not (isinstance(p, str) and p.startswith("function-"))]
    path = ".".join(parts)
    return f"{prefix}.{path}" if prefix and path else (prefix or path)


def validation_problems(err: ValidationError, prefix: str = "") -> list[tuple[str, str]]:
    """Turn a pydantic error into (dotted path, message) pairs, with the offending value."""
    out = []
    for e in err.errors(include_url=False):
        msg = e["msg"].removeprefix("Value error, ")
        if e.get("type") not in ("missing", "extra_forbidden") and "input" in e:
            value = e["input"]
            if not isinstance(value, dict):
                msg = f"{msg} (got {value!r})"
        if e.get("type") == "extra_forbidden":
            msg = "unknown key"
        out.append((format_loc(e["loc"], prefix), msg))
    return out


def read_toml(path: str | Path) -> dict[str, Any]:
    """Read a TOML file; a missing file or a syntax error becomes a ConfigError naming it."""
    p = Path(path)
    try:
        with p.open("rb") as f:
            return tomllib.load(f)
    except FileNotFoundError:
        raise ConfigError(str(p), [("", "file not found")]) from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(str(p), [("", f"TOML syntax error: {e}")]) from None


def deep_merge(base: Mapping[str, Any], overlay: Mapping[str, Any]) -> dict[str, Any]:
    """Tables merge key by key; any other value in ``overlay`` replaces the one in ``base``.

    A table with a ``kind`` key (a trajectory) is one value: it replaces, never merges, since
    the keys of one kind mean nothing to another.
    """
    out = dict(base)
    for key, value in overlay.items():
        if isinstance(value, Mapping) and "kind" in value:
            out[key] = dict(value)
        elif isinstance(value, Mapping) and isinstance(out.get(key), Mapping):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = value
    return out
