# Build direction: null is +z for 3D shapes and +y for 2D ones.
# alpha_max: the largest self-supported angle between a facet and the build
# direction, in degrees (a slicer's overhang threshold theta is 90 - alpha_max).
direction: null
# alpha_max null: 90 - the slicer profile's support_material_threshold when
# slicer_config gives one (and it is not 0, "automatic"), else 45.
alpha_max: null
# size_mm: the rest shape's largest extent as printed, in mm. It sets where the
# slicer's 0.2 mm layers fall and what the support weighs: the support model and
# the slicer judge use it. null: a file at its own size (its units read as mm),
# a built-in shape at 50 mm.
size_mm: null
# slicer_config: your PrusaSlicer profile (.ini, File > Export > Export Config),
# loaded with --load by the final judge and output.slicer; its layer height,
# support pattern and spacing, "support on build plate only", bridges and
# filament are used as they are; null: PrusaSlicer's defaults, 0.2 mm layers.
slicer_config: null
