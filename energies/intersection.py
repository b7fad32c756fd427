"""Self-intersection energy by a ray grid along the print direction (METHOD section 7).

Rays along d_p through the cell centres of a ``nu x nv`` grid over each
deformed shape's projected bounding box (a row of ``nu`` rays in 2D). Along a
ray, a hit with n . d_p < 0 enters the solid and one with n . d_p > 0 leaves
it; where depth = entries - exits >= 2 the ray is inside a region covered
twice, and that length is summed:

    E = cell area x sum of those lengths

(a volume in 3D, an area in 2D). It is 0 for a shape that does not overlap
itself. The hits come from :class:`energies.raygrid.RayGrid`, a compiled
rasteriser, cast in 3D only at the rays that enter the shape at least twice
(:mod:`energies.overlap_cast`; the others cannot reach depth 2). The batch is
one call: the only loop over the shapes is numba's ``prange`` inside the
compiled kernel (each shape has its own grid and a hit list of its own
length, which does not fit one array expression); on the bunny proxy (2,898
facets, 64 x 64 rays) it costs 0.17 to 0.22 ms of CPU per shape on the
development machine (docs/benchmarks.md, issue 11).

Normalisation (``normalize=True``, the default): divided by the rest volume
(area in 2D), so the value is the fraction of the solid covered twice and one
weight means the same on every mesh. ``normalize=False`` gives the volume.
"""

from __future__ import annotations

import numpy as np

from supportless.framework.problems.energy import DeformationBatch, EnergyContext
from supportless.framework.errors import ConfigError
from .overlap_cast import edge_table
from .raygrid import RayGrid
from supportless.framework.registry import ENERGIES

#: Default rays per side of the grid, 3D and 2D.
DEFAULT_RESOLUTION = {3: 64, 2: 256}


@ENERGIES.register("intersection", kind="validity")
class IntersectionEnergy:
    """Volume (area in 2D) of the deformed solid covered at least twice.

    Parameters
    ----------
    context : EnergyContext
    resolution : int or (int, int), optional
        Rays per side of the grid (``nu x nv`` in 3D, ``nu`` in 2D); default
        64 x 64 in 3D, 256 in 2D.
    normalize : bool
        Divide by the rest volume (area in 2D).

    Calling it on a batch returns (P,) values >= 0.
    """

    name = "intersection"

    def __init__(self, context: EnergyContext, *, resolution=None, normalize: bool = True):
        dim = context.dim
        if resolution is None:
            resolution = DEFAULT_RESOLUTION[dim]
        self.grid = RayGrid(context.printer.for_dim(dim).up, resolution)
        self._key = ("overlap volume", tuple(int(n) for n in self.grid.counts))
        self.faces = context.rig.surface_faces
        # The surface's edges, for the cast that skips rays entered less than twice.
        self.edges = edge_table(self.faces) if dim == 3 else None
        volume = abs(context.rig.solid.volume)
        if normalize and volume <= 0:
            raise ConfigError("the solid has zero volume", "check the mesh: it must enclose a volume")
        self.scale = 1.0 / volume if normalize else 1.0

    def __call__(self, batch: DeformationBatch) -> np.ndarray:
        # Shared on the batch: the overlap limit casts the same rays as this term.
        volume = batch.shared(self._key, lambda: self.grid.overlap(batch.surface_rows, self.faces, batch.vertex_heights, self.edges))
        return volume * self.scale
