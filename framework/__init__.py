"""supportless core: mesh -> solid -> handles -> weights -> skinning -> energies -> problem."""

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
