# Built-in shape, 2D outline (planar triangles), standing on y = 0; build direction +y.
spec: builtin:figure2d
name: figure2d
