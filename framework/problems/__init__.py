"""The problem: energies over a rig, the limits, and the pipeline that builds both.

``energy`` (the Energy protocol, :class:`DeformationBatch` and the weighted
sum), ``problem`` (:class:`Problem`: bounds, objective, constraints, the
written surface), ``limits`` and ``limit_kernels`` (the hard distortion
limits and their compiled measures) and ``pipeline`` (file -> solid -> rig
-> problem, with the cache). Imports the rig, mesh input, geometry and
plumbing; the registry (:mod:`..registry`) names the energies.
"""
