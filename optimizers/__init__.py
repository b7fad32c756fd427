"""Built-in optimizers; importing this package registers them in ``framework.registry.OPTIMIZERS``.

Public API: :func:`minimize`, :class:`Termination`, :class:`OptimizeResult`,
:class:`IterationInfo`, the callbacks :class:`HistoryWriter` and
:class:`CheckpointWriter`, checkpoints, and the optimizers ``"pso"``
(:class:`ParticleSwarm`) and ``"nlopt"`` (:class:`NloptOptimizer`).
"""

from .base import (
    DEFAULT_TERMINATION,
    AskTellOptimizer,
    Bounds,
    Callback,
    Checkpoint,
    CheckpointWriter,
    CountingObjective,
    HistoryWriter,
    IterationInfo,
    OptimizeResult,
    Optimizer,
    Status,
    Termination,
    load_checkpoint,
    minimize,
    resume,
    save_checkpoint,
)
from .nlopt_adapter import ALGORITHMS as NLOPT_ALGORITHMS
from .nlopt_adapter import NloptOptimizer
from .pso import ParticleSwarm, SwarmState

__all__ = [
    "DEFAULT_TERMINATION",
    "AskTellOptimizer",
    "Bounds",
    "Callback",
    "Checkpoint",
    "CheckpointWriter",
    "CountingObjective",
    "HistoryWriter",
    "IterationInfo",
    "NLOPT_ALGORITHMS",
    "NloptOptimizer",
    "OptimizeResult",
    "Optimizer",
    "ParticleSwarm",
    "Status",
    "SwarmState",
    "Termination",
    "load_checkpoint",
    "minimize",
    "resume",
    "save_checkpoint",
]
