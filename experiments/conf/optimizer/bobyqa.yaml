# nlopt baseline LN_BOBYQA (optimizers/nlopt_adapter.py), same evaluation budget as PSO.
name: nlopt
label: bobyqa
options:
  algorithm: LN_BOBYQA
