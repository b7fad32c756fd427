"""Resumable snapshots of a run: :class:`Checkpoint`, saved and loaded as pickles."""

from __future__ import annotations

import os
import pickle
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from supportless.framework.errors import ConfigError

from .termination import StallTracker, Termination

__all__ = ["CHECKPOINT_FORMAT", "Checkpoint", "save_checkpoint", "load_checkpoint"]


CHECKPOINT_FORMAT = 1


@dataclass(frozen=True)
class Checkpoint:
    """Everything needed to continue a run exactly where it was (picklable).

    ``optimizer`` / ``options`` identify the method; ``state`` is its own state
    (PSO: :class:`optimizers.pso.SwarmState`, including the generator state);
    the rest is the driver's progress at the end of iteration ``nit``.
    """

    optimizer: str
    options: dict[str, Any]
    lower: np.ndarray
    upper: np.ndarray
    seed: int
    state: Any
    nfev: int
    nit: int
    seconds: float
    best_x: np.ndarray | None
    best_fun: float
    best_terms: dict[str, float]
    stall: StallTracker
    termination: Termination | None = None
    best_violation: float = 0.0
    archive: Any = None
    format: int = CHECKPOINT_FORMAT


def save_checkpoint(checkpoint: Checkpoint, path: str | os.PathLike) -> Path:
    """Pickle ``checkpoint`` to ``path`` atomically (temporary file, then ``os.replace``).

    A crash while writing leaves the previous checkpoint intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as stream:
            pickle.dump(checkpoint, stream, protocol=pickle.HIGHEST_PROTOCOL)
        # No fsync: os.replace is atomic against a crash of this process (the case
        # that matters: Ctrl-C, a killed job); an fsync cost ~5 ms per checkpoint
        # on a busy disk, for protection against power loss only.
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | os.PathLike) -> Checkpoint:
    """Read a checkpoint written by :func:`save_checkpoint` (trusted files only: it is a pickle)."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"checkpoint {path} does not exist", "give the path of a checkpoint written by a run")
    with path.open("rb") as stream:
        checkpoint = pickle.load(stream)
    if not isinstance(checkpoint, Checkpoint) or checkpoint.format != CHECKPOINT_FORMAT:
        raise ConfigError(f"{path} is not a supportless checkpoint (format {CHECKPOINT_FORMAT})", "resume from a checkpoint of this version")
    return checkpoint
