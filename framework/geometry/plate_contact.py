"""How much of a surface rests on the build plate, for a given print direction.

The contact area for a build direction ``d`` (unit, pointing up, away from the
plate) is the total area of the facets that lie on the plate when the part
rests on its lowest point:

* every corner of the facet is within ``tolerance`` (a fraction of the
  bounding-box diagonal) of the lowest height ``min(v . d)``, and
* its outward normal faces down: within :data:`FACING_DOWN_DEGREES` of ``-d``.

A part exported +y up but printed +z up rests on its side: a sliver of
contact instead of its flat base. :func:`axis_contact_areas` measures the six
axis directions, so the app can point at a better one.
"""

from __future__ import annotations

import numpy as np

#: Heights within this fraction of the bounding-box diagonal of the lowest point
#: count as on the plate (a scan's flat base is flat to about this).
CONTACT_TOLERANCE = 0.005
#: A facet on the plate faces down: its normal within this angle of -d.
FACING_DOWN_DEGREES = 30.0

AXES = {
    "+x": (1.0, 0.0, 0.0), "-x": (-1.0, 0.0, 0.0),
    "+y": (0.0, 1.0, 0.0), "-y": (0.0, -1.0, 0.0),
    "+z": (0.0, 0.0, 1.0), "-z": (0.0, 0.0, -1.0),
}


def contact_area(vertices: np.ndarray, faces: np.ndarray, direction, tolerance: float = CONTACT_TOLERANCE) -> float:
    """Area of the facets lying on the plate for build direction ``direction``.

    Parameters
    ----------
    vertices : (n, 3) float array
    faces : (f, 3) int array, outward oriented
    direction : 3 floats, the build direction (up); need not be unit
    tolerance : float
        Height band above the lowest point, as a fraction of the bounding-box diagonal.

    Returns
    -------
    float, in the mesh's units squared.
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    return _contact_areas(vertices, faces, [direction], tolerance)[0]


def axis_contact_areas(vertices: np.ndarray, faces: np.ndarray) -> dict[str, float]:
    """:func:`contact_area` for each of the six axis directions, keyed ``+x`` .. ``-z``."""
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    return dict(zip(AXES, _contact_areas(vertices, faces, list(AXES.values()), CONTACT_TOLERANCE)))


def _contact_areas(vertices: np.ndarray, faces: np.ndarray, directions, tolerance: float) -> list[float]:
    """:func:`contact_area` for several directions, the used vertices and the diagonal found once
    (on a 124k-facet scan that search dominates each direction's cost)."""
    used = np.zeros(len(vertices), dtype=bool)
    used[faces.ravel()] = True
    diagonal = float(np.linalg.norm(np.ptp(vertices[used], axis=0)))
    areas = []
    for direction in directions:
        d = np.asarray(direction, dtype=float)
        d = d / np.linalg.norm(d)
        height = vertices @ d
        on_plate = np.all(height[faces] <= height[used].min() + tolerance * diagonal, axis=1)
        corners = vertices[faces[on_plate]]
        cross = np.cross(corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0])
        double_area = np.linalg.norm(cross, axis=1)
        facing = cross @ d <= -np.cos(np.radians(FACING_DOWN_DEGREES)) * double_area
        areas.append(float(0.5 * double_area[facing & (double_area > 0)].sum()))
    return areas
