"""Resumable snapshots of a run: :class:`Checkpoint`, saved and loaded as pickles."""

from __future__ import annotations

import os
import pickle
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from supportless.framework.plumbing.atomic import atomic_write_bytes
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
    """Pickle ``checkpoint`` to ``path`` atomically (:mod:`framework.plumbing.atomic`).

    A crash while writing leaves the previous checkpoint intact.
    """
    path = Path(path)
    # Not durable (no fsync): checkpoints are rewritten every few iterations, and the
    # rename alone is atomic against what matters here (Ctrl-C, a killed job).
    atomic_write_bytes(path, pickle.dumps(checkpoint, protocol=pickle.HIGHEST_PROTOCOL), durable=False)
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
