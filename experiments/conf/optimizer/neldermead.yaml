# nlopt baseline LN_NELDERMEAD (optimizers/nlopt_adapter.py), same evaluation budget as PSO.
name: nlopt
label: neldermead
options:
  algorithm: LN_NELDERMEAD
