"""Curve-skeleton libraries for handles=skeleton, compared on the figure and the shared meshes
(docs/bench/skeleton.md).

    python -m benchmarks.bench_skeleton            # needs ../shared/meshes; skeletor: pip install skeletor

Each library skeletonizes the same surface, the default volume mesh's boundary
(closed for every input; the open scans' proxy). Columns: wall seconds of the
skeleton alone, its nodes, branch points (degree >= 3), leaves, loops, the
share of nodes and of segment samples inside the solid (the volume mesh's point
location), and whether a second call gives the same nodes. Then the
handles=skeleton pipeline (framework/rigging/skeleton.py) at handles.count = 12: bones,
joints, seconds, whether every bone is inside and the handle checks pass.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from .common import SHARED_MESHES, machine, table

MESHES = ["builtin:figure", "cow", "suzanne", "beetle", "teapot", "stanford-bunny", "ogre"]


def _solid(spec: str):
    from supportless.framework.plumbing.cache import Cache
    from supportless.framework.problems.pipeline import build_solid, load_input
    from supportless.framework.rigging.volume import VolumeOptions

    if not spec.startswith("builtin:"):
        spec = str(SHARED_MESHES / f"{spec}.obj")
    cache = Cache()
    mesh, _, builtin = load_input(spec, cache)
    return build_solid(mesh, VolumeOptions(), cache, builtin=builtin)


def _pygel(method: str):
    from pygel3d import graph, hmesh

    from supportless.framework.rigging.skeleton import _quiet_stdout

    def run(vertices, faces):
        g = graph.from_mesh(hmesh.Manifold.from_triangles(vertices, faces.astype(np.int32)))
        with _quiet_stdout():
            s = {"LS": lambda: graph.LS_skeleton(g, sampling=False), "LS sampled": lambda: graph.LS_skeleton(g),
                 "MSLS": lambda: graph.MSLS_skeleton(g)}[method]()
        ids = np.array(list(s.nodes()))
        index = {n: i for i, n in enumerate(ids.tolist())}
        edges = sorted({(min(index[a], index[b]), max(index[a], index[b])) for a in ids.tolist() for b in s.neighbors(a)})
        return np.array(s.positions())[ids], np.array(edges).reshape(-1, 2)

    return run


def _skeletor(method: str):
    def run(vertices, faces):
        import skeletor
        import trimesh

        mesh = trimesh.Trimesh(vertices, faces, process=False)
        scale = 0.05 * float(np.linalg.norm(vertices.max(0) - vertices.min(0)))
        if method == "wavefront":
            s = skeletor.skeletonize.by_wavefront(mesh, waves=1, step_size=1, progress=False)
        elif method == "vertex clusters":
            s = skeletor.skeletonize.by_vertex_clusters(mesh, sampling_dist=scale, progress=False)
        elif method == "contraction":
            s = skeletor.skeletonize.by_vertex_clusters(skeletor.pre.contract(mesh, iter_lim=10, progress=False), sampling_dist=scale, progress=False)
        else:
            s = skeletor.skeletonize.by_teasar(mesh, inv_dist=scale, progress=False)
        return np.asarray(s.vertices, dtype=float), np.asarray(s.edges, dtype=np.int64)

    return run


METHODS = {
    "pygel3d LS (sampling off)": _pygel("LS"),
    "pygel3d LS (sampled)": _pygel("LS sampled"),
    "pygel3d MSLS": _pygel("MSLS"),
    "skeletor wavefront": _skeletor("wavefront"),
    "skeletor vertex clusters": _skeletor("vertex clusters"),
    "skeletor contraction": _skeletor("contraction"),
    "skeletor TEASAR": _skeletor("teasar"),
}


def _measure(solid, run):
    import scipy.sparse
    from scipy.sparse.csgraph import connected_components

    from supportless.framework.rigging.skeleton import _boundary_surface
    from supportless.framework.rigging.volume import containing_element

    vertices, faces = _boundary_surface(solid)
    start = time.perf_counter()
    nodes, edges = run(vertices, faces)
    seconds = time.perf_counter() - start
    again, _ = run(vertices, faces)
    same = again.shape == nodes.shape and np.array_equal(np.sort(again, axis=0), np.sort(nodes, axis=0))
    degree = np.bincount(edges.ravel(), minlength=len(nodes))
    used = degree > 0
    graph = scipy.sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(len(nodes),) * 2)
    parts = connected_components(graph, directed=False)[0] - int((~used).sum())
    t = np.linspace(0.0, 1.0, 9)[None, :, None]
    samples = (nodes[edges[:, 0]][:, None] * (1 - t) + nodes[edges[:, 1]][:, None] * t).reshape(-1, 3)
    nodes_in = (containing_element(solid, np.ascontiguousarray(nodes[used])) >= 0).mean()
    samples_in = (containing_element(solid, np.ascontiguousarray(samples)) >= 0).mean()
    return [f"{seconds:.2f}", int(used.sum()), int((degree >= 3).sum()), int((degree == 1).sum()),
            len(edges) - int(used.sum()) + parts, f"{nodes_in:.2f}", f"{samples_in:.3f}", "yes" if same else "no"]


def main(argv=None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--meshes", nargs="*", default=MESHES)
    parser.add_argument("--methods", nargs="*", default=list(METHODS))
    args = parser.parse_args(argv)
    warnings.filterwarnings("ignore")
    from supportless.framework.rigging.skeleton import bones_inside, skeleton_handles
    from supportless.framework.rigging.weights import handle_vertices

    print(f"machine: {machine()}\n")
    rows, ours = [], []
    for spec in args.meshes:
        solid, _ = _solid(spec)
        name = spec.replace("builtin:", "")
        for method in args.methods:
            try:
                rows.append([name, method, *_measure(solid, METHODS[method])])
            except Exception as err:  # a library that fails on a mesh is a result
                rows.append([name, method, f"failed: {err.__class__.__name__}", "", "", "", "", "", "", ""])
        start = time.perf_counter()
        handles = skeleton_handles(solid, 12)
        seconds = time.perf_counter() - start
        joints = len(np.unique(np.vstack([handles.starts, handles.ends]), axis=0))
        try:
            handle_vertices(solid, handles)
            checks = "pass"
        except Exception as err:
            checks = str(err)[:60]
        ours.append([name, len(solid.boundary), int(handles.is_bone.sum()), int((~handles.is_bone).sum()), joints,
                     f"{seconds:.2f}", "yes" if bones_inside(solid, handles).all() else "no", checks])
    print(table(["mesh", "method", "seconds", "nodes", "branch", "leaves", "loops", "nodes inside", "samples inside", "repeatable"], rows))
    print()
    print(table(["mesh", "boundary facets", "bones", "point handles", "joints", "seconds", "all inside", "handle checks"], ours))


if __name__ == "__main__":
    main()
