"""Reading run directories into report rows: finding runs, their result, error, overrides and history."""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

from supportless.experiments.outputs import ERROR_JSON, HISTORY_JSONL, RESULT_JSON
from supportless.experiments.schema import Mode
from supportless.framework.errors import ConfigError
from supportless.optimizers import Status

__all__ = ["OK_STATUSES", "RunRow", "find_runs", "load_run"]

#: The statuses of a run that finished (its result counts): every optimizer
#: :class:`~supportless.optimizers.Status` but those of a run cut short.
OK_STATUSES = frozenset(status.value for status in Status if status.success)


@dataclass
class RunRow:
    """One run directory as the report sees it."""

    path: Path
    status: str
    error: str | None
    overrides: dict[str, str]
    result: dict[str, Any] | None
    history: list[dict] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.status in OK_STATUSES

    def get(self, *keys: str) -> Any:
        value: Any = self.result
        for key in keys:
            if not isinstance(value, dict):
                return None
            value = value.get(key)
        return value

    def number(self, *keys: str) -> float:
        value = self.get(*keys)
        return float(value) if isinstance(value, (int, float)) and not isinstance(value, bool) else math.nan

    @property
    def mesh(self) -> str:
        return str(self.get("mesh", "name") or _config(self, "mesh", "name") or _config(self, "mesh", "spec") or "?")

    @property
    def optimizer(self) -> str:
        return str(self.get("optimizer", "label") or _config(self, "optimizer", "label") or _config(self, "optimizer", "name") or "?")

    @property
    def energy(self) -> str:
        return str(self.get("energy", "label") or _config(self, "energy", "label") or "?")

    @property
    def mode(self) -> str:
        return str(self.get("mode") or _config(self, "mode") or Mode.deform.value)

    @property
    def seed(self) -> Any:
        seed = self.get("seed")
        return seed if seed is not None else _config(self, "seed")


def _config(row: RunRow, *keys: str) -> Any:
    value: Any = (row.result or {}).get("config")
    for key in keys:
        if not isinstance(value, dict):
            return None
        value = value.get(key)
    return value


def _is_run_dir(path: Path) -> bool:
    return (path / ".hydra").is_dir() or (path / RESULT_JSON).is_file() or (path / ERROR_JSON).is_file()


def find_runs(directories: Iterable[str | Path]) -> list[Path]:
    """Every run directory under the given folders, sorted (a sweep's jobs by number)."""
    found: list[Path] = []
    for directory in directories:
        root = Path(directory)
        if not root.exists():
            raise ConfigError(f"report folder {root} does not exist", "give the output folder of a run or a sweep")
        if _is_run_dir(root):
            found.append(root)
            continue
        for current, subdirs, _files in os.walk(root):
            here = Path(current)
            if _is_run_dir(here):
                found.append(here)
                subdirs[:] = []  # runs are not nested
                continue
            subdirs[:] = [d for d in subdirs if not d.startswith(".")]
    unique = sorted(set(p.resolve() for p in found), key=_natural_key)
    return unique


def _natural_key(path: Path):
    return [int(part) if part.isdigit() else part for part in path.parts]


def _read_overrides(path: Path) -> dict[str, str]:
    file = path / ".hydra" / "overrides.yaml"
    if not file.is_file():
        return {}
    from omegaconf import OmegaConf

    try:
        items = OmegaConf.to_container(OmegaConf.load(file))
    except Exception:
        return {}
    overrides: dict[str, str] = {}
    for item in items or []:
        key, _, value = str(item).partition("=")
        overrides[key.lstrip("+~")] = value
    return overrides


def _read_json(path: Path) -> dict | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
        return data if isinstance(data, dict) else None
    except (OSError, json.JSONDecodeError):
        return None


def _mtime(path: Path) -> float:
    try:
        return path.stat().st_mtime
    except OSError:
        return float("-inf")


def load_run(path: Path) -> RunRow:
    """Read one run directory; a failure becomes a row with status "failed" and its error."""
    from supportless.experiments.render import read_history

    result = _read_json(path / RESULT_JSON)
    error = _read_json(path / ERROR_JSON)
    overrides = _read_overrides(path)
    if result is not None and error is not None and _mtime(path / RESULT_JSON) > _mtime(path / ERROR_JSON):
        # A folder reused by a run that succeeded after one that failed (runs since the
        # change clear the folder first; older ones did not).
        error = None
    if error is not None:
        status = "interrupted" if error.get("status") == "interrupted" and result is not None else "failed"
        message = str(error.get("error") or error.get("type") or "unknown error")
        if result is None:
            result = {"config": error.get("config")}
    elif result is None:
        status = "failed"
        message = "no result.json: the run crashed or was killed before it started optimising"
    elif result.get("status") == "running":
        status = "failed"
        message = "killed while running (result.json holds the best point so far)"
    else:
        status = str(result.get("status", "unknown"))
        message = None if status in OK_STATUSES else str(result.get("message") or status)
    return RunRow(path, status, message, overrides, result, read_history(path / HISTORY_JSONL))
