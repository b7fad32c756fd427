# nlopt baseline LN_SBPLX (optimizers/nlopt_adapter.py), same evaluation budget as PSO.
name: nlopt
label: sbplx
options:
  algorithm: LN_SBPLX
