"""optimizer.restarts (optimizers/restarts.py): independent searches sharing one budget."""

from __future__ import annotations

import numpy as np

from supportless.optimizers import ParticleSwarm, Termination
from supportless.optimizers.restarts import minimize_restarts, restart_seed, split_termination

from test_experiments import app_env  # noqa: F401  (fixture)


def sphere(X):
    X = np.atleast_2d(X)
    return ((X - 0.3) ** 2).sum(axis=1)


LOWER, UPPER = -np.ones(4), np.ones(4)


def test_one_restart_is_the_plain_run_bit_for_bit():
    plain = ParticleSwarm().minimize(sphere, LOWER, UPPER, termination=Termination(max_evaluations=600), seed=3)
    once = minimize_restarts(ParticleSwarm(), sphere, LOWER, UPPER, termination=Termination(max_evaluations=600), seed=3, count=1)
    assert np.array_equal(once.result.x, plain.x) and once.result.fun == plain.fun and once.result.nfev == plain.nfev


def test_restarts_share_the_budget_and_each_is_the_plain_run_of_its_seed():
    seen = []
    found = minimize_restarts(
        ParticleSwarm(), sphere, LOWER, UPPER, termination=Termination(max_evaluations=900), seed=5, count=3,
        callbacks=[lambda info: seen.append(info.nfev)],
    )
    assert found.result.nfev == sum(r.nfev for r in found.optima) <= 900 and len(found.optima) == 3
    # The callbacks see one run: evaluations only grow, up to the total.
    assert seen == sorted(seen) and seen[-1] == found.result.nfev
    for index, search in enumerate(found.optima):
        alone = ParticleSwarm().minimize(sphere, LOWER, UPPER, termination=Termination(max_evaluations=300), seed=restart_seed(5, index))
        assert np.array_equal(search.x, alone.x)
    assert found.result.fun == min(r.fun for r in found.optima)
    again = minimize_restarts(ParticleSwarm(), sphere, LOWER, UPPER, termination=Termination(max_evaluations=900), seed=5, count=3)
    assert np.array_equal(again.result.x, found.result.x)  # repeatable from its seed


def test_the_split_gives_every_evaluation_once():
    parts = split_termination(Termination(max_evaluations=1001, max_seconds=9.0), 4)
    assert [p.max_evaluations for p in parts] == [251, 250, 250, 250]
    assert all(p.max_seconds == 2.25 for p in parts)
    assert restart_seed(7, 0) == 7 and len({restart_seed(7, i) for i in range(5)}) == 5


def test_every_other_searchs_optimum_comes_right_after_the_runs_own():
    from supportless.experiments.select import Candidate, with_every_search

    found = minimize_restarts(ParticleSwarm(), sphere, LOWER, UPPER, termination=Termination(max_evaluations=300), seed=1, count=3)
    own = Candidate("optimum", np.asarray(found.result.x), float(found.result.fun))
    runner_up = Candidate("archive 1", np.full(4, 0.5), 1.0)
    ordered = with_every_search([own, runner_up], found)
    others = sorted((r.fun, i) for i, r in enumerate(found.optima) if not np.array_equal(r.x, found.result.x))
    assert len(others) == 2  # three different optima on the sphere at this budget
    assert [c.source for c in ordered] == ["optimum"] + [f"search {i} optimum" for _, i in others] + ["archive 1"]
    assert ordered[-1] is runner_up


def test_optimizer_restarts_through_the_console_script(tmp_path, app_env):
    """The app splits its budget between the searches, says so in result.json, and refuses what cannot work in one line."""
    import json

    from test_experiments import run_app

    done = run_app(["run", "mesh=arch", "mode=deform", "budget=150", "optimizer.restarts=3", "select.slicer_top_k=0",
                    "output.renders=false", f"hydra.run.dir={tmp_path / 'a'}"], app_env, tmp_path)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads((tmp_path / "a" / "result.json").read_text())
    assert result["evaluations"] == 150 and "independent searches" in result["message"]
    assert not (tmp_path / "a" / "checkpoint.pkl").exists()  # several searches: nothing to resume bit for bit
    refused = run_app(["run", "mesh=arch", "budget=2", "optimizer.restarts=3", f"hydra.run.dir={tmp_path / 'b'}"], app_env, tmp_path)
    assert refused.returncode == 2 and refused.stderr.count("\n") == 1 and "optimizer.restarts=3" in refused.stderr
