# The shape's own handles (built-in shapes); files get `count` automatic ones.
source: default
count: 10
