# Particle swarm optimisation, the main optimizer (optimizers/pso.py).
# The budget (top-level `budget`, in evaluations) is shared by every optimizer;
# with swarm_size 50 a budget of 2000 is 40 swarm updates.
name: pso
label: pso
options:
  swarm_size: 50
  inertia: linear         # linear (w_start -> w_end) | constant (w) | constriction
  w_start: 0.9
  w_end: 0.4
  c1: 1.49618
  c2: 1.49618
  velocity_clamp: 0.2     # fraction of each parameter's range; null: no clamp
  bounds: reflect
  topology: global
  init: lhs
  include_rest_pose: true # one particle starts at the rest pose x = 0
