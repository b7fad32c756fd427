"""The slices' figures kept by their exact inputs (experiments.measure.slicer, kind ``slice``
of framework.plumbing.cache): a repeated slice is read back, any changed input slices again.

A stand-in slicer (a small script on SUPPORTLESS_PRUSA_SLICER) logs each call and
writes G-code whose support is the number in $FAKE_SUPPORT, so every test sees
exactly when PrusaSlicer would have run; no real slicer is needed.
"""

from __future__ import annotations

import os
import stat
import sys
from pathlib import Path

import numpy as np
import pytest

from supportless.experiments.measure import slicer
from supportless.experiments.measure.slicer import SlicerSettings, slice_meshes

FAKE = """#!{python}
import os, sys
args = sys.argv[1:]
with open(os.environ["FAKE_CALLS"], "a") as log:
    log.write(" ".join(args) + "\\n")
if os.environ.get("FAKE_FAIL"):
    sys.exit(1)
support = float(os.environ.get("FAKE_SUPPORT", "5"))
with open(args[args.index("--output") + 1], "w") as out:
    out.write(";TYPE:Support material\\nG1 X1 E%r\\n;TYPE:Perimeter\\nG1 X2 E%r\\n" % (support, support + 10.0))
"""


@pytest.fixture
def fake_slicer(tmp_path, monkeypatch):
    script = tmp_path / "fake-prusa-slicer"
    script.write_text(FAKE.format(python=sys.executable))
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    calls = tmp_path / "calls.log"
    calls.touch()
    monkeypatch.setenv("SUPPORTLESS_PRUSA_SLICER", str(script))
    monkeypatch.setenv("FAKE_CALLS", str(calls))
    monkeypatch.delenv("FAKE_FAIL", raising=False)
    slicer._binary_identity.cache_clear()

    def count() -> int:
        return len(calls.read_text().splitlines())

    return script, count


def box(shift: float = 0.0):
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    V[6, 2] += shift
    F = np.array([[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4],
                  [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]])
    return V, F


def settings(tmp_path: Path, **kw) -> SlicerSettings:
    return SlicerSettings(size_mm=20.0, cache_dir=str(tmp_path / "cache"), **kw)


def test_a_repeated_slice_is_read_back_without_running_the_slicer(tmp_path, fake_slicer, monkeypatch):
    _, count = fake_slicer
    first = slice_meshes([box()], settings=settings(tmp_path), turns=2)[0]
    assert count() == 2 and first.support_mm == 5.0 and first.total_mm == 15.0
    # The slicer would now say something else: the figures still come from the first slices.
    monkeypatch.setenv("FAKE_SUPPORT", "7")
    again = slice_meshes([box()], settings=settings(tmp_path), turns=2)[0]
    assert count() == 2
    assert again.support_turns_mm == first.support_turns_mm and again.support_g == first.support_g


@pytest.mark.parametrize(
    "change",
    ["a moved vertex", "another turn", "another threshold", "another layer height", "another option", "another scale"],
)
def test_any_changed_input_slices_again(tmp_path, fake_slicer, change):
    _, count = fake_slicer
    slice_meshes([box()], settings=settings(tmp_path), turns=1)
    assert count() == 1
    mesh, kw, turns, alpha = box(), {}, 1, 45.0
    if change == "a moved vertex":
        mesh = box(1e-3)
    elif change == "another turn":
        turns = 2  # 0 and 45 degrees: the 45-degree one is new
    elif change == "another threshold":
        alpha = 40.0
    elif change == "another layer height":
        kw = {"layer_height": 0.1}
    elif change == "another option":
        kw = {"extra": ("--support-material-buildplate-only=1",)}
    elif change == "another scale":
        kw = {"size_mm": 25.0}
    chosen = {**{"size_mm": 20.0, "cache_dir": str(tmp_path / "cache")}, **kw}
    slice_meshes([mesh], alpha_max=alpha, settings=SlicerSettings(**chosen), turns=turns)
    assert count() == 2


def test_a_changed_profile_or_binary_slices_again(tmp_path, fake_slicer):
    script, count = fake_slicer
    profile = tmp_path / "mine.ini"
    profile.write_text("layer_height = 0.2\n")
    slice_meshes([box()], settings=settings(tmp_path, config=str(profile)))
    slice_meshes([box()], settings=settings(tmp_path, config=str(profile)))
    assert count() == 1
    profile.write_text("layer_height = 0.3\n")  # same path, other content
    slice_meshes([box()], settings=settings(tmp_path, config=str(profile)))
    assert count() == 2
    st = script.stat()
    os.utime(script, ns=(st.st_atime_ns, st.st_mtime_ns + 10**9))  # a new slicer binary
    slicer._binary_identity.cache_clear()
    slice_meshes([box()], settings=settings(tmp_path, config=str(profile)))
    assert count() == 3


def test_without_the_cache_or_with_kept_files_every_call_slices(tmp_path, fake_slicer):
    _, count = fake_slicer
    for _ in range(2):
        slice_meshes([box()], settings=settings(tmp_path, cache=False))
    assert count() == 2
    slice_meshes([box()], settings=settings(tmp_path))  # stored now
    kept = tmp_path / "kept"
    slice_meshes([box()], settings=settings(tmp_path), keep_dir=kept)
    assert count() == 4 and list(kept.glob("*.gcode"))


def test_a_failed_slice_is_not_kept_and_a_corrupt_entry_is_sliced_again(tmp_path, fake_slicer, monkeypatch):
    _, count = fake_slicer
    monkeypatch.setenv("FAKE_FAIL", "1")
    failed = slice_meshes([box()], settings=settings(tmp_path))[0]
    assert not failed.ok
    monkeypatch.delenv("FAKE_FAIL")
    assert slice_meshes([box()], settings=settings(tmp_path))[0].support_mm == 5.0
    assert count() == 2
    (entry,) = (tmp_path / "cache").glob("slice-*.npz")
    entry.write_bytes(b"not an npz file")
    with pytest.warns(UserWarning, match="corrupt"):
        again = slice_meshes([box()], settings=settings(tmp_path))[0]
    assert again.support_mm == 5.0 and count() == 3


def test_the_apps_slicer_settings_use_the_runs_cache(tmp_path):
    from supportless.experiments.validate import Settings
    from supportless.framework.plumbing.cache import Cache

    run = Settings.__new__(Settings)  # only what slicer_settings reads
    run.cache, run.slicer_profile, run.size_mm = Cache(tmp_path / "runs-cache", enabled=False), None, 50.0
    chosen = run.slicer_settings()
    assert chosen.cache is False and chosen.cache_dir == str(tmp_path / "runs-cache") and chosen.size_mm == 50.0


def test_the_slice_command_slices_again_with_no_cache(tmp_path, fake_slicer, monkeypatch, capsys):
    import trimesh

    from supportless.experiments.measure.slice_command import slice_command

    _, count = fake_slicer
    monkeypatch.setenv("SUPPORTLESS_CACHE_DIR", str(tmp_path / "cache"))
    part = tmp_path / "box.stl"
    trimesh.creation.box((10, 10, 10)).export(part)
    assert slice_command([str(part)]) == 0 and slice_command([str(part)]) == 0
    assert count() == 4  # four turns, once: the second call read them back
    assert slice_command([str(part), "--no-cache"]) == 0
    assert count() == 8
    assert "5.0" in capsys.readouterr().out
