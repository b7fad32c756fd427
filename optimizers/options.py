"""Turning configured values into optimizer options: enums, option dataclasses, seeds."""

from __future__ import annotations

import dataclasses
import enum
import secrets
from typing import Any

import numpy as np

from supportless.framework.errors import ConfigError

__all__ = ["choose", "check_positive_int", "resolve_seed", "build_options"]


def choose(enum_type: type[enum.Enum], value: Any, option: str) -> Any:
    """Convert a configured string to a member of ``enum_type``.

    Raises
    ------
    ConfigError
        One line naming the option and listing the valid values.
    """
    if isinstance(value, enum_type):
        return value
    try:
        return enum_type(value)
    except ValueError:
        valid = ", ".join(repr(member.value) for member in enum_type)
        raise ConfigError(f"invalid {option} {value!r}; valid values: {valid}", f"set {option} to one of {valid}") from None


def check_positive_int(name: str, value: Any, allow_none: bool = True) -> None:
    if value is None and allow_none:
        return
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ConfigError(f"{name} must be a positive integer, got {value!r}", f"set {name} to an integer >= 1")


def resolve_seed(seed: int | np.random.Generator | None) -> int:
    """The integer seed of a run: ``seed`` itself, one drawn from a Generator, or fresh entropy.

    The returned integer is stored in the result so that any run, even one started
    with ``seed=None``, can be repeated exactly.
    """
    if seed is None:
        return secrets.randbits(63)
    if isinstance(seed, np.random.Generator):
        return int(seed.integers(0, 2**63))
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed < 2**63:
        raise ConfigError(f"seed must be an integer in [0, 2**63), got {seed!r}", "set seed to a non-negative integer")
    return int(seed)


def build_options(options_type: type, registry_name: str, given: dict[str, Any]) -> Any:
    """Instantiate the frozen options dataclass ``options_type`` from keyword options.

    Unknown names raise ConfigError listing the valid ones (a TypeError would not
    tell a config author what to write).
    """
    valid = [f.name for f in dataclasses.fields(options_type)]
    unknown = sorted(set(given) - set(valid))
    if unknown:
        raise ConfigError(
            f"unknown option(s) {', '.join(unknown)} for optimizer {registry_name}; valid options: {', '.join(valid)}",
            "remove or rename the option",
        )
    return options_type(**given)
