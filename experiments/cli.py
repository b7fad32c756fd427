"""The ``supportless`` command.

    supportless run PART [OVERRIDES]       one run on a mesh file (mesh=file mesh.path=PART)
    supportless run [OVERRIDES]            one run (the Hydra app)
    supportless run -m [SWEEPS]            a sweep (multirun), e.g. -m +experiment=optimizers
    supportless report DIR [DIR ...]       report.md, report.html, report.csv of runs and sweeps
    supportless slice MESH [MESH ...]      PrusaSlicer support filament of mesh files

Bad input (a config typo, an out-of-range value, a missing file) prints one
line, ``error: <problem>. Fix: <fix>``, and exits with status 2; Ctrl-C exits
with 130 after the run has written its best-so-far result.
"""

from __future__ import annotations

import os
import sys
from typing import Sequence

USAGE = """usage: supportless COMMAND [ARGS]

commands:
  run PART [OVERRIDES]     run once on a mesh file, e.g. supportless run part.stl printer=y_up
  run [OVERRIDES]          run once with Hydra overrides, e.g. supportless run mesh=arch budget=500
  run -m [SWEEPS]          run a sweep, e.g. supportless run -m +experiment=optimizers
  report DIR [DIR ...]     write report.md / report.html / report.csv for runs and sweeps
  slice MESH [MESH ...]    slice meshes with PrusaSlicer and print their support filament

`supportless run --help` lists the config groups and options.
"""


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


def _config_errors() -> tuple[type[BaseException], ...]:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    return (HydraException, OmegaConfBaseException)


def run_command(args: Sequence[str]) -> int:
    """``supportless run``: the Hydra app, with one-line errors and exit status 2."""
    from supportless.experiments.shortcut import expand_run_arguments
    from supportless.framework.errors import SupportlessError

    import logging

    saved_argv = sys.argv
    saved_full_error = os.environ.get("HYDRA_FULL_ERROR")
    # Hydra configures the root logger for the job; called in-process (tests, a
    # notebook), the caller's logging is put back afterwards.
    root = logging.getLogger()
    saved_logging = (root.handlers[:], root.level)
    # Hydra prints its own multi-line report and exits 1 unless this is set; we
    # want the exception, to print one line and exit 2.
    os.environ["HYDRA_FULL_ERROR"] = "1"
    sys.argv = ["supportless run", *expand_run_arguments(args)]
    # Python warnings (numpy, trimesh, an unwritable cache) go to the run's log
    # (stdout and supportless.log), so stderr holds only the error line.
    logging.captureWarnings(True)
    from supportless.experiments import run as app

    try:
        app.main()
        failure = app.take_failure()
        if failure is not None:
            raise failure
        return 0
    except SupportlessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except app.SweepRefused as refused:
        print(f"error: {refused.error}", file=sys.stderr)
        return 2
    except _config_errors() as err:
        print(f"error: {one_line(err)}. Fix: {config_fix(err)}", file=sys.stderr)
        return 2
    except OSError as err:
        if not err.filename:
            raise
        # Hydra creates the output directory before the run starts; a path under
        # a file, or a read-only or full disk, ends here.
        print(
            f"error: cannot write {err.filename} ({err.strerror or type(err).__name__}). "
            "Fix: choose a writable output directory, e.g. hydra.run.dir=/tmp/supportless-run (hydra.sweep.dir=... for -m)",
            file=sys.stderr,
        )
        return 2
    except RuntimeError as err:
        if "srun" not in str(err):
            raise
        # submitit's own check, raised before any job is submitted.
        print(
            "error: the slurm launcher found no SLURM here (no srun on PATH). "
            "Fix: run the command on the cluster's login node, or try the same path locally with hydra/launcher=submitit_local",
            file=sys.stderr,
        )
        return 2
    except KeyboardInterrupt as err:
        detail = str(err)
        print(f"interrupted{': ' + detail if detail and not detail.startswith('signal') else ''}", file=sys.stderr)
        return 130
    finally:
        logging.captureWarnings(False)
        sys.argv = saved_argv
        for handler in root.handlers[:]:
            if handler not in saved_logging[0]:
                root.removeHandler(handler)
                handler.close()
        for handler in saved_logging[0]:
            if handler not in root.handlers:
                root.addHandler(handler)
        root.setLevel(saved_logging[1])
        if saved_full_error is None:
            os.environ.pop("HYDRA_FULL_ERROR", None)
        else:
            os.environ["HYDRA_FULL_ERROR"] = saved_full_error


def report_command(args: Sequence[str]) -> int:
    from supportless.experiments.report import main as report_main

    return report_main(list(args))


def slice_command(args: Sequence[str]) -> int:
    from supportless.experiments.slicer import slice_command as slicer_main

    return slicer_main(list(args))


COMMANDS = {"run": run_command, "report": report_command, "slice": slice_command}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``supportless`` console script; returns the exit status."""
    from supportless.framework.errors import SupportlessError

    args = list(sys.argv[1:] if argv is None else argv)
    if not args or args[0] in ("-h", "--help", "help"):
        print(USAGE, end="")
        return 0 if args else 2
    if args[0] == "--version":
        from importlib import metadata

        print(f"supportless {metadata.version('supportless')}")
        return 0
    command = COMMANDS.get(args[0])
    if command is None:
        print(f"error: unknown command {args[0]!r}. Fix: use one of {', '.join(COMMANDS)}", file=sys.stderr)
        return 2
    try:
        return command(args[1:])
    except SupportlessError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
