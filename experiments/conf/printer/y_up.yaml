# For 3D meshes modelled with +y as up (many OBJ exports, e.g. the Stanford bunny).
direction: [0.0, 1.0, 0.0]
alpha_max: null      # 45, or the slicer profile's threshold
