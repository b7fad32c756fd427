# The shape's own handles (built-in shapes); files get `count` automatic ones.
source: default
count: 10
pivot: centroid   # where each handle turns: centroid (its point or midpoint) | joint (a bone's end nearer its skeleton's root) | chain (at that joint, carried by the bone it hangs from; framework/rigging/pivots.py)
