"""What a run folder keeps so that the run can be repeated exactly, and how it is read back.

fTetWild returns a different volume mesh on every call (fTetWild issue 72,
open upstream), and the weights, the skeleton and so the result follow it.
A run therefore writes the volume mesh it used (``volume.npz``, before small
parts are taken out) and its handles (``handles.json``, in the input's frame,
whatever the orientation chosen), and records their digests in result.json
(``inputs``). Repeating the run from its folder::

    supportless run <the run's overrides> volume.path=RUN_DIR handles=file handles.path=RUN_DIR/handles.json

writes the same ``deformed.stl``, byte for byte, with an empty cache
(tests/test_replay.py). ``volume.path`` takes the run folder or the .npz in it.
"""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np

from supportless.experiments.outputs import VOLUME_NPZ
from supportless.framework.plumbing.atomic import atomic_write_bytes
from supportless.framework.errors import ConfigError



def write_volume_mesh(path: str | Path, vertices: np.ndarray, elements: np.ndarray) -> None:
    """The volume mesh as an uncompressed .npz (exact float64 and int arrays), atomically."""
    buffer = io.BytesIO()
    np.savez(buffer, vertices=np.asarray(vertices, dtype=np.float64), elements=np.asarray(elements))
    atomic_write_bytes(path, buffer.getvalue())


def volume_mesh_file(given: str | Path) -> Path:
    """The .npz that ``volume.path`` names: the file itself, or the one in a run folder."""
    path = Path(given).expanduser()
    if path.is_dir():
        path = path / VOLUME_NPZ
    if not path.is_file():
        raise ConfigError(
            f"volume mesh {path} does not exist",
            f"give a run folder that holds {VOLUME_NPZ} (runs write one since issue 27), or the .npz itself, or drop volume.path",
        )
    return path


def read_volume_mesh(path: str | Path) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float64, elements (t, 4) int) from a run's volume.npz, with one-line errors."""
    path = Path(path)
    fix = f"give the {VOLUME_NPZ} a run wrote (or its run folder), or drop volume.path"
    try:
        with np.load(path, allow_pickle=False) as arrays:
            vertices, elements = np.array(arrays["vertices"]), np.array(arrays["elements"])
    except KeyError as err:
        raise ConfigError(f"volume mesh {path.name} has no {err} array", fix) from None
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        raise ConfigError(f"volume mesh {path.name} cannot be read ({' '.join(str(err).split()) or type(err).__name__})", fix) from None
    if vertices.ndim == 2 and vertices.shape[1] == 2:
        raise ConfigError(
            f"volume mesh {path.name} is a 2D run's triangle mesh, which is its own volume mesh and the same on every run",
            "drop volume.path (it is for a 3D surface file, which fTetWild meshes differently on every call)",
        )
    if vertices.ndim != 2 or vertices.shape[1] != 3 or elements.ndim != 2 or elements.shape[1] != 4:
        raise ConfigError(
            f"volume mesh {path.name} holds vertices {vertices.shape} and elements {elements.shape}, not (n, 3) and (t, 4)", fix
        )
    if not np.issubdtype(elements.dtype, np.integer) or not np.isfinite(vertices).all():
        raise ConfigError(f"volume mesh {path.name} has non-integer elements or non-finite vertices", fix)
    if len(elements) == 0 or elements.min() < 0 or elements.max() >= len(vertices):
        raise ConfigError(f"volume mesh {path.name} has no elements, or elements that name missing vertices", fix)
    return vertices, elements
