# @package _global_
# Ablation of the objective: all terms, then each term dropped in turn, three seeds.
#   supportless run -m +experiment=ablation_terms
#   supportless run -m +experiment=ablation_terms mesh=arch,cantilever
budget: 6000
hydra:
  sweeper:
    params:
      energy: default,no_arap,no_overhang,no_intersection
      seed: 0,1,2
