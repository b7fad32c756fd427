"""Configurations compared: each one's median and range of the leading outcome, and pairs of
them by their paired difference on the same (mesh, seed) runs with a bootstrap interval.

A configuration is what a sweep varies apart from the mesh and the seed (the swept
overrides without those two): the mesh and the seed are the pairing keys, so that
configuration A is compared with B on the very runs where both met the same part with
the same seed. Differences between meshes are much larger than between optimizers, so
unpaired spreads would hide most real differences; pairing removes them.

The noise of a difference is its percentile bootstrap interval over the matched pairs:
the mean of the pairs' differences recomputed on resamples of the pairs drawn with
replacement (a fixed RNG seed, so the same runs always give the same report). A
difference is larger than the noise when its interval leaves out zero.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from .load import RunRow
from .tables import SUMMARY_HEADINGS, SUMMARY_SOURCES, Group, group_label, percent, swept_keys

__all__ = [
    "LARGER_THAN_NOISE",
    "INSIDE_NOISE",
    "TOO_FEW_PAIRS",
    "PairedDifference",
    "paired_difference",
    "Configuration",
    "configurations",
    "Comparison",
    "compare",
    "verdict_line",
    "configurations_table",
    "comparison_table",
    "comparison_caption",
]

#: The overrides that pair runs rather than tell configurations apart.
PAIRING_KEYS = ("seed", "mesh")
#: Up to this many configurations every pair is compared; beyond it each against the best
#: only (ten configurations would give 45 lines nobody reads).
ALL_PAIRS_UP_TO = 6
RESAMPLES = 2000
LEVEL = 0.95
BOOTSTRAP_SEED = 0

LARGER_THAN_NOISE = "larger than the noise"
INSIDE_NOISE = "inside the noise, no difference shown"
TOO_FEW_PAIRS = "too few matched pairs to tell (2 needed)"


@dataclass(frozen=True)
class PairedDifference:
    """The paired difference first - second over matched pairs (fractions, like the runs').

    ``low`` and ``high`` bound the percentile bootstrap interval of the mean difference at
    ``level``; NaN with fewer than two pairs (one pair has no spread to resample).
    """

    n: int
    mean: float
    median: float
    low: float
    high: float
    level: float = LEVEL
    resamples: int = RESAMPLES
    seed: int = BOOTSTRAP_SEED

    @property
    def enough(self) -> bool:
        return self.n >= 2 and math.isfinite(self.low) and math.isfinite(self.high)

    @property
    def inside_noise(self) -> bool:
        """The interval holds zero (False too when there are too few pairs to tell)."""
        return self.enough and self.low <= 0.0 <= self.high

    @property
    def larger_than_noise(self) -> bool:
        return self.enough and not self.low <= 0.0 <= self.high

    @property
    def verdict(self) -> str:
        if not self.enough:
            return TOO_FEW_PAIRS
        return INSIDE_NOISE if self.inside_noise else LARGER_THAN_NOISE


def paired_difference(
    first: Sequence[float], second: Sequence[float], resamples: int = RESAMPLES, seed: int = BOOTSTRAP_SEED, level: float = LEVEL
) -> PairedDifference:
    """The difference ``first[i] - second[i]`` over the pairs where both are finite: its mean,
    median and the percentile bootstrap interval of its mean.

    Parameters
    ----------
    first, second : (n,) values of the same pairs, in the same order (NaN: that run is missing)
    resamples : bootstrap resamples of the pairs (each draws n pairs with replacement)
    seed : the resampling RNG's seed (fixed: the same values give the same interval)
    level : the interval's coverage, e.g. 0.95 for the 2.5 and 97.5 percentiles
    """
    first, second = np.asarray(first, dtype=float), np.asarray(second, dtype=float)
    if first.shape != second.shape or first.ndim != 1:
        raise ValueError(f"paired values must be two sequences of the same length, not {first.shape} and {second.shape}")
    matched = np.isfinite(first) & np.isfinite(second)
    differences = first[matched] - second[matched]
    n = int(differences.size)
    if n == 0:
        return PairedDifference(0, math.nan, math.nan, math.nan, math.nan, level, resamples, seed)
    mean, median = float(differences.mean()), float(np.median(differences))
    if n < 2:
        return PairedDifference(n, mean, median, math.nan, math.nan, level, resamples, seed)
    rng = np.random.default_rng(seed)
    means = differences[rng.integers(0, n, size=(resamples, n))].mean(axis=1)
    low, high = np.quantile(means, [(1.0 - level) / 2.0, (1.0 + level) / 2.0])
    return PairedDifference(n, mean, median, float(low), float(high), level, resamples, seed)


def configuration_label(row: RunRow, keys: Sequence[str]) -> str:
    """Runs differing only in their mesh and seed (the pairing keys) share a label."""
    return group_label(row, keys, ignored=PAIRING_KEYS)


@dataclass
class Configuration(Group):
    """The runs of one configuration, over meshes and seeds."""

    def outcomes(self, column: str) -> dict[tuple[str, str], float]:
        """``{(mesh, seed): value}`` of a summary column over the finished runs with a value;
        a pair met twice (the same run given in two folders) keeps its first run."""
        found: dict[tuple[str, str], float] = {}
        for row in self.ok_rows:
            value = row.number(*SUMMARY_SOURCES[column])
            if math.isfinite(value):
                found.setdefault((row.mesh, str(row.seed)), value)
        return found


def configurations(rows: Sequence[RunRow]) -> list[Configuration]:
    """The runs grouped by configuration (:func:`configuration_label`), in first-seen order."""
    keys = swept_keys(rows)
    found: dict[str, Configuration] = {}
    for row in rows:
        label = configuration_label(row, keys)
        found.setdefault(label, Configuration(label, [])).rows.append(row)
    return list(found.values())


@dataclass(frozen=True)
class Comparison:
    """Two configurations on their matched pairs: ``first`` is the one with less support
    (the larger reduction) where that is known, and ``difference`` is first - second."""

    first: str
    second: str
    difference: PairedDifference

    @property
    def line(self) -> str:
        return verdict_line(self.first, self.second, self.difference)


def _points(fraction: float) -> str:
    """A difference of reductions in percentage points, e.g. "12.3"; small ones keep two figures."""
    value = 100.0 * fraction + 0.0  # (no "-0.0")
    return f"{value:.2g}" if 0 < abs(value) < 0.05 else f"{value:.1f}"


def verdict_line(first: str, second: str, difference: PairedDifference) -> str:
    """The comparison in one plain sentence, e.g. "A needs 12.3 points less support than B on
    the same 6 mesh/seed pairs (95 % interval 8.1 to 16.0): larger than the noise"."""
    d, n = difference, difference.n
    if n == 0:
        return f"{first} and {second} share no mesh/seed pair: nothing to compare."
    if not d.enough:
        return f"{first} and {second} share only {n} mesh/seed pair: too few to compare (2 needed)."
    level = f"{100 * d.level:g} %"
    pairs = f"on the same {n} mesh/seed pairs"
    if d.mean > 0:
        claim, low, high = f"{first} needs {_points(d.mean)} points less support than {second} {pairs}", d.low, d.high
    elif d.mean < 0:  # the interval of how much more: the negated one
        claim, low, high = f"{first} needs {_points(-d.mean)} points more support than {second} {pairs}", -d.high, -d.low
    else:
        claim, low, high = f"{first} and {second} need the same support {pairs}", d.low, d.high
    return f"{claim} ({level} interval {_points(low)} to {_points(high)}): {d.verdict}"


def _pair(a: Configuration, b: Configuration, column: str) -> Comparison:
    """``a`` against ``b`` on the pairs both have, the better first (the larger mean reduction)."""
    mine, theirs = a.outcomes(column), b.outcomes(column)
    shared = [key for key in mine if key in theirs]
    difference = paired_difference([mine[k] for k in shared], [theirs[k] for k in shared])
    if difference.mean < 0:
        return Comparison(b.label, a.label, paired_difference([theirs[k] for k in shared], [mine[k] for k in shared]))
    return Comparison(a.label, b.label, difference)


def _median(configuration: Configuration, column: str) -> float:
    values = list(configuration.outcomes(column).values())
    return float(np.median(values)) if values else math.nan


def compare(found: Sequence[Configuration], column: str) -> list[Comparison]:
    """The pairs of configurations with a value, each on its matched (mesh, seed) pairs:
    every pair up to :data:`ALL_PAIRS_UP_TO` configurations, else each against the best
    (the largest median). Empty with fewer than two configurations to compare."""
    measured = [c for c in found if c.outcomes(column)]
    if len(measured) < 2:
        return []
    if len(measured) <= ALL_PAIRS_UP_TO:
        pairs = list(itertools.combinations(measured, 2))
    else:
        best = max(measured, key=lambda c: _median(c, column))
        pairs = [(best, c) for c in measured if c is not best]
    return [_pair(a, b, column) for a, b in pairs]


def configurations_table(found: Sequence[Configuration], column: str) -> tuple[list[str], list[list[str]]]:
    """One line per configuration: its runs, meshes and the leading outcome's median and range (min .. max)."""
    header = ["configuration", "runs", "failed", "meshes", f"{SUMMARY_HEADINGS[column]}: median", "min .. max"]
    body = []
    for c in found:
        values = np.array(list(c.outcomes(column).values()), float)
        spread = "–" if values.size == 0 else f"{percent(float(values.min()))} .. {percent(float(values.max()))}"
        median = percent(float(np.median(values))) if values.size else "–"
        meshes = len({r.mesh for r in c.ok_rows})
        body.append([c.label, str(len(c.ok_rows)), str(len(c.rows) - len(c.ok_rows)), str(meshes), median, spread])
    return header, body


def configurations_csv(found: Sequence[Configuration], column: str) -> tuple[list[str], list[list[Any]]]:
    """The configurations' figures as plain numbers (fractions; NaN where unknown): median, quartiles and range."""
    header = ["configuration", "quantity", "runs", "failed", "meshes", "values", "median", "q1", "q3", "min", "max"]
    body: list[list[Any]] = []
    for c in found:
        values = np.array(list(c.outcomes(column).values()), float)
        figures = [math.nan] * 5 if values.size == 0 else [
            float(np.median(values)), float(np.quantile(values, 0.25)), float(np.quantile(values, 0.75)), float(values.min()), float(values.max()),
        ]
        body.append([c.label, column, len(c.ok_rows), len(c.rows) - len(c.ok_rows), len({r.mesh for r in c.ok_rows}), int(values.size), *figures])
    return header, body


def comparison_table(comparisons: Sequence[Comparison]) -> tuple[list[str], list[list[str]]]:
    """One line per pair: the mean and median paired difference in points, the interval and the verdict."""
    header = ["first", "second", "pairs", "mean difference (points)", "median difference (points)", "interval (points)", "verdict"]
    body = []
    for c in comparisons:
        d = c.difference
        mean, median = (_points(d.mean), _points(d.median)) if d.n else ("–", "–")
        interval = f"{_points(d.low)} to {_points(d.high)}" if d.enough else "–"
        body.append([c.first, c.second, str(d.n), mean, median, interval, d.verdict])
    return header, body


def comparison_csv(comparisons: Sequence[Comparison], column: str) -> tuple[list[str], list[list[Any]]]:
    """The comparisons as plain numbers (differences as fractions; NaN where unknown)."""
    header = ["first", "second", "quantity", "pairs", "mean_difference", "median_difference", "interval_low", "interval_high",
              "level", "resamples", "seed", "larger_than_noise", "verdict"]
    body = [
        [c.first, c.second, column, c.difference.n, c.difference.mean, c.difference.median, c.difference.low, c.difference.high,
         c.difference.level, c.difference.resamples, c.difference.seed, c.difference.larger_than_noise, c.line]
        for c in comparisons
    ]
    return header, body


def comparison_caption(found: Sequence[Configuration], column: str) -> str:
    """What the comparison compares, how, and which configurations it leaves out."""
    measured = [c for c in found if c.outcomes(column)]
    which = "every pair" if len(measured) <= ALL_PAIRS_UP_TO else f"each against the best (largest median; more than {ALL_PAIRS_UP_TO} configurations)"
    text = (
        f"{SUMMARY_HEADINGS[column][0].upper() + SUMMARY_HEADINGS[column][1:]}, the report's leading outcome: {which} of the "
        "configurations, on the runs where both met the same mesh with the same seed (matched pairs only). The difference is "
        "the mean over those pairs of the first's reduction minus the second's, in percentage points of each mesh's rest "
        f"support (positive: the first needs less support); its interval is a {100 * LEVEL:g} % percentile bootstrap over the "
        f"pairs ({RESAMPLES} resamples, seed {BOOTSTRAP_SEED}). A difference whose interval leaves out zero is larger than the noise."
    )
    left_out = [c.label for c in found if not c.outcomes(column)]
    if left_out:
        text += " Not compared (no finished run with a value): " + "; ".join(left_out) + "."
    return text
