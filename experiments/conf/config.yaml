# supportless: the default run (`make run`, `supportless run`).
# Every key is checked against experiments/schema.py while composing: a typo
# or a wrong type fails before any work starts. Override anything on the
# command line, e.g.  supportless run mesh=arch optimizer=bobyqa budget=500
defaults:
  - supportless_schema
  - mesh: mushroom
  - handles: default
  - energy: default
  - optimizer: pso
  - printer: default
  - _self_

mode: orient_deform  # orient and deform as one search | deform (keep the placement as given) | orient (a rigid turn only)
seed: 0            # all randomness derives from it
budget: 6000       # objective evaluations, the same unit for every optimizer
max_seconds: null  # optional wall-clock limit on the optimisation (not on loading and meshing)
resume: null       # a checkpoint.pkl (or the run directory holding it) to continue (pso)

# Limits the result keeps, checked on the written full-resolution surface
# (framework/problems/limits.py; null switches one off). The optimizer treats them as
# constraints; a result that breaks one on the written surface is scaled back
# towards the rest pose until it keeps them all.
limits:
  hausdorff: 0.05        # deviation after the best rigid alignment / bounding-box diagonal
  volume: 0.01           # |volume change| / rest volume
  stretch: 0.1           # largest edge strain |l'/l - 1| of the volume mesh
  strain: null           # bound on a high quantile of the surface's area-weighted edge strain |l'/l - 1| (what a person sees); null: off
  strain_quantile: 0.99  # the quantile q in (0, 1] that limits.strain bounds (1: the largest surface strain)
  inverted: true         # no element turned inside out
  overlap: 1.0e-06       # added doubly covered volume / rest volume

# The final judge (experiments/select.py): the best distinct candidates of the
# run and the rest pose, sliced by PrusaSlicer; the least support is returned.
select:
  slicer_top_k: null     # candidates sliced besides the rest pose; null: 4 when prusa-slicer is on PATH, else 0
  archive: 16            # distinct candidates the run keeps (the judge slices at printer.size_mm)
  turns: 4               # every support figure: the mean over this many turns k*90/turns deg about the print direction (docs/bench/judge.md)
  finalists: 2           # candidates sliced at every turn after a one-turn first pass (only those below the rest pose at it)

# orient_deform deforms the shape as given and the best distinct turns, and the
# slicer judges them all (experiments/joint.py); 1: deform only the orientation
# judged best alone (the sequential search).
orientation:
  candidates: 3

bounds:
  max_angle_deg: 15.0    # handle rotations within +-15 degrees
  max_translation: 0.05  # handle translations within +-0.05 x bounding-box diagonal

# volume: the fTetWild proxy (3D surfaces); defaults in framework/rigging/volume.py
# VolumeOptions: edge_length (tet edge / diagonal), max_input_facets (denser
# surfaces are decimated first), epsilon, coarsen, optimize_iterations,
# stop_energy. Override e.g. volume.edge_length=0.04. volume.path=RUN_DIR reuses
# the volume mesh a run wrote (volume.npz): with handles=file
# handles.path=RUN_DIR/handles.json the run is repeated exactly. A sweep's jobs
# share one volume mesh per surface, stored in SWEEP_DIR/volume-meshes.

cache:
  dir: null              # null: $SUPPORTLESS_CACHE_DIR or the user cache directory (volume meshes, weights, slices)
  enabled: true

output:
  meshes: true           # rest.stl, deformed.stl, deformed.obj
  renders: true          # before.png, after.png, convergence.png
  metrics: true          # outcome metrics (support volume, distortion, ...)
  slicer: false          # also slice rest and deformed with PrusaSlicer (slow)
  metrics_resolution: 256
  history_every: 1       # history.jsonl line every N iterations
  checkpoint_every: 10   # pso checkpoint.pkl every N iterations
  snapshot_seconds: 5.0  # best-so-far result.json at most this often while running
  progress: auto         # auto: a bar on a terminal, log lines otherwise | bar | log | off
  log_seconds: 5.0       # progress log line at most this often

hydra:
  job:
    name: supportless    # the log file is supportless.log; `supportless run --help` names the app
    chdir: false
  run:
    dir: outputs/${now:%Y-%m-%d}/${now:%H-%M-%S}
  sweep:
    dir: multirun/${now:%Y-%m-%d}/${now:%H-%M-%S}
    subdir: ${hydra.job.num}
  callbacks:
    check_first_job:     # a sweep validates its first job before launching any
      _target_: supportless.experiments.hooks.CheckFirstJob
