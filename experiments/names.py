"""The names the app, its report and the benchmarks share: modes, run statuses, run files, result sections.

Each is spelled here once; everything that writes or reads a run folder
imports it from here.
"""

from __future__ import annotations

import enum

from supportless.optimizers.base import Status


class Mode(str, enum.Enum):
    """What a run changes: deform the shape (the method), only turn it to its
    best orientation (the Tweaker-style baseline), or orient then deform."""

    deform = "deform"
    orient = "orient"
    orient_deform = "orient_deform"

    @property
    def orients(self) -> bool:
        """True when the mode searches an orientation first."""
        return self is not Mode.deform

    @property
    def deforms(self) -> bool:
        """True when the mode optimises a deformation."""
        return self is not Mode.orient


#: Statuses of a run that finished (every optimizer Status that is a success),
#: and the ones the app adds for a run that is still going or did not finish.
OK_STATUSES = frozenset(str(s) for s in Status if s.success)
RUNNING = "running"
FAILED = "failed"
INTERRUPTED = str(Status.INTERRUPTED)

# The files of a run folder (experiments/run.py's docstring says what each holds).
RESULT_FILE = "result.json"
ERROR_FILE = "error.json"
HISTORY_FILE = "history.jsonl"
CHECKPOINT_FILE = "checkpoint.pkl"
HANDLES_FILE = "handles.json"
REST_MESH = "rest.stl"
DEFORMED_STL = "deformed.stl"
DEFORMED_OBJ = "deformed.obj"
BEFORE_PNG = "before.png"
AFTER_PNG = "after.png"
CONVERGENCE_PNG = "convergence.png"
MESH_FILES = (REST_MESH, DEFORMED_STL, DEFORMED_OBJ)
PICTURES = (BEFORE_PNG, AFTER_PNG, CONVERGENCE_PNG)
RUN_FILES = (RESULT_FILE, ERROR_FILE, HISTORY_FILE, CHECKPOINT_FILE, HANDLES_FILE, *MESH_FILES, *PICTURES)

# result.json's outcome sections: result[METRICS][BEFORE | AFTER][name], likewise result[SLICER].
METRICS = "metrics"
SLICER = "slicer"
BEFORE = "before"
AFTER = "after"
#: The prefix of a rest-shape value in the flat dict of experiments.measure.outcome_metrics.
REST_PREFIX = "rest_"
