# cubecorr: the two user-facing commands are `make demo` and `make test`.
# Both start from nothing: system packages (when root), a .venv, the C++ build, then the job.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
BUILD_DIR := build/dev
# Debian packages the build and the tests need (see docs/build.md for why each).
APT_PACKAGES := libeigen3-dev doctest-dev valgrind gcc-arm-none-eabi libnewlib-arm-none-eabi \
  libstdc++-arm-none-eabi-newlib qemu-system-arm \
  clang nlohmann-json3-dev
DEPS_STAMP := $(VENV)/.deps-stamp
PIP := $(VPY) -m pip --disable-pip-version-check
EDITABLE_FLAGS := --no-build-isolation -Cbuild-dir=$(BUILD_DIR) \
  -Ccmake.define.CUBECORR_BUILD_TESTS=ON

.PHONY: demo test build sysdeps ctest pytest ruff lint bench clean

# The main job end to end on the shipped default scenario (docs/demo.md): plan, 30-day closed
# loop per controller, a small alpha sweep, flight-function timing; writes out/demo/report.md.
demo: build
	$(VENV)/bin/cubecorr demo

test: build
	$(MAKE) --no-print-directory ctest pytest ruff

ctest:
	ctest --test-dir $(BUILD_DIR) --output-on-failure -j2

pytest:
	$(VPY) -m pytest -n 2 -q

ruff:
	$(VENV)/bin/ruff check flight ground tools tests

lint: build ruff

bench: build
	$(VPY) tools/bench_propagate.py

sysdeps:
	@missing=""; for p in $(APT_PACKAGES); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  if [ "$$(id -u)" = "0" ]; then \
	    echo "installing Debian packages:$$missing"; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	  else \
	    echo "missing Debian packages:$$missing (run as root, or: sudo apt-get install$$missing)"; exit 1; \
	  fi; \
	fi

$(DEPS_STAMP): pyproject.toml | sysdeps
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q scikit-build-core pybind11 ninja "cmake>=3.20" numpy setuptools wheel
	$(PIP) install -q $(EDITABLE_FLAGS) -e '.[ground,dev]'
	touch $@

# Incremental: CMake rebuilds only what changed in $(BUILD_DIR).
build: sysdeps $(DEPS_STAMP)
	$(PIP) install -q --no-deps $(EDITABLE_FLAGS) -e .

clean:
	rm -rf build out
