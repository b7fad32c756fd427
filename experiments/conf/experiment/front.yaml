# @package _global_
# The support-distortion front of one part: limits.hausdorff from 1 % to 25 % of
# the diagonal, with the stretch limit off so that the Hausdorff limit is the one
# that binds; every result is judged by the slicer (when installed), and
# `supportless report` plots the slicer's support reduction against the
# Hausdorff distance and the volume change.
#   supportless run -m +experiment=front mesh=file mesh.path=part.stl printer=y_up
budget: 6000
limits:
  stretch: null
hydra:
  sweeper:
    params:
      limits.hausdorff: 0.01,0.02,0.05,0.1,0.15,0.2,0.25
      seed: 0,1
