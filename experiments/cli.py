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


def run_command(args: Sequence[str]) -> int:
    """``supportless run``: the Hydra app (:func:`experiments.run.command`)."""
    from supportless.experiments.run import command

    return command(args)


def report_command(args: Sequence[str]) -> int:
    from supportless.experiments.report import main as report_main

    return report_main(list(args))


def slice_command(args: Sequence[str]) -> int:
    from supportless.experiments.measure.slice_command import slice_command as slicer_main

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
