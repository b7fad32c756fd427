"""Preprocessing of the bunny, cold and warm: load, volume mesh, weights.

``python -m benchmarks.bench_preprocessing`` prints a Markdown table. Cold
uses an empty cache directory; warm repeats the same setup with that cache.
"""

from __future__ import annotations

import tempfile
import time

from supportless.framework.plumbing.cache import Cache
from supportless.framework.meshes.mesh import load_mesh
from supportless.framework.problems.pipeline import HandleSpec, prepare

from .common import machine, require_bunny, table


def run() -> str:
    bunny = str(require_bunny())
    rows = []
    load_mesh(bunny)  # the first call pays for importing trimesh/scipy (~1 s)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        load_mesh(bunny)
        load = time.perf_counter() - start
        for label in ("cold", "warm"):
            cache = Cache(tmp)
            start = time.perf_counter()
            prepared = prepare(bunny, handles=HandleSpec("auto", 11), cache=cache)
            total = time.perf_counter() - start
            rows.append(
                [
                    label,
                    total,
                    total - load,
                    len(prepared.rig.solid.vertices),
                    len(prepared.rig.solid.elements),
                    len(prepared.rig.solid.boundary),
                    len(prepared.output.faces),
                    f"{cache.hits} hits / {cache.misses} misses",
                ]
            )
    header = [
        "cache",
        "prepare total (s)",
        "volume mesh + weights (s, total - load)",
        "proxy vertices",
        "tetrahedra",
        "proxy boundary facets",
        "output facets",
        "cache",
    ]
    return f"Machine: {machine()}\n\nMesh load alone: {load:.2f} s\n\n" + table(header, rows)


if __name__ == "__main__":
    print(run())
