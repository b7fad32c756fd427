"""The disk cache of loaded meshes: a file's bytes -> its validated, repaired :class:`InputMesh`, parsed once.

Parsing and repairing a dense scan costs about a second (the 124k-facet ogre:
trimesh's OBJ reader, vertex merging, the outward-orientation pass); reading
its arrays back from an ``.npz`` costs milliseconds. So a run that has seen a
file before loads it from :class:`framework.plumbing.cache.Cache` instead, which is what
keeps the warm preparation of a large mesh under a second.

An entry is keyed by

* the SHA-256 of the file's bytes (not its name or modification time: a file
  touched but unchanged hits, a file rewritten in place misses),
* its suffix and the dimension asked for, and
* a fingerprint of the loader itself: the source of the modules that read and
  repair a mesh and the versions of the libraries they call, so that changing
  a repair changes every key instead of serving stale meshes.

The file's name is not part of the key; it is set on the mesh loaded.
Anything unexpected in an entry (missing arrays, wrong shapes) is treated like
a corrupt file: a warning, and the mesh is parsed again.
"""

from __future__ import annotations

import functools
import hashlib
import importlib.util
import sys
import warnings
from importlib import metadata
from pathlib import Path
from typing import Callable

import numpy as np

from ..plumbing.cache import Cache, digest
from .mesh_repair import InputMesh

#: The arrays an entry holds (``tets`` has no rows for a surface).
ENTRY_KEYS = ("vertices", "faces", "tets", "dim", "repairs")
#: The modules that read and repair a mesh, under supportless.framework (their source is part of every key).
LOADER_MODULES = ("meshes.mesh", "meshes.mesh_formats", "meshes.mesh_repair", "meshes.outline", "geometry.solid", "plumbing.textio")
#: The libraries whose behaviour the loaded arrays depend on.
LOADER_LIBRARIES = ("numpy", "scipy", "trimesh", "triangle")


@functools.lru_cache(maxsize=1)
def loader_fingerprint() -> str:
    """A hash of the loading code (framework.meshes.mesh and the modules it reads and
    repairs with) and of the libraries' versions: computed once per process."""
    # The modules' files are found, not imported: framework.meshes.mesh imports this module,
    # and an import back would make the two a circle.
    sources = [Path(importlib.util.find_spec(f"supportless.framework.{name}").origin).read_bytes() for name in LOADER_MODULES]
    sources.append(Path(sys.modules[__name__].__file__).read_bytes())
    versions = []
    for library in LOADER_LIBRARIES:
        try:
            versions.append(f"{library}={metadata.version(library)}")
        except metadata.PackageNotFoundError:
            versions.append(f"{library}=absent")
    return digest("mesh-loader", [hashlib.sha256(s).hexdigest() for s in sources], versions)


def mesh_key(data: bytes, suffix: str, dim: int | None) -> str:
    """The cache key of a mesh file's bytes read with ``suffix`` as ``dim`` (None: detected)."""
    return digest("mesh", hashlib.sha256(data).hexdigest(), suffix.lower(), dim, loader_fingerprint())


def to_arrays(mesh: InputMesh) -> dict[str, np.ndarray]:
    """The arrays an entry stores for ``mesh`` (strings as a unicode array: no pickling)."""
    tets = mesh.tets if mesh.tets is not None else np.zeros((0, 4), dtype=np.int64)
    repairs = np.array(list(mesh.repairs), dtype=str) if mesh.repairs else np.zeros(0, dtype="<U1")
    return {"vertices": mesh.vertices, "faces": mesh.faces, "tets": tets, "dim": np.array(mesh.dim), "repairs": repairs}


def from_arrays(arrays: dict[str, np.ndarray], name: str) -> InputMesh | None:
    """The mesh an entry holds, or None when the entry is not one this module wrote."""
    if any(key not in arrays for key in ENTRY_KEYS):
        return None
    vertices, faces, tets, dim, repairs = (arrays[key] for key in ENTRY_KEYS)
    if dim.shape != () or int(dim) not in (2, 3):
        return None
    dim = int(dim)
    shapes_ok = (
        vertices.ndim == 2 and vertices.shape[1] == dim and vertices.dtype.kind == "f"
        and faces.ndim == 2 and faces.shape[1] == 3 and faces.dtype.kind == "i" and len(faces)
        and tets.ndim == 2 and tets.shape[1] == 4 and tets.dtype.kind == "i"
        and repairs.ndim == 1 and repairs.dtype.kind == "U"
    )
    if not shapes_ok or faces.min() < 0 or faces.max() >= len(vertices):
        return None
    return InputMesh(vertices, faces, tets if len(tets) else None, dim, name, tuple(str(r) for r in repairs))


def load_cached(cache: Cache, data: bytes, suffix: str, name: str, dim: int | None, parse: Callable[[], InputMesh]) -> InputMesh:
    """The mesh of a file's bytes from ``cache``, or ``parse()`` stored there.

    Errors of ``parse`` (a :class:`~framework.errors.MeshError`) propagate and
    store nothing, so a bad file fails the same way on every run.
    """
    if not cache.enabled:
        return parse()
    key = mesh_key(data, suffix, dim)
    arrays = cache.get_or_compute("mesh", key, lambda: to_arrays(parse()))
    mesh = from_arrays(arrays, name)
    if mesh is None:
        warnings.warn(f"cache entry {cache.path('mesh', key).name} is not a mesh this version wrote; parsing {name} again")
        mesh = parse()
        cache.store("mesh", key, to_arrays(mesh))
    return mesh
