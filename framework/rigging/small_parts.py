"""Separate parts too small for the volume mesh: carried along as one piece instead of refused.

A character scan has teeth, claws and eyes of a few per cent of its size
next to its body. At a volume edge length that suits the body, fTetWild drops
some of them (they have no elements at all), and the others get a handful of
poor tetrahedra that would each need a handle of their own. Neither a finer
volume mesh (it loses others, and costs minutes) nor more handles help.

So, by construction, such a part is *carried*: every vertex of it gets the
same skinning weights, those interpolated from the volume mesh at the part's
centre (:func:`framework.rigging.volume.interpolate_weights`; a centre outside the
volume takes the nearest element's, clamped). The part then moves as one
piece with the volume around it: rigidly where the handles there agree, with a
small affine blend where they differ. The energies see the other parts only.

A surface part is carried when

* the volume mesh lost it (no element centroid inside its bounding box), or
* with automatic handles, it is *small*: its bounding-box diagonal is below
  ``volume.edge_length`` times the surface's diagonal (less than one tet edge
  across) and below :data:`SMALL_FRACTION_OF_LARGEST` of the largest part's.
  The volume mesh's own small components (by the same rule) are then removed
  from the solid, so that they need no handle.

With a handles file the solid is kept as it is (the file may put handles in
small parts); only lost parts are carried.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..geometry.solid import Solid, facet_signed_volumes, simplex_components

#: A part is small only next to a much larger one: a row of equal cubes keeps every cube.
SMALL_FRACTION_OF_LARGEST = 0.25


@dataclass(frozen=True, eq=False)
class CarriedParts:
    """What :func:`plan` decided.

    Attributes
    ----------
    groups : tuple of (k,) int arrays
        The surface vertices of each carried part.
    centres : (len(groups), 3) array
        Each carried part's centre (the mean of its vertices).
    solid : Solid
        The volume mesh the weights are solved on (small components removed).
    removed_elements : int
        How many elements of the volume mesh were removed with small components.
    notice : str or None
        One line for the user, None when nothing is carried.
    """

    groups: tuple[np.ndarray, ...]
    centres: np.ndarray
    solid: Solid
    removed_elements: int = 0
    notice: str | None = None

    def carry(self, weights: np.ndarray, output_weights: np.ndarray) -> np.ndarray:
        """``output_weights`` with each carried part's rows set to the weights at its centre.

        Parameters
        ----------
        weights : (n, m) array, the weights of :attr:`solid`'s vertices
        output_weights : (q, m) array, the weights of the surface vertices
        """
        if not self.groups:
            return output_weights
        from .volume import interpolate_weights

        at_centres = interpolate_weights(self.solid, weights, self.centres)
        out = np.array(output_weights, dtype=float, copy=True)
        for group, row in zip(self.groups, at_centres):
            out[group] = row
        return out


def _extent(points: np.ndarray) -> float:
    return float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))


def plan(vertices: np.ndarray, faces: np.ndarray, solid: Solid, edge_length: float, *, automatic_handles: bool) -> CarriedParts:
    """Which surface parts to carry and which volume components to drop (see the module docstring).

    Parameters
    ----------
    vertices : (n, 3) array, faces : (f, 3) int array
        The input surface (outward oriented; a cavity's shell winds inward).
    solid : Solid
        Its volume mesh.
    edge_length : float
        ``volume.edge_length``, a fraction of the diagonal.
    automatic_handles : bool
        Handles are placed after this (``handles=auto``): small parts are carried too.
    """
    vertices = np.asarray(vertices, dtype=float)
    faces = np.asarray(faces, dtype=np.int64)
    labels, _ = simplex_components(len(vertices), faces)
    # The used vertices and their parts, sorted, by marking (np.unique's sort or hash of
    # 370k indices was the costliest step on a 124k-facet scan).
    is_used = np.zeros(len(vertices), dtype=bool)
    is_used[faces.ravel()] = True
    used = np.flatnonzero(is_used)
    # A cavity's shell (negative enclosed volume) bounds no material of its own.
    enclosed = np.bincount(labels[faces[:, 0]], weights=facet_signed_volumes(vertices, faces), minlength=labels.max() + 1)
    parts = [p for p in np.flatnonzero(np.bincount(labels[used], minlength=labels.max() + 1)) if enclosed[p] >= 0]
    nothing = CarriedParts((), np.zeros((0, 3)), solid)
    if len(parts) <= 1:
        return nothing
    members = {p: used[labels[used] == p] for p in parts}
    extents = {p: _extent(vertices[members[p]]) for p in parts}
    diagonal = _extent(vertices[used])
    largest = max(extents.values())
    small_limit = min(edge_length * diagonal, SMALL_FRACTION_OF_LARGEST * largest)

    centroids = solid.vertices[solid.elements].mean(axis=1)
    slack = 1e-9 * solid.diagonal
    lost, small = [], []
    for p in parts:
        points = vertices[members[p]]
        low, high = points.min(axis=0) - slack, points.max(axis=0) + slack
        if not np.all((centroids >= low) & (centroids <= high), axis=1).any():
            lost.append(p)
        elif automatic_handles and extents[p] < small_limit:
            small.append(p)
    carried = lost + small
    if not carried:
        return nothing

    reduced, removed = solid, 0
    if automatic_handles:
        reduced, removed = _without_small_components(solid, SMALL_FRACTION_OF_LARGEST, edge_length)
    groups = tuple(members[p] for p in carried)
    biggest = max(extents[p] for p in carried) / diagonal
    how = []
    if small:
        how.append(f"{len(small)} less than one tet edge across")
    if lost:
        how.append(f"{len(lost)} lost by the volume mesh")
    notice = (
        f"{len(carried)} of the {len(parts)} separate parts of the surface are too small for the volume mesh at "
        f"volume.edge_length = {edge_length:g} ({', '.join(how)}; the largest {100 * biggest:.1f} % of the diagonal): "
        "each moves as one piece with the volume around its centre, and the energies see the other parts"
    )
    centres = np.stack([vertices[g].mean(axis=0) for g in groups])
    return CarriedParts(groups, centres, reduced, removed, notice)


def _without_small_components(solid: Solid, fraction: float, edge_length: float) -> tuple[Solid, int]:
    """The solid without its small connected components (same rule as the surface's parts)."""
    from .volume import solid_from_elements

    labels, count = simplex_components(len(solid.vertices), solid.elements)
    if count <= 1:
        return solid, 0
    element_label = labels[solid.elements[:, 0]]
    extents = np.array([_extent(solid.vertices[labels == c]) for c in range(count)])
    small = extents < min(edge_length * solid.diagonal, fraction * extents.max())
    drop = small[element_label]
    if not drop.any():
        return solid, 0
    return solid_from_elements(solid.vertices, solid.elements[~drop]), int(drop.sum())
