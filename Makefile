# Build / test entry points for the ssmc book.  Run `make help` for a summary.
# Everything runs inside .venv (created from the exact pins in requirements.txt);
# tools are called as .venv/bin/... so no activation is needed.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
# Kernel start-up config (see .ci/ipython_kernel_config.py); part of the environment.
KERNEL_CFG := $(VENV)/etc/ipython/ipython_kernel_config.py
ENV_READY  := $(STAMP) $(KERNEL_CFG)

BUILD_DIR := _build
HTML_DIR  := $(BUILD_DIR)/html

# Strict book build: warnings are errors (-W), nitpicky references (-n),
# report every warning before failing (--keep-going).  --all re-reads every page,
# so warnings of unchanged pages are not hidden by Sphinx's incremental build.
JB_FLAGS ?= --all -W -n --keep-going

# nbval: compare stored notebook outputs with a fresh run in this environment.
# tests/nbval_strict.py also compares glue names and plain images, and fails cells nbval
# would not compare (unexecuted, NBVAL_SKIP / NBVAL_IGNORE_OUTPUT): the book shows them.
NBVAL_FLAGS ?= --nbval --nbval-current-env \
               --nbval-sanitize-with tests/nbval_sanitize.cfg -p tests.nbval_strict \
               -p xdist -n 2 --dist loadfile --no-loadscope-reorder

# Unit tests on both cores.  loadgroup: the tests sharing a module-scoped fixture run on one
# worker (tests/conftest.py groups them), the rest are spread one by one.
# UNIT_FLAGS= runs them in one process.
UNIT_FLAGS ?= -p xdist -n 2 --dist loadgroup

# The book renders the outputs stored in the notebooks (execute_notebooks: off), so it is
# built only from notebooks nbval has verified: `make nbval` writes $(NBVAL_STAMP) when it
# passes (a hash of the notebooks, ssmc/, requirements.txt, the sanitizer, ...), and
# `make book` runs nbval first when that stamp is missing or stale.  See .ci/verify_stamp.py.
NBVAL_STAMP := $(BUILD_DIR)/.nbval-verified
VERIFY      := $(BIN)/python .ci/verify_stamp.py --salt "$(NBVAL_FLAGS)"

# A second floating-point environment on this same machine, for `make test-portable`: glibc's
# libm (CPython's math, numba-compiled code) without its AVX2/FMA paths, and numpy's own SIMD
# kernels without their X86_V3 group (numpy 2.4's name; `AVX2 FMA3` would be ignored).
# OPENBLAS_CORETYPE and everything else are inherited unchanged.  .ci/fp_probe.py first checks
# that it really changes last bits here (it does nothing without glibc, e.g. on macOS).
PORTABLE_ENV ?= GLIBC_TUNABLES=glibc.cpu.hwcaps=-AVX2,-FMA,-AVX NPY_DISABLE_CPU_FEATURES=X86_V3
FP_PROBE     := $(BIN)/python .ci/fp_probe.py --env "$(PORTABLE_ENV)"
# What `make unit-test-portable` runs (default: the whole unit suite).
PORTABLE_UNIT_ARGS ?= tests

