# Built-in shape, 2D outline (planar triangles), standing on y = 0; build direction +y.
spec: builtin:mushroom2d
name: mushroom2d
