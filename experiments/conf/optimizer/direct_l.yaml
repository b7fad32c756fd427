# nlopt baseline GN_DIRECT_L (optimizers/nlopt_adapter.py), same evaluation budget as PSO.
name: nlopt
label: direct_l
options:
  algorithm: GN_DIRECT_L
