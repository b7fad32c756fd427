"""Geometry: array functions on simplices and frames, with no notion of a run.

``solid`` (the volume mesh type, simplex volumes, boundary facets),
``quaternion`` (Horn's rotation fit), ``frames`` (a print direction turned to
+z), ``facets`` (per-facet areas, normals and heights of a batch of surfaces)
and ``plate_contact`` (which facets touch the build plate). Imports only
plumbing.
"""
