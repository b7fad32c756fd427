# nlopt baseline GN_ISRES (optimizers/nlopt_adapter.py), same evaluation budget as PSO.
name: nlopt
label: isres
options:
  algorithm: GN_ISRES
