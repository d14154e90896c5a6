# aerolearn — set-up, demo and tests. Every target installs what it needs into .venv first.
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
OUT     ?= runs/demo
# torch: the pinned CPU build provided on this machine; an unpinned torch pulls a multi-GB CUDA build.
TORCH   := torch==2.13.0

.PHONY: install demo test test-slow lint format bench fuzz docs clean

$(BIN)/python:
	$(PY) -m venv $(VENV) || python3 -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/pip install -q $(TORCH)
	# the acados wheel vendors an old casadi; install casadi 3.8 after it (via the package deps)
	$(BIN)/pip install -q "comma-deps-acados>=0.2.2"
	$(BIN)/pip install -q -e ".[dev,bench,ray,logs,tuning,rl,docs]" "casadi>=3.8,<3.9"
	@touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/aerolearn demo --out $(OUT)

test: $(STAMP)
	$(BIN)/python -m pytest -q -x --timeout=900

test-slow: $(STAMP)
	$(BIN)/python -m pytest -q -m slow --timeout=3600

# ruff, mypy (basic mode, unreachable-code warnings) and the layers contract (import-linter);
# all three are configured in pyproject.toml
lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	PYTHONPATH=src $(BIN)/lint-imports --no-cache

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)
	$(BIN)/aerolearn bench sim
	$(BIN)/aerolearn bench ocp

# the documentation site (mkdocs-material + mkdocstrings) into site/; any warning fails the build.
# The figures it shows are measured by docs/gen_figures.py (quick runs, committed under docs/figures).
docs: $(STAMP)
	$(BIN)/pip install -q -e ".[docs]"
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict -d site

# fuzz the TOML config loader and the log loader with atheris (slow; FUZZ_SECONDS per target).
# The corpus grows under runs/fuzz; a crash is written there as crash-*: keep it as a regression
# input in tests/fuzz/regressions and fix it.
FUZZ_SECONDS ?= 300
fuzz: $(STAMP)
	$(BIN)/pip install -q -e ".[fuzz]"
	for t in config log; do \
	  mkdir -p runs/fuzz/$$t && cp -n tests/fuzz/corpus/$$t/* runs/fuzz/$$t/; \
	  (cd tests/fuzz && PYTHONPATH=$(CURDIR)/src timeout --signal=INT $$(( $(FUZZ_SECONDS) + 30 )) \
	    nice -n 19 $(abspath $(BIN))/python fuzz_$$t.py $(CURDIR)/runs/fuzz/$$t \
	    -max_total_time=$(FUZZ_SECONDS) -rss_limit_mb=2048 -artifact_prefix=$(CURDIR)/runs/fuzz/) \
	  || exit 1; \
	done

clean:
	rm -rf $(VENV) runs site .pytest_cache
