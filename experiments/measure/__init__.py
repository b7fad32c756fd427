"""Outcome measurement: what a user of a result gets (metrics, the slicer), usable without the app.

* :mod:`.support` -- support by column casting and risky facets, on plain arrays;
* :mod:`.distortion` -- Hausdorff after alignment, volumes, inverted elements;
* :mod:`.metrics` -- all of them at once (:func:`.metrics.outcome_metrics`);
* :mod:`.slicer` -- PrusaSlicer's support filament; :mod:`.slice_command` is ``supportless slice``;
* :mod:`.outcome` -- both applied to a Problem's result at ``x`` against a
  rest shape, in the split form result.json holds.

The app (``supportless run``) and the benchmarks import these modules; none
of them imports the app.
"""
