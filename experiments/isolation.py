"""Sweep jobs: which launcher runs this job, and fork isolation for joblib's workers (a child that dies is a failed run)."""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import sys
from pathlib import Path
from typing import Any, Callable

from omegaconf import DictConfig

from supportless.experiments.record import RunRecord
from supportless.framework.errors import SupportlessError


def multirun() -> bool:
    """True inside a job of a Hydra sweep (multirun)."""
    from hydra.core.hydra_config import HydraConfig
    from hydra.types import RunMode

    try:
        return HydraConfig.get().mode == RunMode.MULTIRUN
    except ValueError:
        return False


def sweep_dir():
    """This sweep's folder (hydra.sweep.dir, a pathlib.Path) inside a job of a sweep; None otherwise."""
    from pathlib import Path

    from hydra.core.hydra_config import HydraConfig

    if not multirun():
        return None
    return Path(HydraConfig.get().sweep.dir).absolute()


def joblib_job() -> bool:
    """True for a job of a sweep run by the joblib launcher (in a loky worker)."""
    from hydra.core.hydra_config import HydraConfig

    try:
        return multirun() and "joblib" in str(HydraConfig.get().launcher.get("_target_", "")).lower()
    except ValueError:
        return False


def execute_in_child(execute: Callable[[DictConfig, Path], dict[str, Any]], cfg: DictConfig, out_dir: Path) -> dict[str, Any]:
    """``execute(cfg, out_dir)`` (:func:`experiments.run.execute`) in a forked child process; a child that dies is a failed run.

    joblib's loky pool cannot survive the death of a worker: a job killed by
    the out-of-memory killer or ``kill -9`` would abort the whole sweep and
    take the other running jobs with it. The worker therefore only waits here
    while a child does the work. A child ended by a signal leaves its
    best-so-far result.json (status ``running``) and checkpoint; the worker
    adds error.json and raises, so the launcher marks this job failed and the
    other jobs go on.

    A worker that has itself run a parallel kernel on GNU OpenMP cannot fork
    one that runs kernels (numba would terminate the child,
    :mod:`framework.plumbing.threads`): it then runs the job itself, with a warning.
    """
    import pickle

    from supportless.framework.plumbing.threads import openmp_started

    if openmp_started():
        # numba would terminate a child forked now at its first parallel kernel
        # (GNU OpenMP is not fork-safe): the job runs here, without the isolation.
        logging.getLogger("supportless").warning(
            "this sweep worker has run a parallel kernel on OpenMP, so its job cannot run in a forked "
            "child; it runs in the worker (set NUMBA_THREADING_LAYER=workqueue to keep the isolation)"
        )
        return execute(cfg, out_dir)
    read_end, write_end = os.pipe()
    pid = os.fork()
    if pid == 0:  # the child: run, send the outcome, leave without cleanup handlers
        os.close(read_end)
        try:
            try:
                outcome: tuple[str, Any] = ("ok", execute(cfg, out_dir))
            except BaseException as err:  # noqa: BLE001 - handed to the parent
                outcome = ("error", err)
            try:
                payload = pickle.dumps(outcome)
            except Exception:  # an exception that cannot be pickled: keep its text
                error = outcome[1]
                payload = pickle.dumps(("error", RuntimeError(f"{type(error).__name__}: {error}")))
            with os.fdopen(write_end, "wb") as stream:
                stream.write(payload)
        finally:
            for stream in (sys.stdout, sys.stderr):
                with contextlib.suppress(Exception):
                    stream.flush()
            os._exit(0)
    os.close(write_end)
    with os.fdopen(read_end, "rb") as stream:
        payload = stream.read()
    _, status = os.waitpid(pid, 0)
    code = os.waitstatus_to_exitcode(status)
    try:
        kind, value = pickle.loads(payload) if payload else (None, None)
    except Exception:  # a half-written outcome: the child died while sending it
        kind, value = None, None
    if kind == "ok":
        return value
    if kind == "error":
        raise value
    how = f"signal {signal.Signals(-code).name}" if code < 0 else f"exit status {code}"
    error = SupportlessError(
        f"the run's process ended with {how} before it finished (killed, or out of memory); "
        "result.json holds its best point so far",
        f"run it again; a pso run continues from its checkpoint with resume={out_dir}",
    )
    RunRecord(out_dir, cfg).write_error(error)
    raise error
