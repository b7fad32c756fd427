from __future__ import annotations

import os
import tempfile
from pathlib import Path

import pytest

# One fresh disk cache for the whole test session (never the user's own cache,
# nor one exported in the shell, whose fTetWild meshes would carry over):
# a volume mesh or weights solved by one test are reused by the next.
os.environ["SUPPORTLESS_CACHE_DIR"] = tempfile.mkdtemp(prefix="supportless-test-cache-")

ROOT = Path(__file__).resolve().parents[1]
SHARED_MESHES = ROOT.parent / "shared" / "meshes"


def shared_mesh(name: str) -> Path:
    """Path of a mesh in ../shared/meshes, or skip the test with the reason."""
    path = SHARED_MESHES / name
    if not path.exists():
        pytest.skip(f"shared test mesh {path} is absent (tests read real meshes from ../shared/meshes)")
    return path


@pytest.fixture
def shared_meshes() -> Path:
    if not SHARED_MESHES.is_dir():
        pytest.skip(f"{SHARED_MESHES} is absent (tests read real meshes from ../shared/meshes)")
    return SHARED_MESHES
