"""Atomic file writes, the one writer every output goes through: a reader never sees a half-written file.

Each write goes to a temporary file beside the target, is flushed to disk
(unless the caller opts out, see ``durable``), gets the permissions an ordinary
``open()`` would give (0666 less the umask; mkstemp's are 0600) and is renamed
over the target.
"""

from __future__ import annotations

import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator


@contextmanager
def atomic_path(path, *, durable: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it over ``path`` on success.

    ``durable=False`` skips the fsync: the rename is still atomic against a crash
    of this process (Ctrl-C, a killed job), only not against a power loss. For
    files rewritten many times a run (checkpoints), where an fsync costs ~5 ms
    each on a busy disk.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp" + path.suffix, dir=path.parent)
    os.close(fd)
    try:
        yield Path(tmp)
        # On disk before the rename: after a crash the name holds the old or the new file, never a truncated one.
        if durable:
            with open(tmp, "rb+") as written:
                os.fsync(written.fileno())
        # mkstemp makes the file 0600; give it the permissions open() would (0666 less the umask),
        # so that colleagues on a shared file system can read results and reports.
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)


def _read_umask() -> int:
    mask = os.umask(0)  # the only portable way to read it is to set it, so once, at import
    os.umask(mask)
    return mask


_UMASK = _read_umask()


def atomic_write_text(path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def atomic_write_bytes(path, data: bytes, *, durable: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (``durable``: see :func:`atomic_path`)."""
    with atomic_path(path, durable=durable) as tmp:
        tmp.write_bytes(data)
