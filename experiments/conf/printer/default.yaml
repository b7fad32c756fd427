# Build direction: null is +z for 3D shapes and +y for 2D ones.
# alpha_max: the largest self-supported angle between a facet and the build
# direction, in degrees (a slicer's overhang threshold theta is 90 - alpha_max).
direction: null
alpha_max: 45.0
# size_mm: the rest shape's largest extent as printed, in mm. It sets where the
# slicer's 0.2 mm layers fall: the support model and the slicer judge use it.
size_mm: 50.0
