# Ablation: every term of the default objective except arap.
defaults:
  - default
  - _self_
label: no_arap
terms:
  arap:
    enabled: false
