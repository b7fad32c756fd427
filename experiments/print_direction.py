"""The print-direction notice: a file that rests far better on another axis says so.

Many exports are +y up; a user who forgets ``printer=y_up`` optimises a part
lying on its side. When one of the six axis directions gives a plate contact
area (:func:`framework.geometry.plate_contact.contact_area`) at least
:data:`RATIO` times the given direction's, the run logs one line naming the
override that selects it. The run itself is not changed.
"""

from __future__ import annotations

import dataclasses
import logging

import numpy as np

from supportless.framework.geometry.plate_contact import AXES, axis_contact_areas, contact_area

log = logging.getLogger(__name__)

#: How many times the given direction's contact area another axis must give.
RATIO = 5.0
#: ... and at least this fraction of the whole surface's area, so that one
#: small flat facet on a round part is not worth a notice.
MIN_SURFACE_FRACTION = 0.002


def override_for(axis: str) -> str:
    """The command-line override that prints along ``axis`` (``+z`` .. ``-x``)."""
    if axis == "+z":
        return "printer.direction=null"  # the default for 3D
    if axis == "+y":
        return "printer=y_up"
    vector = ",".join(f"{v:g}" for v in AXES[axis])
    return f"'printer.direction=[{vector}]'"


def _name(direction) -> str:
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    for axis, vector in AXES.items():
        if np.allclose(d, vector, atol=1e-9):
            return axis
    return "[" + ", ".join(f"{v:.3g}" for v in d) + "]"


def direction_notice(vertices: np.ndarray, faces: np.ndarray, direction) -> str | None:
    """One line naming a much better resting axis, or None.

    Parameters
    ----------
    vertices : (n, 3) array, faces : (f, 3) int array
        The surface as given (outward oriented).
    direction : 3 floats, the run's build direction.
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or not len(faces):
        return None
    given = contact_area(vertices, faces, direction)
    areas = axis_contact_areas(vertices, faces)
    best = max(areas, key=areas.get)
    corners = vertices[faces]
    total = 0.5 * float(np.linalg.norm(np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]), axis=1).sum())
    if areas[best] < RATIO * given or areas[best] < MIN_SURFACE_FRACTION * total or _name(direction) == best:
        return None
    times = f"{areas[best] / given:.0f} times" if given > 0 else "where the given direction has none"
    return (
        f"print direction {_name(direction)} rests an area of {given:.4g} on the plate, {best} up would rest {areas[best]:.4g} "
        f"({times}): if the part is modelled {best} up, add {override_for(best)} (this run keeps {_name(direction)})"
    )


def with_direction_notice(prepared, mesh_spec: str, direction, *, label: str, logger: logging.Logger = log):
    """``prepared`` with the print-direction notice added (and logged) when a
    mesh file in 3D rests far better on another axis; built-in shapes are as
    designed and get none."""
    from supportless.framework.meshes.mesh import parse_builtin_spec

    output = prepared.output
    if parse_builtin_spec(mesh_spec) is not None or np.asarray(output.vertices).shape[1] != 3:
        return prepared
    notice = direction_notice(output.vertices, output.faces, direction)
    if notice is None:
        return prepared
    logger.warning("%s: %s", label, notice)  # like the loader's notices
    return dataclasses.replace(prepared, notices=prepared.notices + (notice,))
