# Particle swarm optimisation, the main optimizer (optimizers/pso.py). These
# are its tuned defaults (docs/bench/optimizers.md), listed so that any of them
# can be overridden, e.g. optimizer.options.swarm_size=100.
# The budget (top-level `budget`, in evaluations) is shared by every optimizer:
# with 30 particles a budget of 6000 is 200 swarm updates.
name: pso
label: pso
options:
  swarm_size: 30
  inertia: constant       # constant (w) | linear (w_start -> w_end) | constriction
  w: 0.6
  w_start: 0.9
  w_end: 0.4
  c1: 1.7
  c2: 1.7
  velocity_clamp: 0.1     # fraction of each parameter's range; null: no clamp
  initial_velocity: 0.0
  bounds: reflect         # reflect | clip | random
  topology: global        # global | ring
  ring_radius: 1
  init: lhs               # lhs | uniform
  include_rest_pose: true # particle 0 starts at the rest pose x = 0
