# @package _global_
# PSO against every nlopt baseline at the same evaluation budget, three seeds
# (deterministic baselines give the same result for every seed).
#   supportless run -m +experiment=optimizers hydra/launcher=joblib
budget: 6000
hydra:
  sweeper:
    params:
      optimizer: pso,bobyqa,cobyla,neldermead,sbplx,direct_l,crs2_lm,isres,mlsl
      seed: 0,1,2
