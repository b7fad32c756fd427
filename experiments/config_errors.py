"""Errors in the app's terms: Hydra and OmegaConf composition errors as one line, and framework errors with the config key.

Everything ends as ``error: <problem>. Fix: <fix>``. The framework names its
own objects (``VolumeOptions.edge_length``); :func:`in_config_terms` names
the config key that sets each (``volume.edge_length``), since only the app
knows it.
"""

from __future__ import annotations

import re

#: Framework object fields -> the config keys of the app that set them.
CONFIG_KEYS = {
    "VolumeOptions.": "volume.",
    "HandleSpec.count": "handles.count",
}
_FRAMEWORK_NAME = re.compile("|".join(re.escape(name) for name in CONFIG_KEYS))


def config_terms(text: str) -> str:
    """``text`` with every framework field name replaced by its config key."""
    return _FRAMEWORK_NAME.sub(lambda match: CONFIG_KEYS[match.group(0)], text)


def in_config_terms(error: BaseException) -> BaseException:
    """A SupportlessError with the config keys in its problem and fix (the same error when nothing changes)."""
    from supportless.framework.errors import SupportlessError

    if not isinstance(error, SupportlessError):
        return error
    problem, fix = config_terms(error.problem), None if error.fix is None else config_terms(error.fix)
    if problem == error.problem and fix == error.fix:
        return error
    translated = type(error)(problem, fix)
    translated.__cause__ = error.__cause__
    return translated


def one_line(error: BaseException) -> str:
    """A config error's message as one line (omegaconf's messages span several).

    Hydra wraps omegaconf's errors; the most specific message is the deepest
    cause, and its ``full_key`` names the offending key.
    """
    from omegaconf.errors import OmegaConfBaseException

    messages = []
    current: BaseException | None = error
    seen = set()
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        text = str(current).strip()
        if text:
            first = text.splitlines()[0].strip()
            if isinstance(current, OmegaConfBaseException):
                key = getattr(current, "full_key", None)
                if key and key not in first:
                    first = f"{first} (key: {key})"
            if first not in messages:
                messages.append(first)
        current = current.__cause__ or current.__context__
    return ": ".join(messages[:2]) if messages else type(error).__name__


def _schema_keys() -> list[str]:
    """Every dotted key of the config schema (experiments.schema.Config)."""
    import dataclasses

    from supportless.experiments.schema import Config

    keys: list[str] = []

    def walk(cls, prefix: str) -> None:
        for f in dataclasses.fields(cls):
            keys.append(prefix + f.name)
            default = f.default_factory() if f.default_factory is not dataclasses.MISSING else f.default
            if dataclasses.is_dataclass(default):
                walk(type(default), prefix + f.name + ".")

    walk(Config, "")
    return keys


def config_fix(error: BaseException) -> str:
    """The fix for a Hydra / OmegaConf composition error, as one line."""
    import difflib
    import re

    from supportless.experiments.shortcut import quoting_fix

    quoted = quoting_fix(error)  # a path Hydra's lexer cannot read: the quoted form that works
    if quoted:
        return quoted
    text = "\n".join(str(e) for e in _chain(error))
    missing_group = re.search(r"Could not find '([^'/]+)/([^']+)'", text)
    if missing_group:
        group = missing_group.group(1)
        options = re.findall(r"^\t(\S+)$", text.split("Available options", 1)[-1].split("Config search path", 1)[0], re.M)
        known = f"use one of {', '.join(options)}" if options else "check the option's name"
        return f"{known} ({group}=NAME; supportless run --help lists every group)"
    unknown_key = re.search(r"Key '([^']+)' (?:is )?not in '([^']+)'", text) or re.search(r"Could not override '([^']+)'", text)
    if unknown_key:
        key = re.search(r"Could not override '([^']+)'", text)
        full = key.group(1) if key else unknown_key.group(1)
        close = difflib.get_close_matches(full.lstrip("+"), _schema_keys(), n=1)
        hint = f"did you mean {close[0]}? Otherwise " if close else ""
        return f"{hint}check the key's spelling (supportless run --cfg job prints every key)"
    converted = re.search(r"could not be converted to (\w+)", text)
    if converted:
        key = re.search(r"override \+*([\w.]+)=", text)
        return f"give {key.group(1) if key else 'the key'} a value of type {converted.group(1).lower()}"
    enum_values = re.search(r"expected one of \[([^\]]+)\]", text)
    if enum_values:
        return f"use one of {enum_values.group(1)}"
    if "is not a subclass of TermConf" in text:
        return "add an energy term in an energy YAML file (see docs/plugins.md), not with +energy.terms.NAME.KEY=..."
    return "check the override's syntax and key (supportless run --help lists the groups and keys)"


def _chain(error: BaseException):
    seen = set()
    current: BaseException | None = error
    while current is not None and id(current) not in seen:
        seen.add(id(current))
        yield current
        current = current.__cause__ or current.__context__


def config_error_types() -> tuple[type[BaseException], ...]:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    return (HydraException, OmegaConfBaseException)
