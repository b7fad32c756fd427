"""A third-party plugin (examples/plugin_example) installed with pip and run through the app.

It registers an energy and an optimizer through the entry points
``supportless.energies`` / ``supportless.optimizers`` and adds its YAML configs
to Hydra's search path, so ``energy=with_build_height optimizer=random_search``
work with no other setup.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from test_experiments import app_env, run_app  # noqa: F401  (fixture)

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "plugin_example"


@pytest.fixture(scope="module")
def plugin_path(tmp_path_factory) -> Path:
    """pip install the example into a private folder (offline first, then with build isolation)."""
    target = tmp_path_factory.mktemp("plugin")
    # Build from a copy: setuptools writes build/ and *.egg-info beside the sources.
    source = tmp_path_factory.mktemp("plugin-source") / "plugin_example"
    shutil.copytree(EXAMPLE, source, ignore=shutil.ignore_patterns("build", "*.egg-info", "__pycache__"))
    attempts = []
    for isolation in (["--no-build-isolation"], []):
        done = subprocess.run(
            [sys.executable, "-m", "pip", "install", "--quiet", "--no-deps", "--no-input", *isolation,
             "--target", str(target), str(source)],
            capture_output=True, text=True, timeout=300,
        )
        if done.returncode == 0:
            return target
        attempts.append(done.stderr.strip().splitlines()[-1] if done.stderr.strip() else f"exit {done.returncode}")
    # A failure, not a skip: a broken example (or packaging) must not turn both tests into skips.
    pytest.fail(f"pip could not install examples/plugin_example (offline, then with build isolation): {attempts}", pytrace=False)


def test_plugin_energy_and_optimizer_run_through_the_app(plugin_path, tmp_path, app_env):  # noqa: F811
    env = dict(app_env, PYTHONPATH=str(plugin_path))
    done = run_app(
        ["run", "mesh=cantilever2d", "energy=with_build_height", "optimizer=random_search", "budget=40",
         f"hydra.run.dir={tmp_path / 'run'}"],
        env, tmp_path,
    )
    assert done.returncode == 0, done.stderr[-3000:]
    result = json.loads((tmp_path / "run" / "result.json").read_text())
    assert result["optimizer"]["name"] == "random_search" and result["evaluations"] == 40
    assert set(result["terms"]["after"]) == {"arap", "overhang", "intersection", "build_height"}
    # The rest pose scores 1 (normalised by the rest height); the plugin puts it in the first batch.
    assert result["terms"]["before"]["build_height"] == pytest.approx(1.0)
    assert result["objective"]["after"] <= result["objective"]["before"] + 1e-12


def test_plugin_names_appear_in_the_registries_and_errors(plugin_path, tmp_path, app_env):  # noqa: F811
    env = dict(app_env, PYTHONPATH=str(plugin_path))
    done = run_app(["run", "optimizer.name=nope", f"hydra.run.dir={tmp_path / 'run'}"], env, tmp_path)
    assert done.returncode == 2
    assert "random_search" in done.stderr and "pso" in done.stderr  # listed among the known optimizers
    without = run_app(["run", "optimizer=random_search", f"hydra.run.dir={tmp_path / 'run2'}"], app_env, tmp_path)
    assert without.returncode == 2 and "optimizer/random_search" in without.stderr  # not installed: not found
