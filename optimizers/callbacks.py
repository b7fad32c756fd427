"""Per-iteration callbacks: the :class:`Callback` protocol, :class:`HistoryWriter`, :class:`CheckpointWriter`."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Protocol, runtime_checkable

from .checkpoint import save_checkpoint
from .options import check_positive_int
from .result import IterationInfo, OptimizeResult, json_float

__all__ = ["Callback", "HistoryWriter", "CheckpointWriter"]


@runtime_checkable
class Callback(Protocol):
    """Called once per iteration; return True (or raise StopIteration) to stop.

    A callback may also define ``close(result)``, called once when the run ends
    (also after Ctrl-C or an error), e.g. to close a file.
    """

    def __call__(self, info: IterationInfo) -> bool | None: ...


class HistoryWriter:
    """Callback writing one JSON line of scalars per iteration, flushed each line.

    Each line: ``{"iteration", "nfev", "best", "mean", "seconds", "terms": {name: value at the best}}``
    (non-finite values as null). Positions are never written (history stays small).

    Parameters
    ----------
    path : str or PathLike
        The file, truncated when the run starts; parent folders are created.
    every : int
        Write every ``every``-th iteration (useful for nlopt, where an iteration is one evaluation).
    append : bool
        Append to an existing file instead of truncating it (to continue a resumed run's history).
    """

    def __init__(self, path: str | os.PathLike, every: int = 1, append: bool = False):
        check_positive_int("every", every, allow_none=False)
        self.path = Path(path)
        self.every = int(every)
        self.append = bool(append)
        self._stream = None

    def __call__(self, info: IterationInfo) -> None:
        if info.iteration % self.every:
            return None
        if self._stream is None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._stream = self.path.open("a" if self.append else "w", encoding="utf-8")
        record = {
            "iteration": info.iteration,
            "nfev": info.nfev,
            "best": json_float(info.best),
            "mean": json_float(info.mean),
            "seconds": round(info.seconds, 6),
            "terms": {name: json_float(v) for name, v in info.best_terms.items()},
        }
        self._stream.write(json.dumps(record) + "\n")
        self._stream.flush()
        return None

    def close(self, result: OptimizeResult | None = None) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None


class CheckpointWriter:
    """Callback saving a resumable :class:`Checkpoint` every ``every`` iterations and at the end.

    The final checkpoint (also after Ctrl-C) is the last completed iteration, so
    ``optimizer.minimize(..., resume=path)`` continues the run bit for bit.
    Optimizers without ``supports_resume`` provide no checkpoint; nothing is written.
    """

    def __init__(self, path: str | os.PathLike, every: int = 10):
        check_positive_int("every", every, allow_none=False)
        self.path = Path(path)
        self.every = int(every)

    def __call__(self, info: IterationInfo) -> None:
        if info.checkpoint is not None and info.iteration % self.every == 0:
            save_checkpoint(info.checkpoint, self.path)

    def close(self, result: OptimizeResult | None = None) -> None:
        if result is not None and result.checkpoint is not None:
            save_checkpoint(result.checkpoint, self.path)