NOTEBOOKS  = $(wildcard book/*.ipynb)
# nbval's order: the longest notebooks first (measured), so that the two workers end together;
# --no-loadscope-reorder keeps it (xdist would sort by number of cells).  A notebook not listed
# runs after these.
NBVAL_FIRST = book/09_maps.ipynb book/12_filters.ipynb book/10_robustness.ipynb book/07_example3.ipynb \
              book/06_example2.ipynb book/08_errata.ipynb
# (foreach keeps NBVAL_FIRST's order; a plain filter would keep the alphabetical one.)
NBVAL_NOTEBOOKS = $(foreach nb,$(NBVAL_FIRST),$(filter $(nb),$(NOTEBOOKS))) $(filter-out $(NBVAL_FIRST),$(NOTEBOOKS))
UNIT_TESTS = $(wildcard tests/test_*.py tests/*_test.py tests/*/test_*.py tests/*/*_test.py)

.PHONY: help venv test test-fast unit-test nbval test-portable unit-test-portable book check-html figures \
        clean distclean

help:
	@echo "make venv        create $(VENV) and install requirements.txt (re-runs only when pins change)"
	@echo "make test        unit tests (pytest tests) + nbval on book/*.ipynb (writes $(NBVAL_STAMP))"
	@echo "make test-fast   the unit tests not marked slow (no processes, clusters or full studies)"
	@echo "make test-portable  nbval again in a second floating-point environment (PORTABLE_ENV),"
	@echo "                 after .ci/fp_probe.py checks that it differs here; no stamp is written"
	@echo "make unit-test-portable  the unit tests in that environment (not part of CI)"
	@echo "make book        strict Jupyter Book build into $(HTML_DIR) from the stored outputs;"
	@echo "                 runs nbval first unless $(NBVAL_STAMP) matches the current files"
	@echo "make check-html  headless-Chromium check of the built pages (math, images, errors)"
	@echo "make figures     regenerate figures/ with the ssmc package"
	@echo "make clean       remove build artefacts (keeps $(VENV)); distclean also removes $(VENV)"

# ---------------------------------------------------------------------------
# Environment
venv: $(ENV_READY)

# Re-install only when the pins or the package metadata change.
$(STAMP): requirements.txt pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -r requirements.txt
	@touch $@

$(KERNEL_CFG): .ci/ipython_kernel_config.py $(STAMP)
	@mkdir -p $(dir $@)
	cp $< $@

# ---------------------------------------------------------------------------
# Tests
test: unit-test nbval

test-fast: $(ENV_READY)
	$(BIN)/python -m pytest $(UNIT_FLAGS) -m "not slow" tests

unit-test: $(ENV_READY)
ifneq ($(strip $(UNIT_TESTS)),)
	$(BIN)/python -m pytest $(UNIT_FLAGS) tests
else
	@echo "unit-test: no tests/test_*.py yet -- skipping pytest"
endif

# Writes $(NBVAL_STAMP) only if nbval passed (and no input changed while it ran).
# nbval and test-portable start on an empty results cache (ssmc.memo, SSMC_MEMO_DIR): the
# notebooks' outputs are computed in the run, shared between its notebooks, never read from an
# earlier run.  (The compiled modules of ~/.cache/ssmc are verified code and are reused.)
NBVAL_MEMO    := $(BUILD_DIR)/memo-nbval
PORTABLE_MEMO := $(BUILD_DIR)/memo-portable
nbval: $(ENV_READY)
ifneq ($(strip $(NOTEBOOKS)),)
	@rm -rf $(NBVAL_MEMO)
	@SSMC_MEMO_DIR=$(abspath $(NBVAL_MEMO)) $(VERIFY) run -- $(BIN)/python -m pytest $(NBVAL_FLAGS) $(NBVAL_NOTEBOOKS)
else
	@echo "nbval: no book/*.ipynb yet -- skipping nbval"
endif

# nbval (the same flags) in the second floating-point environment.  It calls pytest directly,
# not through .ci/verify_stamp.py: it neither writes nor removes $(NBVAL_STAMP) (or the
# failure record), so `make book` is unaffected by it.  The probe fails first, in one line,
# if the environment changes nothing here.
test-portable: $(ENV_READY)
	@$(FP_PROBE)
ifneq ($(strip $(NOTEBOOKS)),)
	@rm -rf $(PORTABLE_MEMO)
	env $(PORTABLE_ENV) SSMC_NBVAL_PORTABLE=1 SSMC_MEMO_DIR=$(abspath $(PORTABLE_MEMO)) $(BIN)/python -m pytest $(NBVAL_FLAGS) $(NBVAL_NOTEBOOKS)
else
	@echo "test-portable: no book/*.ipynb yet -- skipping nbval"
endif

# The unit suite in the same environment (not run by .ci/run).
unit-test-portable: $(ENV_READY)
	@$(FP_PROBE)
	env $(PORTABLE_ENV) $(BIN)/python -m pytest $(UNIT_FLAGS) $(PORTABLE_UNIT_ARGS)

# ---------------------------------------------------------------------------
# Book
# Says in one line whether the stamp was current or nbval ran first; never renders
# unverified outputs (refuses at once if nbval already failed on exactly these files).
book: $(ENV_READY)
ifneq ($(strip $(NOTEBOOKS)),)
	@rm -rf $(NBVAL_MEMO)
	@SSMC_MEMO_DIR=$(abspath $(NBVAL_MEMO)) $(VERIFY) ensure -- $(BIN)/python -m pytest $(NBVAL_FLAGS) $(NBVAL_NOTEBOOKS)
endif
	$(BIN)/jupyter-book build . $(JB_FLAGS)

check-html: $(ENV_READY)
	$(BIN)/python .ci/check_html.py $(HTML_DIR)

# The figure generator lives in the ssmc package (CLI subcommand `figures`);
# override FIGURES_CMD if its interface differs.
FIGURES_DIR ?= figures
FIGURES_CMD ?= $(BIN)/python -m ssmc figures --out $(FIGURES_DIR)

figures: $(ENV_READY)
	$(FIGURES_CMD)

# ---------------------------------------------------------------------------
clean:
	rm -rf $(BUILD_DIR) .pytest_cache .jupyter_cache $(FIGURES_DIR)
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
	find . -path ./$(VENV) -prune -o -name .ipynb_checkpoints -type d -prune -exec rm -rf {} +

distclean: clean
	rm -rf $(VENV)
