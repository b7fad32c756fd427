"""The ``supportless`` command.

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


def _config_errors() -> tuple[type[BaseException], ...]:
    from hydra.errors import HydraException
    from omegaconf.errors import OmegaConfBaseException

    return (HydraException, OmegaConfBaseException)


def run_command(args: Sequence[str]) -> int:
    """``supportless run``: the Hydra app, with one-line errors and exit status 2."""
    from framework.errors import SupportlessError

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
    sys.argv = ["supportless run", *args]
    from experiments import run as app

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
        print(f"error: {one_line(err)}", file=sys.stderr)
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
    from experiments.report import main as report_main

    return report_main(list(args))


def slice_command(args: Sequence[str]) -> int:
    from experiments.slicer import slice_command as slicer_main

    return slicer_main(list(args))


COMMANDS = {"run": run_command, "report": report_command, "slice": slice_command}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``supportless`` console script; returns the exit status."""
    from framework.errors import SupportlessError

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
