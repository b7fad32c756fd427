# Point handles placed by farthest-point sampling inside the solid.
source: auto
count: 8
