from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import NoReturn

import pytest

# One fresh disk cache for the whole test session (never the user's own cache,
# nor one exported in the shell, whose fTetWild meshes would carry over):
# a volume mesh or weights solved by one test are reused by the next.
os.environ["SUPPORTLESS_CACHE_DIR"] = tempfile.mkdtemp(prefix="supportless-test-cache-")

ROOT = Path(__file__).resolve().parents[1]
# Real meshes live beside the repository (../shared/meshes); a git worktree
# elsewhere points at them with SUPPORTLESS_SHARED_MESHES.
SHARED_MESHES = Path(os.environ.get("SUPPORTLESS_SHARED_MESHES") or ROOT.parent / "shared" / "meshes")

#: On CI (CI=true, as CI services set it, and .ci/run) a missing tool or shared
#: mesh fails the run: a skip there would hide the tests that need them.
IN_CI = os.environ.get("CI", "").strip().lower() in {"1", "true", "yes"}

SLICER_HINT = "prusa-slicer is not installed (apt-get install prusa-slicer; .ci/run installs it as root)"
CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome")
CHROMIUM_HINT = "no chromium on PATH (Debian package `chromium`, installed by .ci/run as root)"


def missing(what: str) -> NoReturn:
    """Skip the test for the missing ``what``; on CI fail it instead, in one line."""
    if IN_CI:
        pytest.fail(f"CI=true and {what}", pytrace=False)
    pytest.skip(what)


def shared_meshes_hint() -> str:
    return f"{SHARED_MESHES} is absent (tests read real meshes from ../shared/meshes, or set SUPPORTLESS_SHARED_MESHES)"


def shared_mesh(name: str) -> Path:
    """Path of a mesh in ../shared/meshes, or skip the test with the reason (fail on CI)."""
    path = SHARED_MESHES / name
    if not path.exists():
        missing(f"shared test mesh {path} is absent (tests read real meshes from ../shared/meshes, or set SUPPORTLESS_SHARED_MESHES)")
    return path


def chromium_executable() -> str | None:
    for name in CHROMIUM_NAMES:
        path = shutil.which(name)
        if path:
            return path
    return None


def ci_missing_requirements() -> list[str]:
    """What CI needs and this machine lacks: the slicer, the browser, the shared meshes."""
    from supportless.experiments.measure.slicer import slicer_available

    lacking = []
    if not slicer_available():
        lacking.append(SLICER_HINT)
    if chromium_executable() is None:
        lacking.append(CHROMIUM_HINT)
    if not SHARED_MESHES.is_dir():
        lacking.append(shared_meshes_hint())
    return lacking


def pytest_configure(config) -> None:
    # On CI, stop before running anything, with one line naming what is missing
    # (pytest prints a UsageError as one "ERROR: ..." line and exits with 4);
    # the tests that need it would fail one by one as well.
    if IN_CI:
        lacking = ci_missing_requirements()
        if lacking:
            raise pytest.UsageError(f"CI=true but {'; '.join(lacking)}")


@pytest.fixture
def shared_meshes() -> Path:
    if not SHARED_MESHES.is_dir():
        missing(shared_meshes_hint())
    return SHARED_MESHES


@pytest.fixture
def prusa_slicer() -> None:
    """Tests that run PrusaSlicer: skip without it (fail on CI)."""
    from supportless.experiments.measure.slicer import slicer_available

    if not slicer_available():
        missing(SLICER_HINT)
