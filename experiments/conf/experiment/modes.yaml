# @package _global_
# The orientation baseline against the method (issue 6): orientation only
# (Tweaker-style, a rigid turn), deformation only, and orient-then-deform,
# each reported against the rest shape side by side.
#   supportless run -m +experiment=modes mesh=figure,cantilever output.slicer=true
budget: 6000
hydra:
  sweeper:
    params:
      mode: orient,deform,orient_deform
      seed: 0,1
