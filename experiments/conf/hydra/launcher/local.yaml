# @package hydra.launcher
# The submitit launcher in local mode: each run in its own process, as on a
# cluster but on this machine (what the tests use to exercise the cluster path).
defaults:
  - submitit_local
  - _self_

timeout_min: 60
cpus_per_task: 1
