# Squared-hinge overhang: smooth, which helps the local nlopt baselines.
defaults:
  - default
  - _self_
label: smooth
terms:
  overhang:
    params:
      variant: smooth
