# The one task runner: README, CI and developers all call these targets (`make help` lists them).
PYTHON ?= python
# `make bench-python BENCHES=benches/bench_dataset.py BENCH_ARGS="--episodes 20"` runs one, smaller.
BENCHES ?= $(sort $(wildcard benches/bench_*.py))
BENCH_ARGS ?=
# bench_lambda_coverage.py's dataset: the main job's cached demonstrations, or collected here.
BENCH_DATASET := data/rust-pusht-200-0.mcap

.DEFAULT_GOAL := help
.PHONY: help install develop test test-all test-rust test-python test-python-all lint docs bench bench-rust bench-python lerobot-env test-lerobot

help:  ## this list
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/:.*## /\t/' | expand -t 18

install:  ## install pst and its dependencies (builds the Rust extension), with the test, bench and lint tools
	$(PYTHON) -m pip install "./crates/pst-py[test,bench,lint]"

# --no-build-isolation builds with this environment's maturin, which `make install` does not bring
# (pip builds that wheel in an isolated environment): install it first, as pyproject.toml pins it.
develop:  ## editable install for development: re-run after changing Rust code
	$(PYTHON) -m pip install --quiet "maturin>=1.7,<2"
	$(PYTHON) -m pip install --no-build-isolation --no-deps -e ./crates/pst-py

test: test-rust test-python  ## the default suite: cargo test and pytest without the tests marked slow
test-all: test-rust test-python-all  ## every test: the default suite and the slow tests (minutes each)

test-rust:  ## cargo test of the pure crates (release: the sim tests run thousands of steps)
	cargo test --release

test-python:  ## pytest without the slow tests (pytest.ini deselects them)
	$(PYTHON) -m pytest

test-python-all:  ## pytest with the slow tests
	$(PYTHON) -m pytest -m "slow or not slow"

# LeRobot needs Python >= 3.12 (pyenv's where there is one), so it lives in its own venv.
LEROBOT_VENV ?= .venv-lerobot
PYTHON312 ?= $(shell p=$$(pyenv prefix 3.12 2>/dev/null) && echo $$p/bin/python || echo python3.12)
LEROBOT_PYTHON := $(LEROBOT_VENV)/bin/python

# One pip call, so that one resolver sees LeRobot's pins and pst's together; pip skips what is
# installed already (pst itself is rebuilt: cargo's cache in target/ makes that incremental).
lerobot-env:  ## a Python 3.12 venv (LEROBOT_VENV) with lerobot 0.6.1, pst and its LeRobot plugin lerobot_env_pst
	test -x $(LEROBOT_PYTHON) || $(PYTHON312) -m venv $(LEROBOT_VENV)
	$(LEROBOT_PYTHON) -m pip install --quiet "lerobot[training]==0.6.1" "pytest>=8" -e ./crates/pst-py -e ./integrations/lerobot_env_pst

test-lerobot:  ## the tests against the real LeRobot (tests/lerobot), in LEROBOT_VENV (make lerobot-env builds it)
	HF_HUB_OFFLINE=1 $(LEROBOT_PYTHON) -m pytest tests/lerobot

# The cargo checks build in the dev profile (target/debug), the tests in release: neither
# invalidates the other's artefacts, and clippy and rustdoc share the dependencies' metadata.
lint:  ## rustfmt, clippy and rustdoc with warnings as errors; ruff lint and format; mypy over the package (mypy.ini); the stub against the extension
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps
	$(PYTHON) -m ruff check .
	$(PYTHON) -m ruff format --check .
	$(PYTHON) -m mypy
	$(PYTHON) -m mypy.stubtest pst._native

docs:  ## rewrite the generated tables of README.md and docs/*.md from docs/runs (pst.eval.docs); then pst report
	$(PYTHON) scripts/docs_tables.py
	$(PYTHON) -m pst report docs/runs --out docs/report

bench: bench-rust bench-python  ## every benchmark of docs/BENCHMARKS.md, each printing pst against its baseline

bench-rust:  ## the transform kernels against a plain copy (cargo bench -p pst-transforms)
	cargo bench -p pst-transforms

bench-python: $(BENCH_DATASET)  ## benches/bench_*.py one after another (BENCHES, BENCH_ARGS pick and shrink)
	@set -e; for b in $(BENCHES); do echo "== $$b"; $(PYTHON) $$b $(BENCH_ARGS); done

$(BENCH_DATASET):
	$(PYTHON) -m pst collect --env rust-pusht --demos 200 --seed 0 --out $@
