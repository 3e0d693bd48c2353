# vitacman: one-command setup, tests, demo and benchmarks.
# `make test` / `make demo` / `make bench` run `make setup` first, so each is one command on a
# fresh Debian machine.

PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.vitacman-installed
VULKAN_STAMP := $(VENV)/.vitacman-vulkan
BROWSER_STAMP := $(VENV)/.vitacman-chromium
# The software Vulkan driver, when scripts/setup_vulkan.sh had to install one.
WITH_VULKAN := if [ -f third_party/mesa/env.sh ]; then . third_party/mesa/env.sh; fi;
# On a machine without a GPU the CPU wheel of this release is taken (it lies on disk on our
# machines); a plain `torch` requirement would pull a multi-GB CUDA build.
TORCH_SPEC ?= torch==2.13.0
PYTEST_ARGS ?=

.PHONY: setup lock test test-fast test-random test-1thread demo bench lint clean

setup: $(STAMP) $(VULKAN_STAMP) $(BROWSER_STAMP)

$(STAMP): pyproject.toml Makefile constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	@if command -v nvidia-smi >/dev/null 2>&1 && nvidia-smi -L >/dev/null 2>&1; then \
		echo "setup: GPU found, torch comes from the package index with its CUDA build"; \
	else \
		echo "setup: no GPU, installing the CPU wheel $(TORCH_SPEC)"; \
		$(BIN)/python -m pip install -q "$(TORCH_SPEC)"; \
	fi
	$(BIN)/python -m pip install -q -e '.[dev,vision]' -c constraints.txt
	@touch $(STAMP)

# constraints.txt: the exact versions `make setup` resolved when the tests last passed (torch
# and its CUDA libraries left out: setup picks the build for the machine). Refresh it after
# changing the dependencies in pyproject.toml: `make lock`, run the tests, commit both.
lock:
	@test -x $(BIN)/python || $(MAKE) setup
	@{ echo "# pip constraints: the versions make setup installs (refresh: make lock)"; \
	  $(BIN)/python -m pip freeze --exclude-editable \
	    | grep -v -E '^(torch|nvidia-|triton)([=_-]|$$)'; } > constraints.txt.tmp
	@mv constraints.txt.tmp constraints.txt
	@echo "lock: $$(grep -c '==' constraints.txt) pinned packages in constraints.txt"

# SAPIEN renders through Vulkan: without a device (no GPU), unpack Mesa's lavapipe locally.
$(VULKAN_STAMP): $(STAMP) scripts/setup_vulkan.sh
	scripts/setup_vulkan.sh $(BIN)/python
	@touch $(VULKAN_STAMP)

# Headless Chromium (Debian's package, as root) for the browser test of the demo's report.html.
$(BROWSER_STAMP): scripts/setup_chromium.sh
	scripts/setup_chromium.sh
	@touch $(BROWSER_STAMP)

test: setup
	@$(WITH_VULKAN) $(BIN)/python -m pytest $(PYTEST_ARGS)

test-fast: setup
	@$(WITH_VULKAN) $(BIN)/python -m pytest -m "not slow" $(PYTEST_ARGS)

# The suite in a shuffled order (pytest-randomly, which addopts turns off and `-p randomly`
# turns back on); it prints its seed, PYTEST_ARGS=--randomly-seed=<n> replays that order.
# Finds tests that depend on the order or on global RNG state left by others.
test-random: setup
	@$(WITH_VULKAN) $(BIN)/python -m pytest -p randomly $(PYTEST_ARGS)

# The suite with one torch/BLAS thread: finds tests that depend on the thread count.
test-1thread: setup
	@$(WITH_VULKAN) OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 $(BIN)/python -m pytest $(PYTEST_ARGS)

demo: setup
	@$(WITH_VULKAN) $(BIN)/vitacman-demo

bench: setup
	@$(WITH_VULKAN) for script in benchmarks/bench_*.py; do \
		echo "== $$script"; $(BIN)/python $$script || exit 1; \
	done

lint: setup
	$(BIN)/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache third_party/mesa
