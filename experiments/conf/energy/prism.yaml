# Overhang as the volume of the vertical prisms under risky facets (the
# original paper's support-volume proxy) instead of the risky area.
defaults:
  - default
  - _self_
label: prism
terms:
  overhang:
    params:
      variant: prism
