# fem-drum — `make test` and `make demo` work on a fresh Debian 12 or 13 machine.
# Everything runs through scripts/fenicsx-env, which provides FEniCSx 0.9
# (natively on Debian 13, else in a cached Debian 13 root filesystem).

ENV     := scripts/fenicsx-env
PYTHON  := python3
NPROC   ?= 2
PYTEST  := $(PYTHON) -m pytest -p no:cacheprovider
# pytest exit code 5 means "no tests collected": treat it as the failure it is.
CHECK5  := rc=$$?; if [ $$rc -eq 5 ]; then echo "pytest collected no tests" >&2; exit 1; fi; exit $$rc

.PHONY: test test-serial test-mpi test-extremes test-presets bench demo demos env lint clean

test: test-serial test-mpi

env:
	$(ENV) --build
	$(ENV) $(PYTHON) -m fem_drum info

test-serial: env
	$(ENV) $(PYTEST) -m "not slow" tests; $(CHECK5)

test-mpi: env
	$(ENV) timeout 900 mpirun -n $(NPROC) $(PYTEST) -m "mpi and not slow" tests; $(CHECK5)

# the whole stress suite (fast and slow cases, serial and the 2D ones on 2 ranks)
test-extremes: env
	$(ENV) $(PYTEST) -m extreme tests/test_extremes.py; $(CHECK5)
	$(ENV) timeout 1800 mpirun -n $(NPROC) $(PYTEST) -m "extreme and mpi" tests/test_extremes.py; $(CHECK5)

# the accuracy presets' promises, 1D and the 2D break-up (about 2 min serial)
test-presets: env
	$(ENV) $(PYTEST) tests/test_presets.py; $(CHECK5)

# speed/accuracy measurements (minutes); results in out/bench, see docs/performance.md
bench: env
	$(ENV) $(PYTHON) benchmarks/work_precision.py --out out/bench
	$(ENV) mpirun -n $(NPROC) $(PYTHON) benchmarks/work_precision.py --out out/bench --sections scaling
	$(ENV) $(PYTHON) benchmarks/adaptive_vs_fixed.py

# the main demo: Fig. 4/5 scene to t = 2000 (band break-up), about 30 s on 2 cores
demo: env
	$(ENV) mpirun -n $(NPROC) $(PYTHON) demos/axial_bands.py --out out/axial

demos: demo
	$(ENV) mpirun -n $(NPROC) $(PYTHON) demos/radial_segregation.py --out out/radial

# ruff is a developer tool, not part of the environment: pip install ruff
lint:
	ruff check . && ruff format --check .

clean:
	rm -rf out .pytest_cache
	find . -name __pycache__ -prune -exec rm -rf {} +
