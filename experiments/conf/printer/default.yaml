# Build direction: null is +z for 3D shapes and +y for 2D ones.
# alpha_max: the largest self-supported angle between a facet and the build
# direction, in degrees (a slicer's overhang threshold theta is 90 - alpha_max).
direction: null
alpha_max: 45.0
