# The two commands of the README: `make demo` and `make test`. Everything else is a helper.
# Each creates .venv on first use (system packages, torch CPU build, the rest) and reuses it.

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.moransac-installed
TORCH_SPEC ?= torch==2.13.0
# PyTorch's own CPU wheel index, asked first; when it cannot be reached the default index
# (or a local wheel) is used. `make TORCH_INDEX=https://download.pytorch.org/whl/cu126`
# takes a CUDA build instead, `make TORCH_INDEX=` the default index's build.
TORCH_INDEX ?= https://download.pytorch.org/whl/cpu
SYSTEM_PACKAGES := libusb-1.0-0 libtcmalloc-minimal4
TCMALLOC := /usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4
DEMO_OUT ?= out/demo
PYTEST_ARGS ?=

# The numerically sensitive tests, run a second time by `make test-avx2` as on an AVX2-only
# CPU with one thread (scripts/cpu_emulation.py; docs/PORTABILITY.md).
NUMERIC_TESTS ?= test/test_cpu_emulation.py test/test_precision.py test/test_training.py \
  test/test_model.py test/test_model_ops.py test/test_inference.py test/test_metrics.py \
  test/test_ransac.py test/test_merge.py test/test_baselines.py test/test_determinism.py \
  test/test_grasp_target.py test/test_grasp_seal.py test/test_grasp_bench.py \
  test/test_grasp_bench_protocol.py test/test_boundaries.py test/test_training_teacher.py \
  test/test_pair_join.py

.PHONY: demo test test-avx2 test-busy lint venv install system-deps clean

venv: $(STAMP)

# One line per step of the first build, so that a newcomer sees it is working.
STEP = @echo "[make $$(date +%H:%M:%S)]"

system-deps:
	$(STEP) "1/5 system packages: $(SYSTEM_PACKAGES)"
	@missing=$$(for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  echo "  installing" $$missing "(apt-get)"; \
	  $$SUDO apt-get install -y -qq $$missing >/dev/null 2>&1 \
	    || { $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq $$missing; } \
	    || echo "  warning: could not install" $$missing "(open3d needs libusb-1.0-0)"; \
	else echo "  already installed"; fi

$(STAMP): requirements.txt requirements-ros.txt requirements-dev.txt setup.py package.xml
	@$(MAKE) --no-print-directory system-deps
	$(STEP) "2/5 virtual environment $(VENV) (Python: $$($(PYTHON) --version 2>&1))"
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PIP) install -q --upgrade pip
	$(STEP) "3/5 $(TORCH_SPEC) (about 200 MB for the CPU build; a minute or two)"
	@if [ -n "$(TORCH_INDEX)" ] && $(PIP) install -q --retries 1 --timeout 20 \
	    --index-url '$(TORCH_INDEX)' '$(TORCH_SPEC)' 2>$(VENV)/torch-install.log; then \
	  :; \
	else \
	  if [ -n "$(TORCH_INDEX)" ]; then \
	    echo "  $(TORCH_INDEX) cannot be reached or has no $(TORCH_SPEC): the default index"; \
	  fi; \
	  $(PIP) install -q '$(TORCH_SPEC)'; \
	fi
	@$(PY) -W ignore -c "import torch; cuda = torch.version.cuda; \
	  print('  installed torch', torch.__version__, '(CUDA ' + cuda + ' build)' if cuda \
	        else '(CPU build)')"
	$(STEP) "4/5 requirements*.txt (numpy, open3d, scikit-learn, ROS 2 Jazzy wheels, ...)"
	@$(PIP) install -q -r requirements.txt -r requirements-ros.txt -r requirements-dev.txt
	@touch $@

# The package itself, reinstalled on every run (a few seconds) so that the installed node
# executables under .venv/lib/moransac_ros/ always run the current source.
install: $(STAMP)
	$(STEP) "5/5 this package (moransac_core, moransac_ros) into $(VENV)"
	@rm -rf build
	@$(PIP) install -q --no-deps --no-build-isolation --force-reinstall . \
	  >$(VENV)/moransac-install.log 2>&1 || { cat $(VENV)/moransac-install.log; exit 1; }

# tcmalloc speeds up batched CPU tensor work; used when present.
PRELOAD = $(if $(wildcard $(TCMALLOC)),LD_PRELOAD=$(TCMALLOC))

# The lab frames through the core library, then as a RealSense-like bag replayed over DDS
# through the segmenter and grasp_planner nodes (overlays, grasp poses, summary in ros/).
demo: install
	$(PRELOAD) $(VENV)/bin/moransac demo --out $(DEMO_OUT)
	AMENT_PREFIX_PATH=$(abspath $(VENV)) ROS_DOMAIN_ID=$${ROS_DOMAIN_ID:-$$(( RANDOM % 90 + 10 ))} \
	  $(PRELOAD) $(PY) -m moransac_ros.demo --out $(DEMO_OUT)/ros

test: install
	$(VENV)/bin/ruff check .
	$(PRELOAD) $(PY) -m pytest -q $(PYTEST_ARGS)

test-avx2: install
	$(PRELOAD) $(PY) scripts/cpu_emulation.py avx2 -- $(PY) -m pytest -q $(PYTEST_ARGS) \
	  $(NUMERIC_TESTS)

# The real-time tests (marker `realtime`: wall-clock bounds, the UR emulator at real time) with
# one core kept busy beside them (moransac_core/testing/busy.py), as on a loaded CI machine.
BUSY_CORES ?= 1
test-busy: install
	$(PRELOAD) $(PY) -m moransac_core.testing.busy --cores $(BUSY_CORES) -- \
	  $(PY) -m pytest -q -m realtime $(PYTEST_ARGS)

# ruff (with the docstring rules of ament_pep257's list, ruff.toml) and mypy, strict on the
# core library (mypy.ini); `.ci/run` runs it before the tests.
lint: $(STAMP)
	$(STEP) "lint: ruff check . (docstrings too), mypy --strict moransac_core"
	@$(VENV)/bin/ruff check .
	@$(VENV)/bin/mypy

clean:
	rm -rf out build *.egg-info .pytest_cache
