"""The distribution installs under the one import name ``supportless``."""

from __future__ import annotations

import ast
import re
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
FOLDERS = ("framework", "energies", "optimizers", "experiments")


def _pyproject() -> dict:
    return tomllib.loads((ROOT / "pyproject.toml").read_text())


def test_every_package_folder_is_installed_under_supportless():
    setuptools = _pyproject()["tool"]["setuptools"]
    listed = set(setuptools["packages"])
    for folder in FOLDERS:
        assert setuptools["package-dir"][f"supportless.{folder}"] == folder
        for init in sorted((ROOT / folder).rglob("__init__.py")):
            dotted = ".".join(init.parent.relative_to(ROOT).parts)
            assert f"supportless.{dotted}" in listed, f"{init.parent} is not in pyproject.toml's packages"


def test_no_module_imports_a_bare_top_level_folder_name():
    # From the repository root `import framework` would still work (the cwd is on
    # sys.path) and load a second copy of every class: only the installed names count.
    bare = re.compile(rf"^({'|'.join(FOLDERS)})(\.|$)")
    offenders = []
    for path in [*ROOT.glob("*/**/*.py")]:
        if ".venv" in path.parts or "examples" in path.parts:
            continue
        tree = ast.parse(path.read_text(), str(path))
        for node in ast.walk(tree):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            offenders += [f"{path.relative_to(ROOT)}:{node.lineno} {n}" for n in names if bare.match(n)]
    assert not offenders, offenders


def test_the_wheel_holds_only_supportless(tmp_path):
    """What `pip install .` puts into site-packages: supportless/* and the configs, no bare names."""
    import subprocess
    import sys
    import zipfile

    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "--no-build-isolation", "-w", str(tmp_path), str(ROOT)],
        check=True, capture_output=True, timeout=300,
    )
    (wheel,) = tmp_path.glob("supportless-*.whl")
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names if not n.split("/")[0].endswith(".dist-info")}
    assert tops == {"supportless"}, tops
    assert "supportless/framework/registry.py" in names
    assert "supportless/experiments/conf/config.yaml" in names
    entry_points = next(n for n in names if n.endswith(".dist-info/entry_points.txt"))
    text = zipfile.ZipFile(wheel).read(entry_points).decode()
    assert "supportless = supportless.experiments.cli:main" in text
