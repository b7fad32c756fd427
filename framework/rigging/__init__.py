"""The rig: a shape's volume mesh, handles, weights and skinning.

``volume`` (fTetWild's volume mesh of a surface, weights carried to the
surface), ``small_parts`` (pieces too small for the volume mesh, carried as
one), ``handles`` (points and bones, read and written), ``skeleton`` and
``skeleton_interior`` (the automatic curve skeleton), ``weights`` (bounded
biharmonic weights and the handle checks), ``skinning`` (the linear blend
skinning matrix and its batched deformation), ``pivots`` (where each handle
turns: centroid, joint or chain), ``rig`` (the bundle of all of it) and
``orientation`` (the rig turned as a whole). Imports mesh input, geometry
and plumbing.
"""
