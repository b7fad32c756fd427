"""The energy example of docs/plugins.md, run as written (issue 28): a plugin author's
first copy-and-paste must work, and compute what the doc says it computes."""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

DOC = Path(__file__).resolve().parents[1] / "docs" / "plugins.md"


def _doc_block(defines: str) -> str:
    blocks = re.findall(r"```python\n(.*?)```", DOC.read_text(encoding="utf-8"), flags=re.S)
    found = [b for b in blocks if defines in b]
    assert len(found) == 1, f"docs/plugins.md has {len(found)} python blocks defining {defines!r}"
    return found[0]


def test_the_docs_energy_example_runs_on_a_batch_and_matches_a_per_particle_loop():
    from supportless.framework.problems.pipeline import build_problem, prepare

    namespace: dict = {}
    exec(compile(_doc_block("class BuildHeightEnergy"), str(DOC), "exec"), namespace)
    energy_class = namespace["BuildHeightEnergy"]

    problem = build_problem(prepare("builtin:arch"))
    energy = energy_class(problem.context)
    assert energy.name == "build_height"
    rng = np.random.default_rng(0)
    X = np.vstack([problem.rest_point(), rng.uniform(problem.lower, problem.upper, size=(4, problem.num_parameters))])
    values = np.asarray(energy(problem.batch(X)))
    assert values.shape == (len(X),)
    up = np.asarray(problem.printer.up, dtype=float)
    rest_heights = problem.rig.rest_surface @ up
    for value, x in zip(values, X):
        # One particle at a time: its surface's tallest point above its lowest (the plate),
        # over the rest shape's height.
        heights = problem.batch(x[None]).surface_vertices[0] @ up
        assert np.isclose(value, (heights.max() - heights.min()) / (rest_heights.max() - rest_heights.min()))
    assert np.isclose(values[0], 1.0)
