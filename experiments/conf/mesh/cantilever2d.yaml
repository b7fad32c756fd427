# Built-in shape, 2D outline (planar triangles), standing on y = 0; build direction +y.
spec: builtin:cantilever2d
name: cantilever2d
