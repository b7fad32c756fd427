# nlopt baseline G_MLSL_LDS: multi-level single linkage from low-discrepancy
# starts, each refined by a local method; same evaluation budget as PSO.
name: nlopt
label: mlsl
options:
  algorithm: G_MLSL_LDS
  local_algorithm: LN_BOBYQA
