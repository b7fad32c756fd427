"""Writers for a run's files: JSON here, STL and OBJ from :mod:`framework.meshes.mesh_formats`, every one atomic.

Each writer builds the whole file in memory and renames it into place
(:mod:`framework.plumbing.atomic`), so a reader (a report, a user watching a sweep)
never sees half a file, and a run killed while writing leaves the previous
version intact.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from supportless.framework.plumbing.atomic import atomic_write_text
# The mesh writers have one home, the framework's formats module; a run's files use them from here.
from supportless.framework.meshes.mesh_formats import as_3d, write_obj, write_stl
from supportless.optimizers.result import json_float

__all__ = ["jsonable", "write_json", "read_json", "write_stl", "write_obj", "as_3d", "RUN_FILES"]

# The names of the files a run writes into its folder, once: the run writes them,
# the report and the tests read them.
RESULT_JSON = "result.json"  # the outcome (also the best-so-far snapshot while running)
ERROR_JSON = "error.json"  # why a run failed or was interrupted
HISTORY_JSONL = "history.jsonl"  # one line per iteration
CHECKPOINT_PKL = "checkpoint.pkl"  # resumable optimizer state (pso)
HANDLES_JSON = "handles.json"
VOLUME_NPZ = "volume.npz"  # the volume mesh used (experiments/replay.py)
REST_STL = "rest.stl"
DEFORMED_STL = "deformed.stl"
DEFORMED_OBJ = "deformed.obj"
BEFORE_PNG = "before.png"
AFTER_PNG = "after.png"
CONVERGENCE_PNG = "convergence.png"
RUN_FILES = (
    RESULT_JSON, ERROR_JSON, HISTORY_JSONL, CHECKPOINT_PKL, HANDLES_JSON, VOLUME_NPZ, REST_STL,
    DEFORMED_STL, DEFORMED_OBJ, BEFORE_PNG, AFTER_PNG, CONVERGENCE_PNG,
)


def jsonable(value: Any) -> Any:
    """``value`` as plain JSON types; NaN and infinities become None (JSON has neither)."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return json_float(value)
    if value is None or isinstance(value, str):
        return value
    return str(value)


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` (see :func:`jsonable`) as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")


def read_json(path: str | Path) -> Any:
    return json.loads(Path(path).read_text(encoding="utf-8"))
