"""The run writers (experiments.outputs: JSON) and pictures (experiments.render) on tiny inputs.

The STL and OBJ writers are framework.meshes.mesh_formats's, tested in test_mesh.py.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from supportless.experiments import outputs, render


def test_json_has_no_nan_and_no_temporary_files(tmp_path):
    outputs.write_json(tmp_path / "r.json", {"a": float("nan"), "b": np.float32(1.5), "c": np.arange(3), "d": float("inf")})
    assert json.loads((tmp_path / "r.json").read_text()) == {"a": None, "b": 1.5, "c": [0, 1, 2], "d": None}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["r.json"]


def test_renders_count_the_risky_facets(tmp_path):
    from supportless.framework.meshes.shapes import builtin_shape

    shape = builtin_shape("mushroom")
    V, F = shape.mesh.vertices, shape.mesh.faces
    counts = render.render_shape(tmp_path / "m.png", V, F, np.array([0.0, 0, 1]), 45.0, "mushroom")
    # The cap's underside (40 x 40 minus the 12 x 12 column) is risky; on the 2 mm grid
    # that is (400 - 36) squares of two triangles each.
    assert counts == {"facets": float(len(F)), "risky": 2.0 * (400 - 36)}
    flat = builtin_shape("mushroom", dim=2)
    counts2d = render.render_shape(tmp_path / "m2.png", flat.mesh.vertices, flat.mesh.faces, np.array([0.0, 1]), 45.0, "2d")
    # In 2D the underside is two 14 mm stretches (x in [-20, -6] and [6, 20]) of 2 mm edges.
    assert counts2d["risky"] == 2 * (20 - 6) / 2.0
    for name in ("m.png", "m2.png"):
        assert (tmp_path / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # Read back: drawn at figsize x 110 dpi (9.0 x 4.4 in, 6.0 x 4.6 in in 2D), with
    # the risky underside in red; the T upside down (cap on the plate) has nothing red.
    import matplotlib.image

    from test_experiments import red_share

    pictures = {name: matplotlib.image.imread(tmp_path / name) for name in ("m.png", "m2.png")}
    assert pictures["m.png"].shape[:2] == (484, 990) and pictures["m2.png"].shape[:2] == (506, 660)
    assert red_share(pictures["m.png"]) > 1e-3 and red_share(pictures["m2.png"]) > 1e-4
    render.render_shape(tmp_path / "flipped.png", V * [1.0, 1.0, -1.0], F[:, ::-1], np.array([0.0, 0, 1]), 45.0, "flipped")
    assert red_share(matplotlib.image.imread(tmp_path / "flipped.png")) == 0.0


def test_convergence_plot_with_and_without_history(tmp_path, monkeypatch):
    import matplotlib.figure
    import matplotlib.image

    drawn = []  # what each saved figure shows: per axes, (label, x, y) of every line, and its texts
    savefig = matplotlib.figure.Figure.savefig

    def spy(figure, *args, **kwargs):
        drawn.append([
            ([(line.get_label(), list(line.get_xdata()), list(line.get_ydata())) for line in axes.get_lines()],
             [text.get_text() for text in axes.texts])
            for axes in figure.axes
        ])
        return savefig(figure, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", spy)
    history = [{"nfev": 10 * i, "best": 1.0 / i, "mean": 2.0 / i, "terms": {"arap": 0.1 * i}} for i in range(1, 6)]
    render.plot_convergence(tmp_path / "c.png", history, "t", {"arap": 1.0})
    render.plot_convergence(tmp_path / "e.png", [], "empty")
    (objective, _), (terms, _) = drawn[0]
    x = [10.0 * i for i in range(1, 6)]
    assert objective[0] == ("best", x, pytest.approx([1.0 / i for i in range(1, 6)]))
    assert objective[1] == ("batch mean", x, pytest.approx([2.0 / i for i in range(1, 6)]))
    assert terms == [("arap (w=1)", x, pytest.approx([0.1 * i for i in range(1, 6)]))]
    (empty_lines, empty_texts), _ = drawn[1]
    assert empty_lines == [] and empty_texts == ["no iterations recorded"]
    for name in ("c.png", "e.png"):
        assert matplotlib.image.imread(tmp_path / name).ndim == 3  # a real picture that decodes


def test_run_file_names_have_one_home():
    """experiments.outputs names a run's files; any other module's list of them must be that one."""
    import importlib
    import pkgutil

    import supportless.experiments as experiments

    copies = {}
    for info in pkgutil.walk_packages(experiments.__path__, "supportless.experiments."):
        if info.name.endswith(".__main__"):
            continue
        value = getattr(importlib.import_module(info.name), "RUN_FILES", None)
        if value is not None and value is not outputs.RUN_FILES:
            copies[info.name] = tuple(value)
    assert {name: set(files) for name, files in copies.items()} == {name: set(outputs.RUN_FILES) for name in copies}
    assert len(set(outputs.RUN_FILES)) == len(outputs.RUN_FILES) == 12
