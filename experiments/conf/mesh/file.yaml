# A mesh file: supportless run mesh=file mesh.path=/path/to/part.stl
# (.obj, .stl, .ply, .off, or a .mesh volume mesh). Relative paths are taken
# from the directory you run the command in.
path: null   # required: the mesh file
spec: ${.path}
name: null
