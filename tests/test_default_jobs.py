"""The README's jobs, judged by the slicer: ``make run`` shows the method working, and
the mushroom (a T whose bridged cap no deformation helps) keeps its rest shape."""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path

import numpy as np
import pytest
import trimesh

from test_experiments import app_env, run_app  # noqa: F401  (app_env is a fixture)

ROOT = Path(__file__).resolve().parents[1]
needs_slicer = pytest.mark.usefixtures("prusa_slicer")


def make_run_overrides() -> list[str]:
    """The overrides of the Makefile's ``run`` target (``$(BIN)/supportless run ...``)."""
    text = (ROOT / "Makefile").read_text()
    recipe = re.search(r"^run:.*\n\t\$\(BIN\)/supportless run(.*)$", text, re.M)
    assert recipe, "the Makefile's run target calls $(BIN)/supportless run"
    return shlex.split(recipe.group(1))


@needs_slicer
@pytest.mark.slow
def test_make_run_re_poses_a_built_in_shape_and_the_slicer_agrees(tmp_path, app_env):
    out = tmp_path / "run"
    done = run_app(["run", *make_run_overrides(), "output.renders=false", f"hydra.run.dir={out}"], app_env, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((out / "result.json").read_text())
    assert result["config"]["handles"]["source"] == "skeleton"
    slicer = result["slicer"]["after"]
    # The judge's turn-averaged reduction, clear of its own noise allowance, and large.
    assert slicer["slicer_support_reduction"] >= 0.5
    assert slicer["slicer_support_reduction"] > slicer["slicer_support_reduction_noise"]
    values = result["limits"]["values"]
    assert all(v["value"] <= v["limit"] * (1 + 1e-9) + 1e-12 for v in values.values())
    summary = next(line for line in done.stdout.splitlines() if " / pso / " in line)
    assert "slicer support -" in summary and "within " in summary
    # The deformation at work: its own share of the change, beyond the turn's, over the same turns.
    assert slicer["deformation_share"] >= 0.05 and "the deformation -" in summary
    assert slicer["orientation_share"] + slicer["deformation_share"] == pytest.approx(slicer["slicer_support_reduction"])


@needs_slicer
@pytest.mark.slow
def test_the_mushroom_keeps_its_rest_shape(tmp_path, app_env):
    """Every deformation of the mushroom tilts its bridged cap, which the slicer then supports:
    the judge returns the shape as given, and says so."""
    out = tmp_path / "run"
    done = run_app(["run", "mesh=mushroom", "mode=deform", "output.renders=false", f"hydra.run.dir={out}"], app_env, tmp_path)
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((out / "result.json").read_text())
    selection = result["selection"]
    assert selection["judged_by"] == "slicer"
    assert selection["candidates"][selection["chosen"]]["source"] == "rest"
    assert len(selection["candidates"]) >= 2  # deformations were offered and refused
    rest = trimesh.load(out / "rest.stl", force="mesh")
    written = trimesh.load(out / "deformed.stl", force="mesh")
    np.testing.assert_allclose(written.vertices, rest.vertices, atol=1e-9)
    assert "the rest shape" in done.stdout
