"""Control handles: points and bones (segments)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Handles:
    """m handles; a point handle has ``start == end``.

    Attributes
    ----------
    starts, ends : (m, d) arrays
    """

    starts: np.ndarray
    ends: np.ndarray

    @classmethod
    def from_points(cls, points: np.ndarray) -> "Handles":
        points = np.asarray(points, dtype=float)
        return cls(points.copy(), points.copy())

    def __len__(self) -> int:
        return len(self.starts)

    @property
    def dim(self) -> int:
        return int(self.starts.shape[1])

    @property
    def is_bone(self) -> np.ndarray:
        """(m,) bool: True for bone handles."""
        return np.linalg.norm(self.ends - self.starts, axis=1) > 0

    @property
    def centroids(self) -> np.ndarray:
        """(m, d) centres of rotation: the point, or the bone's midpoint."""
        return 0.5 * (self.starts + self.ends)


# ---------------------------------------------------------------- reading

def read_handles(path, dim: int) -> Handles:
    """Handles from a JSON file or a libigl ``.tgf`` file.

    JSON: ``{"handles": [{"point": [x, y, z]}, {"bone": [[x, y, z], [x, y, z]]}]}``
    or simply a list of points ``[[x, y, z], ...]``.
    TGF: vertex lines ``index x y z``, ``#``, then bone lines ``i j``; vertices
    that no bone uses are point handles.
    """
    from pathlib import Path

    from ..errors import HandleError
    from ..plumbing.textio import read_text

    path = Path(path)
    if not path.is_file():
        raise HandleError(f"handles file {path} does not exist", "give an existing .json or .tgf handles file")
    suffix = path.suffix.lower()
    try:
        text = read_text(path)  # a byte-order mark and CRLF line ends are dropped
    except (OSError, UnicodeDecodeError) as err:
        raise HandleError(f"handles file {path} cannot be read as text ({err.__class__.__name__})", "give a .json or .tgf text file") from None
    if suffix == ".json":
        starts, ends = _parse_json(text, path)
    elif suffix == ".tgf":
        starts, ends = _parse_tgf(text, path)
    else:
        raise HandleError(f"handles file {path} has unsupported extension {suffix!r}", "use .json or .tgf")
    return _checked(starts, ends, dim, str(path))


def _parse_json(text: str, path) -> tuple[list, list]:
    import json

    from ..errors import HandleError

    fix = 'write {"handles": [{"point": [x, y, z]}, {"bone": [[x, y, z], [x, y, z]]}]}'
    try:
        data = json.loads(text)
    except json.JSONDecodeError as err:
        raise HandleError(f"handles file {path} is not valid JSON (line {err.lineno}: {err.msg})", fix) from None
    items = data.get("handles") if isinstance(data, dict) else data
    if not isinstance(items, list):
        raise HandleError(f"handles file {path} has no list of handles", fix)
    starts, ends = [], []
    for i, item in enumerate(items):
        if isinstance(item, dict) and "point" in item and "bone" in item:
            raise HandleError(f"handle {i} in {path} has both a 'point' and a 'bone'", "give each handle one of them")
        if isinstance(item, dict) and "point" in item:
            a = b = item["point"]
        elif isinstance(item, dict) and "bone" in item and isinstance(item["bone"], list) and len(item["bone"]) == 2:
            a, b = item["bone"]
        elif isinstance(item, list) and item and not isinstance(item[0], list):
            a = b = item
        else:
            raise HandleError(f"handle {i} in {path} is neither a point nor a bone", fix)
        for corner in (a, b):
            # json gives true/false and "6" as such; numpy would quietly read them as 1.0 and 6.0.
            if not isinstance(corner, list) or not all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in corner):
                raise HandleError(f"handle {i} in {path} has coordinates that are not numbers: {json.dumps(corner)}", fix)
        starts.append(a)
        ends.append(b)
    return starts, ends


