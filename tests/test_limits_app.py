"""The app keeps its limits: measured on its written result by the independent outcome metrics."""

from __future__ import annotations

import json

import numpy as np
import pytest

from test_experiments import app_env, run_app  # noqa: F401  (app_env is a fixture)

pytestmark = pytest.mark.slow


@pytest.mark.parametrize(
    "override, metric, bound",
    [("limits.hausdorff=0.02", "hausdorff_rel", 0.02), ("limits.volume=0.005", "volume_change_rel", 0.005)],
)
def test_the_mushroom_ends_within_a_tighter_limit(tmp_path, app_env, override, metric, bound):
    # select.slicer_top_k=0: the optimum itself (stepped back into the limits) is returned,
    # not a slicer pick that could be the untouched rest shape.
    out = tmp_path / "run"
    done = run_app(
        ["run", override, "mode=deform", "budget=3000", "select.slicer_top_k=0", "output.renders=false", f"hydra.run.dir={out}"], app_env, tmp_path
    )
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((out / "result.json").read_text())
    after = result["metrics"]["after"]
    # The point-to-surface Hausdorff after alignment and the element volume of the outcome
    # metrics, not the limits' own measure.
    assert abs(after[metric]) <= bound
    assert np.abs(result["x"]).max() > 0  # a deformation, not the rest pose
    limits = result["limits"]
    name = override.split(".")[1].split("=")[0]
    assert limits["values"][name]["limit"] == bound and limits["values"][name]["value"] <= bound
    assert result["selection"]["judged_by"] == "objective"
    assert all(entry["margin"] >= 0 for entry in limits["values"].values())


def test_the_default_run_is_judged_by_the_slicer_and_never_worse_than_the_rest(tmp_path, app_env, prusa_slicer):
    out = tmp_path / "run"
    done = run_app(["run", "mode=deform", "budget=1500", "output.renders=false", f"hydra.run.dir={out}"], app_env, tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((out / "result.json").read_text())
    selection = result["selection"]
    assert selection["judged_by"] == "slicer"
    candidates = selection["candidates"]
    assert candidates[-1]["source"] == "rest" and len(candidates) == 5  # the top 4 and the rest shape
    # Sliced at every turn: the rest and the finalists (the others at the first turn only).
    chosen = candidates[selection["chosen"]]
    rest = candidates[-1]
    assert len(rest["slicer_turns_mm"]) == len(selection["turns_deg"]) == 4 and None not in rest["slicer_turns_mm"]
    assert chosen["slicer_support_mm"] <= rest["slicer_support_mm"]
    if chosen is not rest:  # the noise rule: a gain beyond half of both spreads
        gain = rest["slicer_support_mm"] - chosen["slicer_support_mm"]
        spread = lambda c: max(c["slicer_turns_mm"]) - min(c["slicer_turns_mm"])  # noqa: E731
        assert gain > 0.5 * (spread(rest) + spread(chosen))
    assert result["slicer"]["after"]["slicer_support_mm"] == chosen["slicer_support_mm"]
    assert "slicer support" in done.stdout
    # Whatever was picked keeps every limit, by the independent outcome metrics too.
    assert result["metrics"]["after"]["hausdorff_rel"] <= 0.05 and abs(result["metrics"]["after"]["volume_change_rel"]) <= 0.01
