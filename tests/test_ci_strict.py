"""With CI=true a missing tool or shared mesh fails the run in one line; elsewhere it
skips with the reason printed (pyproject's ``addopts = "-ra"``)."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

import conftest
from conftest import ROOT


def pytest_run(env_changes: dict[str, str | None], *args: str) -> subprocess.CompletedProcess:
    env = dict(os.environ)
    for key, value in env_changes.items():
        if value is None:
            env.pop(key, None)
        else:
            env[key] = value
    return subprocess.run(
        [sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", *args],
        cwd=ROOT, env=env, capture_output=True, text=True, timeout=300,
    )


SELECTION = ("tests/test_slicer.py", "-k", "t_needs_support_and_a_cube")


def test_on_ci_a_missing_slicer_fails_the_run_in_one_line():
    done = pytest_run({"CI": "true", "SUPPORTLESS_PRUSA_SLICER": "/nonexistent/prusa-slicer"}, *SELECTION)
    assert done.returncode != 0
    lines = [line for line in (done.stdout + done.stderr).splitlines() if line.strip()]
    assert len(lines) == 1, lines
    assert lines[0].startswith("ERROR: CI=true") and "prusa-slicer is not installed" in lines[0]


def test_elsewhere_a_missing_slicer_skips_with_the_reason_shown():
    done = pytest_run({"CI": None, "SUPPORTLESS_PRUSA_SLICER": "/nonexistent/prusa-slicer"}, *SELECTION)
    assert done.returncode == 0, done.stdout[-2000:]
    assert "1 skipped" in done.stdout
    assert "SKIPPED [1] tests/test_slicer.py" in done.stdout and "prusa-slicer is not installed" in done.stdout


def test_on_ci_a_missing_requirement_inside_a_test_is_a_failure(monkeypatch):
    # Catch both outcomes: a skip escaping pytest.raises would skip this test itself.
    outcomes = (pytest.fail.Exception, pytest.skip.Exception)
    monkeypatch.setattr(conftest, "IN_CI", True)
    with pytest.raises(outcomes, match="CI=true and shared test mesh") as on_ci:
        conftest.shared_mesh("no-such-mesh.obj")
    assert on_ci.type is pytest.fail.Exception
    monkeypatch.setattr(conftest, "IN_CI", False)
    with pytest.raises(outcomes, match="shared test mesh") as elsewhere:
        conftest.shared_mesh("no-such-mesh.obj")
    assert elsewhere.type is pytest.skip.Exception