def _parse_tgf(text: str, path) -> tuple[list, list]:
    from ..errors import HandleError

    fix = "write one 'index x y z' line per vertex, a '#' line, then one 'i j' line per bone"
    sections: list[list[list[str]]] = [[]]
    for line in text.splitlines():
        line = line.strip()
        if not line:
            continue
        if line.startswith("#"):
            sections.append([])
        else:
            sections[-1].append(line.split())
    vertex_rows = sections[0]
    bone_rows = sections[1] if len(sections) > 1 else []
    try:
        indices = [int(r[0]) for r in vertex_rows]
        points = {i: [float(v) for v in r[1:4]] for i, r in zip(indices, vertex_rows)}
        bones = [(int(r[0]), int(r[1])) for r in bone_rows]
    except (ValueError, IndexError):
        raise HandleError(f"handles file {path} is not a valid .tgf file", fix) from None
    if len(points) < len(indices):
        repeated = next(i for i in indices if indices.count(i) > 1)
        raise HandleError(f"handles file {path} defines vertex {repeated} twice", "give every vertex line its own index")
    if any(len(p) < 2 for p in points.values()):
        raise HandleError(f"handles file {path} has a vertex line with fewer than 2 coordinates", fix)
    missing = [i for bone in bones for i in bone if i not in points]
    if missing:
        raise HandleError(f"handles file {path} has a bone that uses undefined vertex {missing[0]}", fix)
    used = {i for bone in bones for i in bone}
    starts = [points[a] for a, _ in bones] + [p for i, p in sorted(points.items()) if i not in used]
    ends = [points[b] for _, b in bones] + [p for i, p in sorted(points.items()) if i not in used]
    return starts, ends


def _checked(starts, ends, dim: int, origin: str) -> Handles:
    from ..errors import HandleError

    try:
        a = np.asarray(starts, dtype=float)
        b = np.asarray(ends, dtype=float)
    except (TypeError, ValueError):
        raise HandleError(f"handles in {origin} are not lists of numbers", "give each handle's coordinates as numbers") from None
    if a.size == 0:
        raise HandleError(f"{origin} defines no handles", "give at least one handle, or use automatic handles")
    if a.ndim != 2 or a.shape != b.shape:
        raise HandleError(f"handles in {origin} have inconsistent coordinate counts", f"give {dim} coordinates per point")
    if a.shape[1] == 3 and dim == 2:
        if np.abs(np.concatenate([a[:, 2], b[:, 2]])).max() > 0:
            raise HandleError(f"handles in {origin} have non-zero z for a 2D shape", "give 2D handles as [x, y] or with z = 0")
        a, b = a[:, :2], b[:, :2]
    if a.shape[1] != dim:
        raise HandleError(f"handles in {origin} have {a.shape[1]} coordinates but the shape is {dim}D", f"give {dim} coordinates per handle")
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise HandleError(f"handles in {origin} have NaN or infinite coordinates", "give finite coordinates")
    return Handles(a, b)


def write_handles(path, handles: Handles) -> None:
    """Write handles in the format :func:`read_handles` reads back to the same
    arrays, atomically: JSON, or a libigl ``.tgf`` when ``path`` ends in .tgf.

    In a .tgf, bones that meet at a joint (ends with the exact same
    coordinates) use one vertex line, so the file is a skeleton.
    """
    import json
    from pathlib import Path

    from ..plumbing.atomic import atomic_write_text

    if Path(path).suffix.lower() == ".tgf":
        atomic_write_text(path, _tgf_text(handles))
        return
    items = [
        {"bone": [s.tolist(), e.tolist()]} if bone else {"point": s.tolist()}
        for s, e, bone in zip(handles.starts, handles.ends, handles.is_bone)
    ]
    atomic_write_text(path, json.dumps({"handles": items}, indent=2))


def _tgf_text(handles: Handles) -> str:
    # read_handles puts a .tgf's bones first and its lone vertices (point handles)
    # after them, so only handles in that order come back in the same order.
    is_bone = handles.is_bone
    if is_bone.any() and not is_bone[: int(is_bone.sum())].all():
        from ..errors import HandleError

        raise HandleError("a .tgf file lists bones before point handles", "write the handles as .json, or put the bones first")
    index: dict[tuple[float, ...], int] = {}
    for p in list(handles.starts[is_bone]) + list(handles.ends[is_bone]) + list(handles.starts[~is_bone]):
        index.setdefault(tuple(float(c) for c in p), len(index) + 1)
    # repr of a float reads back to the same float.
    lines = [f"{i} " + " ".join(repr(c) for c in p) for p, i in index.items()] + ["#"]
    lines += [f"{index[tuple(map(float, s))]} {index[tuple(map(float, e))]}" for s, e in zip(handles.starts[is_bone], handles.ends[is_bone])]
    return "\n".join(lines + ["#"]) + "\n"


# ---------------------------------------------------------------- placement

