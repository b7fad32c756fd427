# nlopt baseline LN_COBYLA (optimizers/nlopt_adapter.py), same evaluation budget as PSO.
name: nlopt
label: cobyla
options:
  algorithm: LN_COBYLA
