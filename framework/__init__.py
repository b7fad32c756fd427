"""supportless core: mesh -> solid -> handles -> weights -> skinning -> energies -> problem."""

import os as _os
import sys as _sys

# Numba's default TBB threading layer can spin forever in tbb::finalize at
# interpreter exit (seen here), and GNU OpenMP is not fork-safe (the joblib
# launcher forks each job). The workqueue layer is fork-safe and as fast for
# our kernels; it is not for concurrent parallel calls from several threads,
# which this package never makes. Chosen before any parallel kernel runs.
if "numba" in _sys.modules:
    _sys.modules["numba"].config.THREADING_LAYER = _os.environ.get("NUMBA_THREADING_LAYER", "workqueue")
else:
    _os.environ.setdefault("NUMBA_THREADING_LAYER", "workqueue")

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
