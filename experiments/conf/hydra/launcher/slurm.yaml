# @package hydra.launcher
# SLURM through hydra-submitit-launcher: each run of a sweep is one job.
#   supportless run -m +experiment=optimizers hydra/launcher=slurm \
#       hydra.launcher.partition=cpu hydra.launcher.timeout_min=30
# Runs share the preprocessing cache: point cache.dir (or SUPPORTLESS_CACHE_DIR)
# at a shared file system so a sweep tetrahedralizes each mesh once.
defaults:
  - submitit_slurm
  - _self_

partition: null        # the SLURM partition (sbatch --partition); null: the cluster default
timeout_min: 60        # wall-clock limit per job, minutes (sbatch --time)
cpus_per_task: 2       # numpy/numba threads per run (sbatch --cpus-per-task)
mem_gb: 8              # memory per job
nodes: 1
tasks_per_node: 1
array_parallelism: 64  # at most this many jobs of the sweep run at once
setup: []              # shell lines run before each job, e.g. ["source ~/venvs/supportless/bin/activate"]
account: null          # sbatch --account, if your cluster bills projects
additional_parameters: {}   # any other sbatch option, e.g. {mail-type: END}
