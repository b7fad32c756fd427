"""The short forms of ``supportless run``: a user's own file in one obvious command.

:func:`expand_run_arguments` turns what a new user types into the Hydra
overrides the app reads:

* ``supportless run PART [OVERRIDES]``: a first argument that is an existing
  mesh file (any supported extension, any characters in its name) means
  ``mesh=file mesh.path=PART``;
* ``mesh.path=PART`` without a ``mesh=`` choice selects ``mesh=file`` (the
  built-in default shape would otherwise be optimised and the file ignored),
  and ``handles.path=RIG`` without a ``handles=`` choice ``handles=file``;
* ``mesh.path=PART`` / ``handles.path=PART`` naming an existing file whose
  name Hydra's override lexer cannot read unquoted (a space, a non-ASCII
  letter, ``=``, a comma, ...) is quoted for it.

:func:`hydra_quoted` is the quoting itself, and :func:`quoting_fix` the fix
shown when an override still fails to parse: the quoted form that works for
the user's own value, ready to paste into a shell.
"""

from __future__ import annotations

import re
import shlex
from pathlib import Path
from typing import Sequence

# Keys whose value is a file path a user types on the command line.
PATH_KEYS = ("mesh.path", "handles.path")
# A value Hydra's lexer reads unquoted as the same string (conservative: the
# characters of an ordinary POSIX path; anything else gets quoted).
_PLAIN_VALUE = re.compile(r"[A-Za-z0-9_./+@%-]+")


def _mesh_suffixes() -> tuple[str, ...]:
    from supportless.framework.meshes.mesh import SUPPORTED_SUFFIXES

    return SUPPORTED_SUFFIXES


def hydra_quoted(value: str) -> str:
    """``value`` as a double-quoted Hydra override value that reads back as ``value``.

    Hydra's quoted strings treat a backslash as an escape only before a quote
    (or a run of backslashes before one, or before the closing quote), and
    OmegaConf would resolve ``${...}`` in the value as an interpolation, so
    both are escaped.

    >>> hydra_quoted('my part ü.obj')
    '"my part ü.obj"'
    >>> hydra_quoted('say "hi".stl')
    '"say \\\\"hi\\\\".stl"'
    """
    # Backslashes right before a quote or the end are doubled; then quotes escaped.
    text = re.sub(r'(\\+)(?="|$)', lambda m: m.group(1) * 2, value)
    text = text.replace('"', '\\"')
    text = text.replace("${", "\\${")
    return f'"{text}"'


def path_override(key: str, path: str) -> str:
    """``key=path`` as Hydra reads it: unquoted when that is safe, else quoted."""
    if _PLAIN_VALUE.fullmatch(path) and "${" not in path:
        return f"{key}={path}"
    return f"{key}={hydra_quoted(path)}"


def _is_mesh_file(argument: str) -> bool:
    if argument.startswith("-"):
        return False
    path = Path(argument).expanduser()
    return path.suffix.lower() in _mesh_suffixes() and path.is_file()


def _split_override(argument: str) -> tuple[str, str] | None:
    """(key, value) of ``key=value`` for one of :data:`PATH_KEYS`, ``+`` prefixes kept in the key."""
    for key in PATH_KEYS:
        for prefix in ("", "+", "++"):
            head = f"{prefix}{key}="
            if argument.startswith(head):
                return head[:-1], argument[len(head):]
    return None


def _quoted_already(value: str) -> bool:
    return len(value) >= 2 and value[0] == value[-1] and value[0] in "'\""


def expand_run_arguments(args: Sequence[str]) -> list[str]:
    """The Hydra overrides for ``supportless run ARGS`` (see the module docstring).

    Arguments that are not one of the short forms are returned as they are.
    """
    args = list(args)
    if args and _is_mesh_file(args[0]):
        # Beside the other overrides: Hydra's argument parser reads one unbroken run of
        # them (``PART -m seed=0,1`` becomes ``-m mesh=file mesh.path=PART seed=0,1``).
        rest = args[1:]
        at = next((i for i, a in enumerate(rest) if "=" in a and not a.startswith("-")), len(rest))
        args = [*rest[:at], "mesh=file", path_override("mesh.path", args[0]), *rest[at:]]
    expanded = []
    for argument in args:
        split = _split_override(argument)
        if split is not None:
            key, value = split
            if not _quoted_already(value) and Path(value).expanduser().exists():
                argument = path_override(key, value)
        expanded.append(argument)
    for group in ("mesh", "handles"):
        setting_path = [i for i, a in enumerate(expanded) if (_split_override(a) or ("",))[0].lstrip("+") == f"{group}.path"]
        choice = re.compile(rf"^[~+]*{group}(?:@[\w.]+)?(?:=|$)")
        if setting_path and not any(choice.match(a) for a in expanded):
            # Where the path is set, so that flags such as --cfg keep their values.
            expanded.insert(setting_path[0], f"{group}=file")
    return expanded


def quoting_fix(error: BaseException) -> str | None:
    """The fix for an override Hydra's lexer could not read: the same override,
    its value quoted, as a shell argument. None for other errors."""
    from hydra.errors import OverrideParseException

    current: BaseException | None = error
    while current is not None and not isinstance(current, OverrideParseException):
        current = current.__cause__ or current.__context__
    if current is None:
        return None
    override = getattr(current, "override", "") or ""
    key, equals, value = override.partition("=")
    if not equals or not re.fullmatch(r"[~+]*[\w.@/-]+", key) or _quoted_already(value):
        return None
    quoted = f"{key}={hydra_quoted(value)}"
    return f"quote the value for Hydra, in the shell: {shlex.quote(quoted)}"


def check_paths_are_used(cfg) -> None:
    """:func:`check_mesh_path_is_used`, and the same for ``handles.path``."""
    from supportless.framework.errors import ConfigError

    check_mesh_path_is_used(cfg.mesh)
    path = cfg.handles.get("path")
    if path is not None and str(cfg.handles.get("source")) != str(path):
        raise ConfigError(
            f"handles.path={path} is set but handles.source is {cfg.handles.get('source')} (the file would be ignored)",
            f"select the file: supportless run handles=file {shlex.quote(path_override('handles.path', str(path)))}",
        )


def check_mesh_path_is_used(mesh_cfg) -> None:
    """Refuse ``mesh.path`` next to a built-in shape: the file would be ignored.

    ``supportless run mesh.path=PART`` selects ``mesh=file`` itself; this catches
    ``mesh=arch mesh.path=PART`` (and the app started without the console script).
    """
    from supportless.framework.errors import ConfigError

    path = mesh_cfg.get("path")
    if path is None or str(mesh_cfg.get("spec")) == str(path):
        return
    raise ConfigError(
        f"mesh.path={path} is set but the mesh config {mesh_cfg.get('spec')} does not read it (the file would be ignored)",
        f"select the file: supportless run mesh=file {shlex.quote(path_override('mesh.path', str(path)))}, "
        f"or simply supportless run {shlex.quote(str(path))}",
    )
