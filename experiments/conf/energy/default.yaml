# E(x) = w_arap E_arap + w_overhang E_overhang + w_intersection E_intersection
# (docs METHOD sections 5-8). Each term is normalised by its rest size, so a
# weight means the same on every mesh. Keys under `terms` are registered
# energy names; `params` go to the term's constructor.
label: all_terms
terms:
  arap:
    weight: 4.0
    enabled: true
    params:
      clusters: 64        # rotation clusters (k-means on the weights); null: one per element
      normalize: true
  overhang:
    weight: 1.0
    enabled: true
    params:
      variant: prism      # count | area | prism | smooth
      margin: 10.0        # degrees below printer.alpha_max for the energy's threshold
      normalize: true
  intersection:
    weight: 10.0
    enabled: true
    params:
      resolution: null    # rays per side (default 64 x 64 in 3D, 256 in 2D)
      normalize: true
