"""Writers for a run's files: JSON, STL and OBJ, every one atomic.

Each writer builds the whole file in memory and renames it into place
(:mod:`framework.atomic`), so a reader (a report, a user watching a sweep)
never sees half a file, and a run killed while writing leaves the previous
version intact.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from supportless.framework.atomic import atomic_write_bytes, atomic_write_text

__all__ = ["jsonable", "write_json", "read_json", "write_stl", "write_obj", "as_3d"]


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
        value = float(value)
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, str):
        return value
    return str(value)


def write_json(path: str | Path, data: Any) -> None:
    """Write ``data`` (see :func:`jsonable`) as indented JSON, atomically."""
    atomic_write_text(path, json.dumps(jsonable(data), indent=2, allow_nan=False) + "\n")


def read_json(path: str | Path) -> Any:
    return json.loads(Path(path).read_text(encoding="utf-8"))


def as_3d(vertices: np.ndarray) -> np.ndarray:
    """(n, 2) or (n, 3) -> (n, 3): 2D shapes lie in the plane z = 0."""
    vertices = np.asarray(vertices, dtype=float)
    if vertices.shape[1] == 2:
        return np.column_stack([vertices, np.zeros(len(vertices))])
    return vertices


_STL_FACET = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def write_stl(path: str | Path, vertices: np.ndarray, faces: np.ndarray, header: str = "supportless") -> None:
    """Binary STL of a triangle mesh.

    Parameters
    ----------
    vertices : (n, 3) or (n, 2) float array (2D lies in z = 0)
    faces : (f, 3) int array of outward-oriented triangles
    """
    V = as_3d(vertices)
    F = np.asarray(faces, dtype=np.int64)
    corners = V[F]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
    records = np.zeros(len(F), dtype=_STL_FACET)
    records["normal"] = normals
    records["corners"] = corners
    head = header.encode("ascii", "replace")[:80].ljust(80, b" ")
    atomic_write_bytes(path, head + np.uint32(len(F)).tobytes() + records.tobytes())


def write_obj(path: str | Path, vertices: np.ndarray, faces: np.ndarray, comment: str = "supportless") -> None:
    """Wavefront OBJ (vertices and triangles, 1-based), keeping the vertex order.

    Parameters
    ----------
    vertices : (n, 3) or (n, 2) float array (2D lies in z = 0)
    faces : (f, 3) int array
    """
    buffer = io.StringIO()
    buffer.write(f"# {comment}\n")
    np.savetxt(buffer, as_3d(vertices), fmt="v %.17g %.17g %.17g")  # every float64 reads back exactly
    np.savetxt(buffer, np.asarray(faces, dtype=np.int64) + 1, fmt="f %d %d %d")
    atomic_write_text(path, buffer.getvalue())
