# @package _global_
# Re-pose a figure through its skeleton: the method at its full strength.
#   supportless run part.stl printer=y_up +experiment=pose
# An automatic curve skeleton (handles=skeleton, written to handles.json in the
# run folder: edit it and run again with handles=file handles.path=...), bones
# turning about the joint they hang from and carried by the bone they hang from
# (handles.pivot=chain, forward kinematics), and a wide search box (45 degrees, 0.2 of
# the diagonal per handle). The part may change shape as a pose does, so the
# Hausdorff limit is off; what a person sees is bounded instead: the 99th
# percentile of the surface's area-weighted edge strain (limits.strain), the
# volume (1 %), no self-overlap and no inverted element. The largest single edge
# strain (limits.stretch) is off: linear blend skinning always concentrates strain
# at a joint, where one edge's maximum is not visible.
# To keep the shape instead (small gains), use the defaults without this preset.
defaults:
  - override /handles: skeleton

handles:
  pivot: chain     # bones turn at their joints, each carried by the bone it hangs from (docs/bench/pose.md compares joint and centroid)
budget: 24000
bounds:
  max_angle_deg: 45.0
  max_translation: 0.2
limits:
  hausdorff: null
  volume: 0.01
  stretch: null
  strain: 0.2
  strain_quantile: 0.99
  inverted: true
  overlap: 1.0e-06
