# Overhang as the risky area (METHOD section 6's `area` variant) instead of
# the default prism volume. It lowers column-cast support but can raise what
# a slicer supports (docs/bench/results.md).
defaults:
  - default
  - _self_
label: area
terms:
  overhang:
    params:
      variant: area
