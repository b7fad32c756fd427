# E(x) = w_arap E_arap + w_support E_support + w_intersection E_intersection:
# the layer-based support model (energies/support.py, PrusaSlicer 2.5's rules:
# overhangs by layer, bridges, columns to the plate or the model, interface and
# outline) in place of the facet-wise overhang term. Its value is the support
# volume over the rest volume, like the overhang prism variant's.
label: support_model
terms:
  arap:
    weight: 4.0
    enabled: true
    params:
      clusters: 64
      normalize: true
  support:
    weight: 1.0
    enabled: true
    params:
      threshold: null     # degrees from the horizontal; null: 90 - printer.alpha_max
      bridges: true       # PrusaSlicer's dont_support_bridges
      resolution: null    # columns per side (default 64 x 64 in 3D, 256 in 2D)
      size_mm: null       # the slicer's scale (the rest shape's largest extent, mm); null: printer.size_mm
      layer_height_mm: 0.2
      softness: 0.0       # degrees of the smooth surrogate; 0: the slicer's hard rule
      normalize: true
  intersection:
    weight: 10.0
    enabled: true
    params:
      resolution: null
      normalize: true
