# The two commands of the README: `make demo` and `make test`. Everything else is a helper.
# Each creates .venv on first use (system packages, torch CPU build, the rest) and reuses it.

SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
PIP := $(PY) -m pip
STAMP := $(VENV)/.moransac-installed
TORCH_SPEC ?= torch==2.13.0
SYSTEM_PACKAGES := libusb-1.0-0 libtcmalloc-minimal4
TCMALLOC := /usr/lib/x86_64-linux-gnu/libtcmalloc_minimal.so.4
DEMO_OUT ?= out/demo
PYTEST_ARGS ?=

.PHONY: demo test lint venv install system-deps clean

venv: $(STAMP)

system-deps:
	@missing=$$(for p in $(SYSTEM_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || echo $$p; done); \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = 0 ]; then SUDO=; else SUDO=sudo; fi; \
	  echo "installing system packages: $$missing"; \
	  $$SUDO apt-get install -y -qq $$missing >/dev/null 2>&1 \
	    || { $$SUDO apt-get update -qq && $$SUDO apt-get install -y -qq $$missing; } \
	    || echo "warning: could not install $$missing (open3d needs libusb-1.0-0)"; \
	fi

$(STAMP): requirements.txt requirements-ros.txt requirements-dev.txt setup.py package.xml
	@$(MAKE) --no-print-directory system-deps
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q '$(TORCH_SPEC)'
	$(PIP) install -q -r requirements.txt -r requirements-ros.txt -r requirements-dev.txt
	@touch $@

# The package itself, reinstalled on every run (a few seconds) so that the installed node
# executables under .venv/lib/moransac_ros/ always run the current source.
install: $(STAMP)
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

lint: $(STAMP)
	$(VENV)/bin/ruff check .

clean:
	rm -rf out build *.egg-info .pytest_cache
