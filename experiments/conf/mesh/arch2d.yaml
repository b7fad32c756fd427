# Built-in shape, 2D outline (planar triangles), standing on y = 0; build direction +y.
spec: builtin:arch2d
name: arch2d