def farthest_point_handles(
    vertices: np.ndarray, count: int, *, prefer: np.ndarray | None = None, parts: np.ndarray | None = None
) -> Handles:
    """``count`` point handles by farthest-point sampling of mesh vertices.

    Sampling starts from the vertex nearest the centroid, so it is
    deterministic. ``prefer`` (bool mask, e.g. interior vertices) restricts
    the candidates when it leaves enough of them.

    ``parts`` ((n,) int labels of the connected parts of the mesh) makes the
    handles cover every part: one at the vertex nearest each part's centroid
    (preferred vertices first), then farthest-point sampling for the rest.
    The weights of a part without a handle are undefined, so fewer handles
    than parts is refused.
    """
    from ..errors import HandleError

    vertices = np.asarray(vertices, dtype=float)
    if count < 1:
        raise HandleError(f"handle count {count} is below 1", "ask for at least one handle")
    if parts is not None and len(parts) and int(np.max(parts)) > 0:
        return _handles_per_part(vertices, count, prefer, np.asarray(parts, dtype=np.int64))
    candidates = np.arange(len(vertices))
    if prefer is not None and int(np.count_nonzero(prefer)) >= count:
        candidates = candidates[prefer]
    if count > len(candidates):
        raise HandleError(
            f"{count} handles requested but the volume mesh has only {len(candidates)} vertices",
            "ask for fewer handles or use a finer volume mesh (smaller volume.edge_length)",
        )
    points = vertices[candidates]
    chosen = [int(np.argmin(np.linalg.norm(points - points.mean(0), axis=1)))]
    distance = np.linalg.norm(points - points[chosen[0]], axis=1)
    for _ in range(count - 1):
        nxt = int(np.argmax(distance))
        chosen.append(nxt)
        distance = np.minimum(distance, np.linalg.norm(points - points[nxt], axis=1))
    if count > 1:
        # The seed near the centroid is a poor handle for a long shape; drop it
        # for one more far point so handles spread to the extremities (when a
        # new one is left: with exactly `count` candidates every one is taken,
        # and the farthest would be a point already chosen).
        nxt = int(np.argmax(distance))
        if distance[nxt] > 0:
            chosen = chosen[1:] + [nxt]
    return Handles.from_points(points[chosen])


def _handles_per_part(vertices: np.ndarray, count: int, prefer: np.ndarray | None, parts: np.ndarray) -> Handles:
    """Farthest-point sampling seeded with one handle per connected part."""
    from ..errors import HandleError

    n_parts = int(parts.max()) + 1
    if count < n_parts:
        raise HandleError(
            f"the solid has {n_parts} separate parts but {count} automatic handles were asked for "
            "(a part without a handle has undefined weights)",
            f"set handles.count >= {n_parts}, or remove the stray parts from the mesh",
        )
    if count > len(vertices):
        raise HandleError(
            f"{count} handles requested but the volume mesh has only {len(vertices)} vertices",
            "ask for fewer handles or use a finer volume mesh (smaller volume.edge_length)",
        )
    pool = np.ones(len(vertices), dtype=bool)
    if prefer is not None:
        prefer = np.asarray(prefer, dtype=bool)
        has_preferred = np.bincount(parts[prefer], minlength=n_parts) > 0
        pool = np.where(has_preferred[parts], prefer, True)
    sizes = np.bincount(parts, minlength=n_parts)
    centroids = np.stack([np.bincount(parts, weights=c, minlength=n_parts) for c in vertices.T], axis=1) / sizes[:, None]
    ids = np.flatnonzero(pool)
    distance_to_centre = np.linalg.norm(vertices[ids] - centroids[parts[ids]], axis=1)
    order = np.lexsort((distance_to_centre, parts[ids]))
    first = np.r_[True, np.diff(parts[ids][order]) != 0]
    chosen = list(ids[order][first])  # one per part, in part order
    candidates = np.flatnonzero(prefer) if prefer is not None and np.count_nonzero(prefer) >= count else np.arange(len(vertices))
    points = vertices[candidates]
    from scipy.spatial import cKDTree

    distance = cKDTree(vertices[chosen]).query(points)[0]
    for _ in range(count - n_parts):
        nxt = int(np.argmax(distance))
        chosen.append(int(candidates[nxt]))
        distance = np.minimum(distance, np.linalg.norm(points - points[nxt], axis=1))
    return Handles.from_points(vertices[np.asarray(chosen, dtype=np.int64)])
