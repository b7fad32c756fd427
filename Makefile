# Two commands work on a fresh machine with nothing but Python: `make run`, `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test bench bench-all clean clean-kernels

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $(STAMP)

# The default job: the built-in figure (arms held out) oriented and re-posed as one
# search under the pose preset, judged by the slicer when installed: the summary
# line splits the change into the turn's share and the deformation's share
# (docs/bench/orient_pose.md; the cantilever, which lies flat on its side, would
# show no deformation at all).
run: $(STAMP)
	$(BIN)/supportless run mesh=figure +experiment=pose

test: $(STAMP)
	$(BIN)/python -m pytest -q

# The timing benchmarks (docs/benchmarks.md, "Against the goals" rows 1-8).
bench: $(STAMP)
	$(BIN)/python -m benchmarks

# Every figure in docs/: the timings, the outcome tables (bench_outcome; needs
# prusa-slicer) and the pyswarms/pymoo comparison (pip install pyswarms pymoo).
bench-all: $(STAMP)
	$(BIN)/python -m benchmarks all

clean: clean-kernels
	rm -rf $(VENV) outputs multirun

# numba's on-disk cache (cache=True) is keyed by each kernel's own file: a kernel
# that calls one in another module (support -> support_bridges, raygrid) keeps its
# old compiled code after that module is edited. Drop the caches after such edits.
clean-kernels:
	find framework energies optimizers experiments -name '*.nbi' -delete -o -name '*.nbc' -delete
