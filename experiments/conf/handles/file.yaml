# Handles from a file: supportless run handles=file handles.path=rig.tgf
# (.tgf: libigl's points and bones; .json: as written to handles.json by a run).
path: null   # required: the handles file
source: ${.path}
