# @package _global_
# A grid over the overhang / ARAP weight ratio (ARAP weight fixed at 1):
# from "stay rigid" to "remove support at any cost" (the Pareto view in a report).
#   supportless run -m +experiment=weights
budget: 6000
energy:
  terms:
    arap:
      weight: 1.0
    overhang:
      weight: 1.0
hydra:
  sweeper:
    params:
      energy.terms.overhang.weight: 0.03,0.1,0.25,0.5,1.0,3.0
      seed: 0,1
