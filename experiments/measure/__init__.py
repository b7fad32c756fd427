"""Outcome measurement: what a user of a result gets (metrics, the slicer), usable without the app.

* :mod:`.metrics` -- support by column casting, risky facets, Hausdorff after
  alignment, volumes, inverted elements, on plain arrays;
* :mod:`.slicer` -- PrusaSlicer's support filament (and ``supportless slice``);
* :mod:`.outcome` -- both applied to a Problem's result at ``x`` against a
  rest shape, in the split form result.json holds.

The app (``supportless run``) and the benchmarks import these modules; none
of them imports the app.
"""
