# Handles from a file: supportless run handles=file handles.path=rig.tgf
# (.tgf: libigl's points and bones; .json: as written to handles.json by a run).
path: null   # required: the handles file
source: ${.path}
pivot: centroid   # where each handle turns: centroid (its point or midpoint) | joint (a bone's end nearer its skeleton's root) | chain (at that joint, carried by the bone it hangs from; framework/rigging/pivots.py)
