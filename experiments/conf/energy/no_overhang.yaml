# Ablation: every term of the default objective except overhang.
defaults:
  - default
  - _self_
label: no_overhang
terms:
  overhang:
    enabled: false
