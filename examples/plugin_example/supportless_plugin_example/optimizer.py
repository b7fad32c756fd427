"""``random_search``: uniform random sampling of the box, as an ask/tell optimizer.

A baseline every optimizer should beat. It shows the three methods a
population method implements; the shared driver (optimizers.optimizer / optimizers.run) counts the
budget, keeps the best point, runs callbacks, checkpoints and handles Ctrl-C.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from supportless.framework.errors import ConfigError
from supportless.optimizers.bounds import Bounds
from supportless.optimizers.optimizer import AskTellOptimizer
from supportless.optimizers.options import build_options


@dataclass(frozen=True)
class RandomSearchOptions:
    """batch_size: points drawn and evaluated per iteration."""

    batch_size: int = 32

    def __post_init__(self):
        if isinstance(self.batch_size, bool) or not isinstance(self.batch_size, int) or self.batch_size < 1:
            raise ConfigError(f"batch_size must be an integer >= 1, got {self.batch_size!r}", "set batch_size >= 1")


class SearchState(NamedTuple):
    """Explicit, picklable state: the batch to evaluate next and the generator after drawing it."""

    points: np.ndarray  # (batch_size, k)
    rng_state: dict
    iteration: int


class RandomSearch(AskTellOptimizer):
    """Uniform random search over the box (entry point ``random_search``)."""

    registry_name = "random_search"
    is_global = True

    def __init__(self, **options):
        self.options = build_options(RandomSearchOptions, self.registry_name, options)

    def _draw(self, bounds: Bounds, rng_state: dict) -> tuple[np.ndarray, dict]:
        rng = np.random.Generator(np.random.PCG64())
        rng.bit_generator.state = rng_state
        points = rng.uniform(bounds.lower, bounds.upper, (self.options.batch_size, bounds.dim))
        return points, rng.bit_generator.state

    def init_state(self, bounds: Bounds, seed: int) -> SearchState:
        points, rng_state = self._draw(bounds, np.random.PCG64(seed).state)
        points[0] = bounds.rest_point()  # never worse than not deforming at all
        return SearchState(points, rng_state, 0)

    def ask(self, state: SearchState) -> np.ndarray:
        return state.points

    def tell(self, state: SearchState, values: np.ndarray, bounds: Bounds, progress: float) -> SearchState:
        # The driver keeps the best point; random search has nothing to learn.
        points, rng_state = self._draw(bounds, state.rng_state)
        return SearchState(points, rng_state, state.iteration + 1)
