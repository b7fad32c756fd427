"""supportless core: mesh -> solid -> handles -> weights -> skinning -> energies -> problem."""

from .plumbing import threads as _threads

# Before any parallel kernel runs: OpenMP where it loads, else workqueue (see
# framework/plumbing/threads.py for why, and for what a fork after a kernel costs).
_threads.choose_threading_layer()
_threads.warn_at_unsafe_forks()

from .errors import ConfigError, HandleError, MeshError, SupportlessError
from .registry import ENERGIES, OPTIMIZERS, Registry

__all__ = [
    "ENERGIES",
    "OPTIMIZERS",
    "Registry",
    "SupportlessError",
    "MeshError",
    "HandleError",
    "ConfigError",
]
