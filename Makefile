# ip3d: `make simulate` runs the main job, `make test` the whole test suite.
# Everything runs inside .venv, created from the pinned requirements on first use.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: all simulate test fmus bench msl update-references clean distclean venv browser

all: simulate

$(STAMP): requirements.txt pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found (need Python >= 3.11)"; exit 1; }
	@$(PYTHON) -c 'import sys; sys.exit(sys.version_info < (3, 11))' || { echo "error: $(PYTHON) is older than Python 3.11 (tomllib); set PYTHON=python3.11"; exit 1; }
	@command -v $${CC:-cc} >/dev/null || { echo "error: no C compiler (apt-get install gcc)"; exit 1; }
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	$(BIN)/python -m ip3d.cosim.vision.warm_up   # numba compiles the vision kernels once, into its cache
	@touch $@

venv: $(STAMP)

# The FMUs in three stages: the Rig, the design from it (Controllers/Design.mo, generated),
# then every FMU of modelica/fmus.toml (the controllers refuse a Design.mo older than the
# Rig model); then the SSP systems packed with them (build/systems/*.ssp).
fmus: $(STAMP)
	$(BIN)/ip3d build Rig
	$(BIN)/ip3d design --write-modelica
	$(BIN)/ip3d build
	$(BIN)/python -m ip3d.cosim.ssp

# after the FMU stages, so that an edited model gets its design before the controllers build
simulate: fmus
	$(BIN)/ip3d simulate

# on every core (pytest-xdist), a test file to a worker (its module fixtures built once);
# one worker more than cores: the rig and bridge tests wait on the clock for about three
# minutes of the suite, and the extra worker keeps the cores busy meanwhile
TEST_WORKERS ?= $(shell echo $$(( $$(nproc) + 1 )))
test: $(STAMP) browser
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

# The compiler's regression suite: every MSL 4.0.0 example of eight sub-libraries with a
# reference result, built, run in CS and ME and compared in csv-compare's tube; writes
# docs/msl.md (IP3D_MSL, IP3D_MSL_REFERENCE: where MSL and the references are). `make test`
# runs a few of them (tests/test_msl.py, marker msl).
msl: $(STAMP)
	$(BIN)/python -m ip3d.fmus.msl_check --workers 2

# The live view's browser test (tests/test_live_view_browser.py) drives Debian's chromium
# through Playwright, which then downloads no browser; installed here only when missing.
browser:
	@command -v chromium >/dev/null || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null && \
		{ echo "installing chromium (Debian) for the live view's browser test"; \
		  apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } ; } || \
		{ echo "error: the browser test needs chromium: sudo apt-get install chromium"; exit 1; }

bench: $(STAMP) browser
	$(BIN)/python -m benchmarks

# Regenerate the golden trajectories in tests/references (on purpose: prints how the summary figures moved).
update-references: $(STAMP)
	$(BIN)/python -m ip3d.cosim.references --update

clean:
	rm -rf build results .pytest_cache

distclean: clean
	rm -rf $(VENV)
