"""Progress of a run: a tqdm bar on a terminal, a log line every few seconds otherwise."""

from __future__ import annotations

import logging
import math
import sys

log = logging.getLogger("supportless")


class ProgressReporter:
    """Callback: a tqdm bar (iteration, best value, evaluations/s) on a terminal,
    a log line every few seconds otherwise, nothing when ``mode == "off"``."""

    def __init__(self, total: int, mode: str, log_seconds: float, label: str):
        if mode == "auto":
            mode = "bar" if sys.stderr.isatty() else "log"
        self.mode = mode
        self.total = total
        self.log_seconds = log_seconds
        self.label = label
        self._bar = None
        self._last_nfev = 0
        self._last_log = -math.inf
        if mode == "bar":
            from tqdm import tqdm

            self._bar = tqdm(total=total, unit="eval", desc=label, dynamic_ncols=True, file=sys.stderr, leave=True)

    def __call__(self, info) -> None:
        if self.mode == "off":
            return None
        if self._bar is not None:
            self._bar.update(info.nfev - self._last_nfev)
            self._bar.set_postfix(it=info.iteration, best=f"{info.best:.5g}", refresh=False)
        elif info.seconds - self._last_log >= self.log_seconds:
            self._last_log = info.seconds
            rate = info.nfev / info.seconds if info.seconds > 0 else float("nan")
            log.info(
                "%s: iteration %d, %d/%d evaluations, best %.6g, %.0f evaluations/s",
                self.label, info.iteration, info.nfev, self.total, info.best, rate,
            )
        self._last_nfev = info.nfev
        return None

    def close(self, result=None) -> None:
        if self._bar is not None:
            if result is not None:
                self._bar.update(max(0, result.nfev - self._last_nfev))
            self._bar.close()
            self._bar = None
        elif self.mode == "log" and result is not None:
            log.info("%s: %s after %d evaluations, best %.6g", self.label, result.status, result.nfev, result.fun)
