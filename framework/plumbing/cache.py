"""On-disk cache of expensive preprocessing (volume mesh, weights).

It is also what makes runs of a file mesh repeatable: fTetWild returns a
slightly different volume mesh on every call, so the first one is kept.

Entries are ``.npz`` files named by a SHA-256 of the inputs and parameters.
Writes are atomic (temporary file + rename) and guarded by a per-entry file
lock, so concurrent runs of a sweep compute an entry once and never see a
partial file. A corrupt entry is recomputed with a warning.

Location: ``$SUPPORTLESS_CACHE_DIR`` if set, else the user's cache directory
(``platformdirs.user_cache_dir("supportless")``); a config can pass another.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import warnings
from pathlib import Path
from typing import Callable

import numpy as np

from .atomic import atomic_path

log = logging.getLogger(__name__)

#: Bump when the meaning of cached arrays changes.
CACHE_FORMAT = 1


def default_cache_dir() -> Path:
    env = os.environ.get("SUPPORTLESS_CACHE_DIR")
    if env:
        return Path(env).expanduser()
    import platformdirs

    return Path(platformdirs.user_cache_dir("supportless"))


def digest(*parts) -> str:
    """Stable hash of arrays, numbers, strings and (nested) dicts/lists."""
    h = hashlib.sha256(f"supportless-cache-{CACHE_FORMAT}".encode())
    for part in parts:
        _feed(h, part)
    return h.hexdigest()[:32]


def _feed(h, part) -> None:
    if isinstance(part, np.ndarray):
        arr = np.ascontiguousarray(part)
        h.update(f"nd{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    elif isinstance(part, (list, tuple)):
        h.update(f"seq{len(part)}".encode())
        for p in part:
            _feed(h, p)
    elif isinstance(part, dict):
        _feed(h, sorted(part.items(), key=lambda kv: str(kv[0])))
    else:
        h.update(json.dumps(part, sort_keys=True, default=str).encode())


class Cache:
    """A directory of cached array bundles; ``enabled=False`` computes always.

    ``hits`` and ``misses`` count lookups, so tests can observe a hit
    without timing anything.
    """

    def __init__(self, directory: str | Path | None = None, *, enabled: bool = True):
        self.directory = Path(directory).expanduser() if directory else default_cache_dir()
        self.enabled = enabled
        self.hits = 0
        self.misses = 0

    def path(self, kind: str, key: str) -> Path:
        return self.directory / f"{kind}-{key}.npz"

    def get_or_compute(self, kind: str, key: str, compute: Callable[[], dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        """The arrays stored under (kind, key), computing and storing them on a miss."""
        if not self.enabled:
            self.misses += 1
            return compute()
        from filelock import FileLock

        path = self.path(kind, key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
        except OSError as err:
            warnings.warn(f"cache directory {path.parent} is not writable ({err}); computing without cache")
            self.misses += 1
            return compute()
        # The lock makes a concurrent job wait for the first one's result
        # instead of computing the same entry twice.
        with FileLock(str(path) + ".lock"):
            found = self._read(path)
            if found is not None:
                self.hits += 1
                log.info("cache hit: %s", path.name)
                return found
            self.misses += 1
            arrays = compute()
            self._write(path, arrays)
            return arrays

    def lookup(self, kind: str, key: str) -> dict[str, np.ndarray] | None:
        """The arrays stored under (kind, key), or None (also when disabled or corrupt)."""
        found = self._read(self.path(kind, key)) if self.enabled else None
        if found is None:
            self.misses += 1
        else:
            self.hits += 1
            # Debug, not info: a judge looks up a dozen slices a run.
            log.debug("cache hit: %s", self.path(kind, key).name)
        return found

    def store(self, kind: str, key: str, arrays: dict[str, np.ndarray]) -> None:
        """Replace the entry (kind, key) with ``arrays`` (nothing when disabled or unwritable)."""
        if not self.enabled:
            return
        from filelock import FileLock

        path = self.path(kind, key)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            with FileLock(str(path) + ".lock"):
                self._write(path, arrays)
        except OSError as err:
            warnings.warn(f"cache entry {path.name} could not be written ({err}); it is computed again next time")

    @staticmethod
    def _write(path: Path, arrays: dict[str, np.ndarray]) -> None:
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)

    @staticmethod
    def _read(path: Path) -> dict[str, np.ndarray] | None:
        if not path.exists():
            return None
        try:
            with np.load(path, allow_pickle=False) as data:
                return {k: data[k] for k in data.files}
        except Exception as err:  # any unreadable file is treated as corrupt
            warnings.warn(f"cache entry {path.name} is corrupt ({err.__class__.__name__}); recomputing it")
            try:
                path.unlink()
            except OSError:
                pass
            return None
