# @package _global_
# The support-distortion front of one part: limits.hausdorff from 1 % to 25 % of
# the diagonal, with the stretch limit off and the search box widened (60 degrees,
# 25 % of the diagonal per handle) so that the Hausdorff limit, not the box, is
# what binds (with the default 15 degrees and 5 % the front stops at about 5 %
# Hausdorff whatever the limit); every result is judged by the slicer (when
# installed), and `supportless report` plots the slicer's support reduction
# against the Hausdorff distance and the volume change (`--point` adds a result
# from elsewhere, e.g. the prototype's printed bunny).
#   supportless run -m +experiment=front mesh=file mesh.path=part.stl printer=y_up
budget: 6000
limits:
  stretch: null
bounds:
  max_angle_deg: 60.0
  max_translation: 0.25
hydra:
  sweeper:
    params:
      limits.hausdorff: 0.01,0.02,0.05,0.1,0.15,0.2,0.25
      seed: 0,1
