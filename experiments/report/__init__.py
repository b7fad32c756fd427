"""Comparison reports of runs and sweeps (``supportless report DIR [DIR ...]``): the package and its public API.

Reads every run directory under the given folders (single runs and Hydra
multirun sweeps alike: a run directory is one with ``.hydra/``, ``result.json``
or ``error.json``) and writes, into ``--out`` (default: the one DIR given, or
``./report``):

* ``report.csv``  -- one row per run: status, the swept parameters (from
  ``.hydra/overrides.yaml``), final objective and terms, outcome metrics, time;
* ``report.md``   -- the same tables in Markdown plus group summaries, with the
  plots as PNG files beside it;
* ``report.html`` -- a self-contained page (images embedded as data URIs,
  no script, no external resource).

Groups are runs that differ only in their seed: each gets the mean and sample
standard deviation of its objective, support reduction, distortion and time.
The leading outcome, first in every table, is the slicer's support reduction
where a slicer judged every run, else the column-cast proxy's. Configurations
are runs that differ only in their mesh and seed: each gets the median and range
of the leading outcome, and pairs of them their paired difference on the same
(mesh, seed) runs with a bootstrap interval and a one-line verdict (larger than
the noise or not; also ``report_configurations.csv`` and ``report_comparison.csv``).
A run that failed (an ``error.json``, or no ``result.json`` at all) is listed
with its error, never dropped.


The modules, one job each: :mod:`.load` reads run directories into rows,
:mod:`.tables` aggregates them (per-run table, groups over seeds, modes side by
side), :mod:`.compare` compares configurations, :mod:`.plots` draws the figures,
:mod:`.write` writes CSV, Markdown and HTML and holds the command line.
"""

from .compare import PairedDifference, paired_difference
from .load import OK_STATUSES, RunRow, find_runs, load_run
from .plots import pareto_front, plot_convergence, plot_mesh_bars, plot_pareto
from .tables import METRIC_COLUMNS, Group, summarise, table
from .write import Report, main, write_report

__all__ = [
    "OK_STATUSES",
    "METRIC_COLUMNS",
    "RunRow",
    "Group",
    "Report",
    "PairedDifference",
    "paired_difference",
    "find_runs",
    "load_run",
    "summarise",
    "table",
    "pareto_front",
    "plot_convergence",
    "plot_pareto",
    "plot_mesh_bars",
    "write_report",
    "main",
]
