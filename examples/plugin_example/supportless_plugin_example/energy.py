"""``build_height``: the height of the deformed part above the build plate.

A taller print takes longer (more layers), so a plugin author might add this
term next to the built-in ones. Like every supportless energy it is built once
for a rig and then evaluates a whole batch of P deformations at once.
"""

from __future__ import annotations

import numpy as np


class BuildHeightEnergy:
    """Height of the highest surface vertex above the plate, relative to the rest height.

    Parameters
    ----------
    context : framework.problems.energy.EnergyContext
        The rig and the printer (read once, here).
    normalize : bool
        Divide by the rest height, so that the rest pose scores 1.

    Calling it on a ``DeformationBatch`` returns (P,) values >= 0.
    """

    name = "build_height"

    def __init__(self, context, *, normalize: bool = True):
        rest = context.rig.rest_surface @ context.printer.up  # (s,) rest heights
        height = float(rest.max() - rest.min())
        self.scale = 1.0 / height if normalize and height > 0 else 1.0

    def __call__(self, batch) -> np.ndarray:
        # vertex_heights (P, s) is shared with the other terms of the batch.
        return batch.vertex_heights.max(axis=1) * self.scale
