# Bones along the solid's curve skeleton (pygel3d's local separators, cut down to
# about `count` bones, joints at its branch points; framework/rigging/skeleton.py). The run
# writes them to handles.json: edit it and rerun with handles=file handles.path=...
source: skeleton
count: 12   # about this many bones (more where a curved limb needs them to stay inside)
pivot: centroid   # where each handle turns: centroid (its point or midpoint) | joint (a bone's end nearer its skeleton's root) | chain (at that joint, carried by the bone it hangs from; framework/rigging/pivots.py)
