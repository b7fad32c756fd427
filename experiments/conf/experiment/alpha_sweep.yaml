# @package _global_
# The overhang angle from 30 to 60 degrees (what the printer self-supports).
#   supportless run -m +experiment=alpha_sweep
budget: 6000
hydra:
  sweeper:
    params:
      printer.alpha_max: 30,35,40,45,50,55,60
      seed: 0,1
