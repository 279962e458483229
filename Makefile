# layeranim — the targets humans, CI and hooks all call. `make help` lists them.
# Everything runs in a project-local virtualenv (.venv) that `make` creates from
# nothing: Python packages from PyPI, the Rust core built optimised by maturin.

PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
export VIRTUAL_ENV := $(abspath $(VENV))
export PATH := $(abspath $(VENV))/bin:$(PATH)
# Build the core against the venv's interpreter so cargo and maturin share artefacts.
export PYO3_PYTHON := $(abspath $(PY))
RUST_SRC := $(shell find rust/src -name '*.rs') Cargo.toml
DEMO_OUT ?= layeranim-demo

.PHONY: help venv develop demo test test-rust test-python lint fmt bench clean ci-deps

help:  ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed 's/:.*## /\t/' | expand -t 14

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q "maturin>=1.8,<2" "numpy>=1.24" "pyserial>=3.5" "tqdm>=4.60" "pillow>=10" \
		"pytest>=8" "hypothesis>=6.100" "ruff>=0.6" "mypy>=1.11" "pygltflib>=1.16" \
		"usd-core>=24.8" "dask[distributed]>=2024.1"
	touch $@

venv: $(VENV)/.installed  ## create .venv with the build and test tools

ci-deps: venv  ## system packages for the browser tests (Debian chromium + driver) and selenium
	apt-get update -qq
	DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null
	$(PY) -m pip install -q "selenium>=4.15"

$(VENV)/.built: $(VENV)/.installed $(RUST_SRC) $(shell find python -name '*.py' -o -name '*.pyi')
	$(VENV)/bin/maturin develop --release --quiet
	touch $@

develop: $(VENV)/.built  ## build the Rust core (optimised) into .venv, package editable

demo: develop  ## the main job on bundled data
	$(VENV)/bin/layeranim demo -o $(DEMO_OUT)

test-rust: venv  ## Rust tests, with and without the Python binding layer
	cargo test --quiet
	cargo test --quiet --no-default-features

test-python: develop  ## pytest (real data in ../shared/data when present)
	$(PY) -m pytest -q

test: test-rust test-python  ## every test, Rust and Python

lint: develop  ## rustfmt, clippy -D warnings, ruff, stubtest of _core.pyi
	cargo fmt --all -- --check
	cargo clippy --quiet --all-targets -- -D warnings
	cargo clippy --quiet --all-targets --no-default-features -- -D warnings
	$(VENV)/bin/ruff check python tests
	$(VENV)/bin/ruff format --check python tests
	$(PY) -m mypy.stubtest layeranim_rs._core --allowlist .stubtest-allowlist

fmt:  ## format Rust and Python sources
	cargo fmt --all
	$(VENV)/bin/ruff format python tests
	$(VENV)/bin/ruff check --fix python tests

bench: develop  ## benchmarks (by hand, not in CI): Rust kernels, then the Python table
	cargo bench --no-default-features
	$(PY) -m pip install -q trimesh py-dem-bones
	$(PY) -m layeranim_rs.bench

clean:  ## remove build products and the venv
	rm -rf target $(VENV) dist
