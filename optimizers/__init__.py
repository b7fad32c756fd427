"""Built-in optimizers; importing this package registers them in ``framework.registry.OPTIMIZERS``.

Public API: :func:`minimize`, :class:`Termination`, :class:`OptimizeResult`,
:class:`IterationInfo`, the callbacks :class:`HistoryWriter` and
:class:`CheckpointWriter`, checkpoints, and the optimizers ``"pso"``
(:class:`ParticleSwarm`) and ``"nlopt"`` (:class:`NloptOptimizer`).
"""

from .archive import Archive
from .bounds import Bounds
from .callbacks import Callback, CheckpointWriter, HistoryWriter
from .checkpoint import Checkpoint, load_checkpoint, save_checkpoint
from .objective import CountingObjective
from .optimizer import AskTellOptimizer, Optimizer, minimize, resume
from .result import IterationInfo, OptimizeResult
from .termination import DEFAULT_TERMINATION, Status, Termination
from .nlopt_adapter import ALGORITHMS as NLOPT_ALGORITHMS
from .nlopt_adapter import NloptOptimizer
from .pso import ParticleSwarm, SwarmState

__all__ = [
    "DEFAULT_TERMINATION",
    "Archive",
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
