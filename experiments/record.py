"""The record of a run: result.json (also the best-so-far snapshots) and error.json, and clearing a reused folder.

Every file is written atomically (aside, then renamed).
"""

from __future__ import annotations

import math
import platform
import time
import traceback
from importlib import metadata
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from supportless.experiments.outputs import ERROR_JSON, RESULT_JSON, RUN_FILES, write_json
from supportless.framework.errors import SupportlessError
from supportless.optimizers.termination import Status

RESULT_FORMAT = 1
# The statuses the app writes besides an optimizer's (a finished run's status is its result's).
RUNNING = "running"
FAILED = "failed"
INTERRUPTED = str(Status.INTERRUPTED)
# result.json's outcome sections: result[METRICS_SECTION][before | after][name], likewise the slicer's.
METRICS_SECTION = "metrics"
SLICER_SECTION = "slicer"
VERSIONED_PACKAGES = (
    "supportless",
    "numpy",
    "scipy",
    "nlopt",
    "libigl",
    "trimesh",
    "pytetwild",
    "numba",
    "hydra-core",
    "omegaconf",
    "matplotlib",
)


def package_versions() -> dict[str, str | None]:
    versions: dict[str, str | None] = {"python": platform.python_version(), "platform": platform.platform()}
    for name in VERSIONED_PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return versions


def _hydra_overrides() -> list[str]:
    try:
        from hydra.core.hydra_config import HydraConfig

        return list(HydraConfig.get().overrides.task)
    except ValueError:
        return []


class RunRecord:
    """What result.json and error.json hold, built up as the run goes."""

    def __init__(self, out_dir: Path, cfg: DictConfig):
        self.out_dir = out_dir
        self.started = time.time()
        try:
            self.config = OmegaConf.to_container(cfg, resolve=True)
        except Exception:  # an unresolvable config is itself the error being recorded
            self.config = OmegaConf.to_container(cfg, resolve=False)
        self.overrides = _hydra_overrides()
        self.base: dict[str, Any] = {
            "format": RESULT_FORMAT,
            "overrides": self.overrides,
            "versions": package_versions(),
            "config": self.config,
        }

    def update(self, **fields: Any) -> None:
        self.base.update(fields)

    def write_partial(self, info) -> None:
        data = dict(self.base)
        data.update(
            status=RUNNING,
            message=f"best so far after {info.nfev} evaluations (the run is still going, or was killed)",
            success=False,
            x=np.asarray(info.best_x, float),
            evaluations=info.nfev,
            iterations=info.iteration,
            seconds=info.seconds,
        )
        data["objective"] = {**self.base.get("objective", {}), "after": info.best}
        data["terms"] = {**self.base.get("terms", {}), "after": dict(info.best_terms)}
        write_json(self.out_dir / RESULT_JSON, data)

    def write_result(self, **fields: Any) -> None:
        data = dict(self.base)
        data.update(fields)
        data["total_seconds"] = time.time() - self.started
        write_json(self.out_dir / RESULT_JSON, data)

    def write_error(self, error: BaseException) -> None:
        interrupted = isinstance(error, KeyboardInterrupt)
        data = {
            "format": RESULT_FORMAT,
            "status": INTERRUPTED if interrupted else FAILED,
            "error": "interrupted (Ctrl-C or SIGTERM)" if interrupted else " ".join(str(error).split()) or type(error).__name__,
            "type": type(error).__name__,
            "traceback": None if isinstance(error, (SupportlessError, KeyboardInterrupt)) else traceback.format_exc(),
            "seconds": time.time() - self.started,
            "overrides": self.overrides,
            "config": self.config,
            "versions": self.base.get("versions"),
        }
        write_json(self.out_dir / ERROR_JSON, data)


class Snapshot:
    """Callback: rewrite result.json with the best point so far, at most every few seconds."""

    def __init__(self, record: "RunRecord", every_seconds: float):
        self.record = record
        self.every_seconds = every_seconds
        self._last = -math.inf

    def __call__(self, info) -> None:
        if info.seconds - self._last < self.every_seconds:
            return None
        self._last = info.seconds
        self.record.write_partial(info)
        return None


def clear_previous_outputs(out_dir: Path) -> None:
    """Remove another run's files from a reused folder (a fixed hydra.run.dir, or two
    runs started within one second), so none of them passes for this run's."""
    for name in RUN_FILES:
        (out_dir / name).unlink(missing_ok=True)
