"""The pose preset (``+experiment=pose``) through the console script: the built-in figure
re-posed through its automatic skeleton, its bones turning at their joints, within the
preset's limits, measured independently on the files the run wrote."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from benchmarks.bench_pose import surface_strain
from test_experiments import app_env, run_app  # noqa: F401  (app_env is a fixture)


@pytest.fixture(scope="module")
def pose_run(tmp_path_factory, app_env):
    out = tmp_path_factory.mktemp("pose") / "run"
    done = run_app(
        ["run", "mesh=figure", "+experiment=pose", "budget=3000", "select.slicer_top_k=0", "output.renders=false", f"hydra.run.dir={out}"],
        app_env,
        out.parent,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return out, done.stdout


def test_the_pose_preset_rigs_a_skeleton_that_turns_at_its_joints(pose_run):
    out, _ = pose_run
    result = json.loads((out / "result.json").read_text())
    assert result["config"]["handles"]["source"] == "skeleton" and result["config"]["handles"]["pivot"] == "chain"
    bones = json.loads((out / "handles.json").read_text())["handles"]
    assert len(bones) >= 5 and all("bone" in b for b in bones)
    # One connected skeleton: every joint is shared by the bones meeting there, exactly.
    ends = [tuple(end) for b in bones for end in b["bone"]]
    joints = set(ends)
    assert len(joints) == len(bones) + 1  # a tree of b bones has b + 1 joints


def test_the_pose_is_bounded_by_what_a_person_sees_and_removes_support(pose_run):
    out, stdout = pose_run
    result = json.loads((out / "result.json").read_text())
    values = result["limits"]["values"]
    assert set(values) == {"volume", "strain", "inverted", "overlap"}  # no Hausdorff, no largest-edge stretch
    assert values["strain"]["limit"] == 0.2 and values["volume"]["limit"] == 0.01
    # Measured again here, on the written files, independently of framework/problems/limits.py.
    # (STL stores single precision: agreement to 1e-4, not to rounding.)
    strain = surface_strain(out / "rest.stl", out / "deformed.stl")
    assert strain["p99"] <= 0.2 * (1 + 1e-4)
    assert strain["p99"] == pytest.approx(values["strain"]["value"], rel=1e-4)
    rest = trimesh.load(out / "rest.stl", force="mesh")
    deformed = trimesh.load(out / "deformed.stl", force="mesh")
    assert abs(deformed.volume / rest.volume - 1) <= 0.01 * (1 + 1e-4)
    # The arms moved: the pose is not the rest shape, and the proxy's support went down.
    assert np.abs(deformed.vertices - rest.vertices).max() > 0.05 * np.linalg.norm(rest.extents)
    assert result["metrics"]["after"]["support_reduction"] > 0.15
    # The summary line says which distortion was bounded, and by how much.
    summary = next(line for line in stdout.splitlines() if line.startswith("figure /"))
    assert "p99 surface strain" in summary and "20%" in summary
