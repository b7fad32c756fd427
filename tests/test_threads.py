"""Numba's threading layer (framework/plumbing/threads.py): the choice, and forks after a kernel.

The layer is picked once per process, so every check runs in a fresh interpreter.
"""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

import pytest

# A parallel kernel of the package, on a tiny batch: it makes numba pick its layer.
KERNEL = """
import numpy as np
from supportless.framework.rigging import skinning
skinning.deform(np.ones((70, 8)), np.ones((2, 8, 3)))
"""


def _omp_loads() -> bool:
    script = "from numba.np.ufunc import omppool"
    return subprocess.run([sys.executable, "-c", script], capture_output=True).returncode == 0


OMP = _omp_loads()


def _run(script: str, **env: str) -> subprocess.CompletedProcess:
    clean = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_THREADING_LAYER")}
    return subprocess.run(
        [sys.executable, "-c", textwrap.dedent(script)], capture_output=True, text=True, env={**clean, **env}, timeout=120
    )


@pytest.mark.parametrize("numba_first", [False, True])
def test_the_package_prefers_openmp_then_workqueue(numba_first):
    """Whether numba was imported before the package or not, the first kernel runs
    on OpenMP where libgomp loads, else on workqueue; never TBB."""
    head = "import numba\n" if numba_first else ""
    done = _run(head + KERNEL + "import numba\nprint(numba.threading_layer())")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-1] == ("omp" if OMP else "workqueue")


def test_the_environment_chooses_the_layer_over_the_package():
    done = _run(KERNEL + "import numba\nprint(numba.threading_layer())", NUMBA_THREADING_LAYER="workqueue")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-1] == "workqueue"


@pytest.mark.skipif(not OMP, reason="numba's OpenMP layer does not load here (no libgomp), so no fork is unsafe")
def test_a_fork_after_an_openmp_kernel_is_warned_about_and_one_before_is_not():
    fork_and_wait = """
import os
from supportless.framework.plumbing.threads import openmp_started
print("started", openmp_started())
pid = os.fork()
if pid == 0:
    os._exit(0)
os.waitpid(pid, 0)
"""
    before = _run("import supportless.framework\n" + fork_and_wait)
    assert before.returncode == 0 and "started False" in before.stdout and "RuntimeWarning" not in before.stderr
    after = _run(KERNEL + fork_and_wait)
    assert after.returncode == 0 and "started True" in after.stdout
    assert "forking after numba's GNU OpenMP threads started" in after.stderr and "NUMBA_THREADING_LAYER=workqueue" in after.stderr
    # A subprocess execs another program: safe, and not warned about (Popen
    # runs the fork hooks when it has a preexec_fn).
    launch = _run(KERNEL + "import subprocess\nsubprocess.run(['true'], preexec_fn=lambda: None, check=True)\nprint('launched')")
    assert launch.returncode == 0 and "launched" in launch.stdout and "RuntimeWarning" not in launch.stderr


def test_a_sweep_worker_that_ran_an_openmp_kernel_runs_its_job_without_forking(monkeypatch, tmp_path, caplog):
    """numba would terminate the forked child at its first kernel, so the job runs in the worker."""
    from supportless.experiments import isolation

    monkeypatch.setattr("supportless.framework.plumbing.threads.openmp_started", lambda: True)

    def no_fork():
        raise AssertionError("forked although OpenMP had started")

    monkeypatch.setattr(os, "fork", no_fork)
    result = isolation.execute_in_child(lambda cfg, out: {"ran in": os.getpid(), "out": str(out)}, None, tmp_path)
    assert result == {"ran in": os.getpid(), "out": str(tmp_path)}
    assert "runs in the worker" in caplog.text


def test_the_omp_check_needs_numba_to_have_picked_a_layer():
    done = _run("import numba, supportless.framework\nfrom supportless.framework.plumbing.threads import openmp_started\nprint(openmp_started())")
    assert done.returncode == 0, done.stderr
    assert done.stdout.split()[-1] == "False"
