"""The one error type users see.

Every problem with the user's input (files, handles, configs) is raised as a
:class:`SupportlessError` whose message is a single line naming the problem and
the fix. The command line prints it without a traceback and exits with status 2.
"""

from __future__ import annotations


class SupportlessError(Exception):
    """Bad input or setup; ``str(err)`` is one line: problem, then fix."""

    exit_code = 2

    def __init__(self, problem: str, fix: str | None = None):
        problem = " ".join(str(problem).split())
        message = problem if not fix else f"{problem.rstrip('.')}. Fix: {' '.join(fix.split())}"
        super().__init__(message)
        self.problem = problem
        self.fix = fix


class MeshError(SupportlessError):
    """A mesh file cannot be read or is not a usable solid."""


class HandleError(SupportlessError):
    """Handles are missing, malformed, duplicated or outside the solid."""


class ConfigError(SupportlessError):
    """A configuration value is unknown, of the wrong type or out of range."""
