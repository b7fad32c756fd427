"""Numba's threading layer: which one the parallel kernels run on, and what a fork after them costs.

Every batch evaluation launches a dozen parallel kernels, so what a launch
costs matters as much as the kernels. Numba's layers, measured on the 2-core
development VM (docs/benchmarks.md, section "Performance, third pass"):

* ``omp`` (GNU OpenMP): its threads spin a while between kernels, so a
  kernel starts in about 3 us. The throughput batch took 26.0-26.7 ms wall
  against 30.9-39.1 ms on ``workqueue`` (5 interleaved pairs, the same CPU
  time), the reference workload 2.82-3.08 against 3.53-3.60 s.
* ``workqueue``: wakes its threads for every kernel (160-170 us a launch,
  median), and a thread woken late holds up the whole kernel. Fork-safe.
* ``tbb``: can spin forever in ``tbb::finalize`` at interpreter exit (seen
  here), so it is never chosen first.

Pinning OpenMP's threads (``OMP_PROC_BIND=true``) made the throughput batch
half as fast on the VM; the package leaves the binding to the environment.

So the package prefers ``omp`` and falls back to ``workqueue`` where
libgomp does not load; ``NUMBA_THREADING_LAYER`` (or
``NUMBA_THREADING_LAYER_PRIORITY``) in the environment overrides the choice.

GNU OpenMP is not fork-safe: numba terminates (SIGTERM) a child forked from
a process that has run a parallel kernel on it, at the child's first parallel
kernel. The joblib launcher's isolation fork (:mod:`experiments.isolation`)
happens in a worker that has run none, and runs the job in the worker instead
if it has (:func:`openmp_started`); any other fork after a kernel gets a
warning naming the fix (multiprocessing's ``spawn`` or ``forkserver`` start
method, or ``NUMBA_THREADING_LAYER=workqueue``).
"""

from __future__ import annotations

import os
import sys
import warnings

#: Numba's layers in the order the package tries them (see the module docstring).
PREFERRED_LAYERS = ("omp", "workqueue", "tbb")

_FORK_FIX = (
    "start processes with multiprocessing's 'spawn' or 'forkserver' method, "
    "or set NUMBA_THREADING_LAYER=workqueue before the first kernel runs"
)


def choose_threading_layer() -> None:
    """Prefer OpenMP, then workqueue, unless the environment names a layer.

    Must run before the first parallel kernel (``framework/__init__`` calls it);
    numba picks its layer once per process, at that kernel.
    """
    if "NUMBA_THREADING_LAYER" in os.environ or "NUMBA_THREADING_LAYER_PRIORITY" in os.environ:
        return  # the user's choice
    numba = sys.modules.get("numba")
    if numba is None:
        # Read by numba's config when it is imported (and by child processes).
        os.environ["NUMBA_THREADING_LAYER_PRIORITY"] = " ".join(PREFERRED_LAYERS)
    else:
        numba.config.THREADING_LAYER_PRIORITY = list(PREFERRED_LAYERS)


def openmp_started() -> bool:
    """Whether this process has run a parallel kernel on GNU OpenMP: a child
    forked from it now is terminated at its first parallel kernel."""
    numba = sys.modules.get("numba")
    if numba is None:
        return False
    try:
        layer = numba.threading_layer()
    except ValueError:  # no parallel kernel has run yet
        return False
    if layer != "omp":
        return False
    from numba.np.ufunc import omppool

    return getattr(omppool, "openmp_vendor", "GNU") == "GNU"


def _warn_before_fork() -> None:
    if sys._getframe(1).f_globals.get("__name__") == "subprocess":
        return  # Popen forks to exec another program (it runs this hook only for a preexec_fn)
    if openmp_started():
        warnings.warn(
            "forking after numba's GNU OpenMP threads started: the child is terminated at its first "
            f"parallel kernel; {_FORK_FIX}",
            RuntimeWarning,
            stacklevel=2,
        )


def warn_at_unsafe_forks() -> None:
    """Warn at every ``os.fork`` (multiprocessing's fork start method included)
    made after a parallel kernel ran on GNU OpenMP. A subprocess launch execs
    another program, which is safe, and is not warned about."""
    if hasattr(os, "register_at_fork"):
        os.register_at_fork(before=_warn_before_fork)
