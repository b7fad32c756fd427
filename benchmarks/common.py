"""Shared helpers for the benchmark scripts: machine description, tables, timing."""

from __future__ import annotations

import os
import platform
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# ../shared/meshes beside the repository; a worktree elsewhere names it by
# SUPPORTLESS_SHARED_MESHES.
SHARED_MESHES = Path(os.environ.get("SUPPORTLESS_SHARED_MESHES") or ROOT.parent / "shared" / "meshes")
BUNNY = SHARED_MESHES / "stanford-bunny.obj"


def machine() -> str:
    """One line: CPU model, cores, Python, numpy's BLAS threads."""
    cpu = platform.processor() or "unknown CPU"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    try:
        import numpy  # noqa: F401  (loads the BLAS that threadpoolctl reports)
        from threadpoolctl import threadpool_info

        seen = sorted({f"{i['internal_api']} {i.get('num_threads')} threads" for i in threadpool_info()})
        blas = ", ".join(seen)
    except Exception:  # threadpoolctl is optional
        blas = "BLAS threads unknown"
    return f"{cpu}, {os.cpu_count()} cores, Python {platform.python_version()}, {blas}"


def best_of(fn, repeat: int = 3) -> float:
    """Smallest wall time of ``repeat`` calls, seconds."""
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def table(header: list[str], rows: list[list]) -> str:
    def fmt(v):
        if isinstance(v, float):
            return f"{v:.3g}" if abs(v) < 1000 else f"{v:,.0f}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(fmt(v) for v in row) + " |" for row in rows]
    return "\n".join(lines)


def require_bunny() -> Path:
    if not BUNNY.exists():
        raise SystemExit(f"{BUNNY} is absent: the benchmarks need ../shared/meshes")
    return BUNNY
