# Point handles placed by farthest-point sampling inside the solid.
source: auto
count: 8
pivot: centroid   # where each handle turns: centroid (its point or midpoint) | joint (a bone's end nearer its skeleton's root) | chain (at that joint, carried by the bone it hangs from; framework/rigging/pivots.py)
