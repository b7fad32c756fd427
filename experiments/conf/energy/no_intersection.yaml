# Ablation: every term of the default objective except intersection.
defaults:
  - default
  - _self_
label: no_intersection
terms:
  intersection:
    enabled: false
