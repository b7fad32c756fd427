# nlopt baseline GN_CRS2_LM (optimizers/nlopt_adapter.py), same evaluation budget as PSO.
name: nlopt
label: crs2_lm
options:
  algorithm: GN_CRS2_LM
