"""Mesh file formats: which suffixes exist, parsing raw bytes into arrays, and the one writer of every format.

Readers return raw arrays (validation and repair are :mod:`.mesh_repair`'s);
writers take arrays and write the whole file atomically (:mod:`.atomic`), 2D
vertices ``(x, y)`` as lying in the plane z = 0.
"""

from __future__ import annotations

import io
import re
from pathlib import Path

import numpy as np

from ..plumbing import textio
from ..plumbing.atomic import atomic_write_bytes, atomic_write_text
from ..errors import MeshError

__all__ = [
    "SURFACE_SUFFIXES",
    "VOLUME_SUFFIXES",
    "SUPPORTED_SUFFIXES",
    "SAVE_SUFFIXES",
    "read_surface",
    "parse_medit",
    "decode_text",
    "as_3d",
    "stl_bytes",
    "write_stl",
    "write_obj",
    "save_mesh",
]

SURFACE_SUFFIXES = (".obj", ".stl", ".ply", ".off")
VOLUME_SUFFIXES = (".mesh",)
SUPPORTED_SUFFIXES = SURFACE_SUFFIXES + VOLUME_SUFFIXES
SAVE_SUFFIXES = (".stl", ".obj", ".ply", ".off", ".mesh")


# ----------------------------------------------------------------------------- reading


def read_surface(data: bytes, suffix: str, label: str) -> tuple[np.ndarray, np.ndarray]:
    """Raw (vertices, faces) of an OBJ/STL/PLY/OFF file read with trimesh."""
    import trimesh

    kind = suffix[1:].upper()
    kwargs: dict = {}
    if suffix == ".stl" and not is_binary_stl(data) and b"\x00" in data[:65536]:
        raise MeshError(
            f"{label} is not a valid STL file: binary, but its size does not match its facet count",
            "export the mesh again as STL (the file may be truncated)",
        )
    if suffix in (".obj", ".off") or (suffix == ".stl" and not is_binary_stl(data)):
        # Text formats: decode here, so binary junk fails with a clear message
        # (trimesh would otherwise reach for an optional charset detector).
        text = decode_text(data, label, kind)
        if suffix == ".obj":
            text = obj_geometry_only(text)
            kwargs = {"skip_materials": True, "maintain_order": True, "group_material": False}
        file_obj = io.StringIO(text)
        if suffix == ".stl" and not text.lstrip().lower().startswith("solid"):
            raise MeshError(
                f"{label} is not an STL file (neither binary nor ASCII starting with 'solid')",
                "export the mesh again as STL",
            )
    else:
        file_obj = io.BytesIO(data)
    try:
        loaded = trimesh.load(file_obj, file_type=suffix[1:], force="mesh", process=False, **kwargs)
        # A file without facets may come back as a point cloud or an empty scene.
        vertices = getattr(loaded, "vertices", None)
        faces = getattr(loaded, "faces", None)
        vertices = np.zeros((0, 3)) if vertices is None else np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
        faces = np.zeros((0, 3), np.int64) if faces is None else np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    except Exception as err:  # any parser failure becomes one line for the user
        reason = " ".join(str(err).split())[:120] or type(err).__name__
        raise MeshError(f"cannot parse {label} as {kind}: {reason}", f"check that it is a valid {kind} mesh, or export it again") from None
    return vertices, faces


def is_binary_stl(data: bytes) -> bool:
    """A binary STL is an 80-byte header, a facet count and 50 bytes per facet."""
    if len(data) < 84:
        return False
    count = int(np.frombuffer(data[80:84], dtype="<u4")[0])
    return len(data) == 84 + 50 * count


def decode_text(data: bytes, label: str, kind: str) -> str:
    if b"\x00" in data[:65536] and not textio.is_utf16(data):
        raise MeshError(f"{label} holds binary data, not a text {kind} mesh", f"export the mesh again as {kind}")
    return textio.decode(data)  # a byte-order mark dropped, CRLF line ends normalised


# Texture/normal references in OBJ faces ("f 1/2/3 4//6"): keep the vertex index only.
_OBJ_FACE_EXTRA = re.compile(r"(?<=\d)/[-+\d]*(?:/[-+\d]*)?")
_OBJ_MATERIAL_LINE = re.compile(r"^[ \t]*(?:mtllib|usemtl)\b.*$", re.MULTILINE)


def obj_geometry_only(text: str) -> str:
    """OBJ text without materials or texture/normal indices.

    trimesh would split a vertex into one copy per distinct UV or normal and
    try to load referenced textures (which needs Pillow); geometry is all we use.
    """
    if "mtllib" in text or "usemtl" in text:
        text = _OBJ_MATERIAL_LINE.sub("", text)
    return _OBJ_FACE_EXTRA.sub("", text) if "/" in text else text


# ----------------------------------------------------------------------------- MEDIT


# ----------------------------------------------------------------------------- MEDIT


def parse_medit(data: bytes, label: str) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(vertices (n, dim), triangles (f, 3), tets (t, 4) or None), 0-based, from ASCII MEDIT."""
    text = decode_text(data, label, "MEDIT .mesh")
    lines = [line.split("#", 1)[0] for line in text.splitlines()]
    tokens = " ".join(lines).split()
    if not tokens or tokens[0].lower() != "meshversionformatted":
        raise MeshError(
            f"{label} is not a MEDIT mesh (it must start with 'MeshVersionFormatted')",
            "export an ASCII MEDIT .mesh file",
        )
    sections: dict[str, list[str]] = {}
    current: list[str] | None = None
    for token in tokens:
        if token[0].isalpha() and not _is_number(token):
            current = sections.setdefault(token.lower(), [])
        elif current is not None:
            current.append(token)
    try:
        dim = int(sections.get("dimension", ["3"])[0])
    except (ValueError, IndexError):
        raise MeshError(f"{label}: the MEDIT Dimension is not a number", "write 'Dimension 2' or 'Dimension 3'") from None
    if dim not in (2, 3):
        raise MeshError(f"{label}: MEDIT Dimension {dim} is not supported", "use Dimension 2 or 3")
    per_record = {"vertices": dim + 1, "triangles": 4, "tetrahedra": 5}
    arrays = {}
    for name, width in per_record.items():
        values = sections.get(name)
        if not values:
            arrays[name] = None
            continue
        try:
            count = int(values[0])
            numbers = np.array(values[1 : 1 + count * width], dtype=np.float64)
        except ValueError:
            raise MeshError(f"{label}: the MEDIT {name.capitalize()} section holds text that is not a number", "export the mesh again") from None
        if count < 0 or numbers.size != count * width:
            raise MeshError(
                f"{label}: the MEDIT {name.capitalize()} section announces {count} entries but holds {numbers.size // width}",
                "export the mesh again (the file may be truncated)",
            )
        arrays[name] = numbers.reshape(count, width)[:, :-1]
    if arrays["vertices"] is None or not len(arrays["vertices"]):
        raise MeshError(f"{label}: the MEDIT file has no Vertices", "export the mesh again")
    vertices = arrays["vertices"]
    n = len(vertices)
    elements = {}
    for name in ("triangles", "tetrahedra"):
        block = arrays[name]
        if block is None:
            elements[name] = None
            continue
        if not np.all(block == np.round(block)):
            raise MeshError(f"{label}: MEDIT {name.capitalize()} hold vertex numbers that are not integers", "export the mesh again")
        if block.size and (block.min() < 1 or block.max() > n):
            raise MeshError(f"{label}: MEDIT {name.capitalize()} refer to vertices outside 1..{n}", "export the mesh again")
        elements[name] = block.astype(np.int64) - 1  # MEDIT counts from 1
    triangles = elements["triangles"] if elements["triangles"] is not None else np.zeros((0, 3), np.int64)
    tets = elements["tetrahedra"]
    if dim == 2:
        if tets is not None and len(tets):
            raise MeshError(f"{label}: a 2D MEDIT mesh cannot hold Tetrahedra", "write Dimension 3")
        vertices = np.column_stack([vertices, np.zeros(n)])
    return vertices, triangles, tets


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def medit_text(vertices: np.ndarray, faces: np.ndarray, tets: np.ndarray | None) -> str:
    out = io.StringIO()
    out.write("MeshVersionFormatted 1\nDimension 3\n")
    out.write(f"Vertices\n{len(vertices)}\n")
    np.savetxt(out, np.column_stack([vertices, np.zeros(len(vertices))]), fmt="%.17g %.17g %.17g %d")
    if len(faces):
        out.write(f"Triangles\n{len(faces)}\n")
        np.savetxt(out, np.column_stack([faces + 1, np.zeros(len(faces), np.int64)]), fmt="%d")
    if tets is not None and len(tets):
        tets = np.asarray(tets, dtype=np.int64)
        out.write(f"Tetrahedra\n{len(tets)}\n")
        np.savetxt(out, np.column_stack([tets + 1, np.zeros(len(tets), np.int64)]), fmt="%d")
    out.write("End\n")
    return out.getvalue()


# ----------------------------------------------------------------------------- writing


def as_3d(vertices: np.ndarray) -> np.ndarray:
    """(n, 2) or (n, 3) -> (n, 3) float64: 2D shapes lie in the plane z = 0."""
    vertices = np.asarray(vertices, dtype=np.float64)
    if vertices.ndim != 2 or vertices.shape[1] not in (2, 3):
        raise ValueError(f"vertices must be (n, 2) or (n, 3), got {vertices.shape}")
    if vertices.shape[1] == 2:
        return np.column_stack([vertices, np.zeros(len(vertices))])
    return vertices


_STL_FACET = np.dtype([("normal", "<f4", (3,)), ("corners", "<f4", (3, 3)), ("attribute", "<u2")])


def stl_bytes(vertices: np.ndarray, faces: np.ndarray, header: str = "supportless") -> bytes:
    """Binary STL of a triangle mesh: an 80-byte header, the facet count, 50 bytes per facet.

    Parameters
    ----------
    vertices : (n, 3) or (n, 2) float array (2D lies in z = 0)
    faces : (f, 3) int array of outward-oriented triangles
    """
    V = as_3d(vertices)
    F = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    corners = V[F]
    normals = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
    lengths = np.linalg.norm(normals, axis=1, keepdims=True)
    normals = np.divide(normals, lengths, out=np.zeros_like(normals), where=lengths > 0)
    records = np.zeros(len(F), dtype=_STL_FACET)
    records["normal"] = normals
    records["corners"] = corners
    head = header.encode("ascii", "replace")[:80].ljust(80, b" ")
    return head + np.uint32(len(F)).tobytes() + records.tobytes()


def write_stl(path: str | Path, vertices: np.ndarray, faces: np.ndarray, header: str = "supportless") -> None:
    """Write a binary STL (see :func:`stl_bytes`) atomically."""
    atomic_write_bytes(path, stl_bytes(vertices, faces, header))


def obj_text(vertices: np.ndarray, faces: np.ndarray, comment: str = "supportless") -> str:
    """Wavefront OBJ text (vertices and triangles, 1-based), keeping the vertex order."""
    buffer = io.StringIO()
    buffer.write(f"# {comment}\n")
    np.savetxt(buffer, as_3d(vertices), fmt="v %.17g %.17g %.17g")  # every float64 reads back exactly
    np.savetxt(buffer, np.asarray(faces, dtype=np.int64).reshape(-1, 3) + 1, fmt="f %d %d %d")
    return buffer.getvalue()


def write_obj(path: str | Path, vertices: np.ndarray, faces: np.ndarray, comment: str = "supportless") -> None:
    """Write a Wavefront OBJ (see :func:`obj_text`) atomically.

    Parameters
    ----------
    vertices : (n, 3) or (n, 2) float array (2D lies in z = 0)
    faces : (f, 3) int array
    """
    atomic_write_text(path, obj_text(vertices, faces, comment))


def save_mesh(path: str | Path, vertices: np.ndarray, faces: np.ndarray, *, tets: np.ndarray | None = None) -> Path:
    """Write a mesh in the format its suffix names, atomically.

    Parameters
    ----------
    path : str or Path
        ``.stl`` (binary), ``.obj``, ``.ply`` (binary), ``.off`` or ``.mesh``
        (ASCII MEDIT, with ``tets`` when given).
    vertices : (n, 3) or (n, 2) float array
        2D vertices are written with z = 0.
    faces : (f, 3) int array
    tets : (t, 4) int array, optional
        Tetrahedra, only for ``.mesh``.

    Returns
    -------
    Path
        The path written.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SAVE_SUFFIXES:
        raise MeshError(f"cannot write mesh format '{suffix or path.name}'", f"use one of {', '.join(SAVE_SUFFIXES)}")
    vertices = as_3d(vertices)
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if tets is not None and suffix != ".mesh":
        raise ValueError("tetrahedra can only be written to a .mesh file")
    if suffix == ".stl":
        payload = stl_bytes(vertices, faces)
    elif suffix == ".obj":
        payload = obj_text(vertices, faces).encode()
    elif suffix == ".mesh":
        payload = medit_text(vertices, faces, tets).encode()
    else:  # PLY and OFF: trimesh's writers
        import trimesh

        payload = trimesh.Trimesh(vertices=vertices, faces=faces, process=False, validate=False).export(file_type=suffix[1:])
        if isinstance(payload, str):
            payload = payload.encode()
    atomic_write_bytes(path, payload)
    return path
