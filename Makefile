# The one task runner: README, CI and developers all call these targets (`make help` lists them).
PYTHON ?= python
# `make bench-python BENCHES=benches/bench_dataset.py BENCH_ARGS="--episodes 20"` runs one, smaller.
BENCHES ?= $(sort $(wildcard benches/bench_*.py))
BENCH_ARGS ?=
# bench_lambda_coverage.py's dataset: the main job's cached demonstrations, or collected here.
BENCH_DATASET := data/rust-pusht-200-0.mcap

.DEFAULT_GOAL := help
.PHONY: help install develop test test-all test-rust test-python test-python-all lint docs bench bench-rust bench-python

help:  ## this list
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | sed -E 's/:.*## /\t/' | expand -t 18

install:  ## install pst and its dependencies (builds the Rust extension), with the test, bench and lint tools
	$(PYTHON) -m pip install "./crates/pst-py[test,bench,lint]"

develop:  ## editable install for development: re-run after changing Rust code
	$(PYTHON) -m pip install --no-build-isolation --no-deps -e ./crates/pst-py

test: test-rust test-python  ## the default suite: cargo test and pytest without the tests marked slow
test-all: test-rust test-python-all  ## every test: the default suite and the slow tests (minutes each)

test-rust:  ## cargo test of the pure crates (release: the sim tests run thousands of steps)
	cargo test --release

test-python:  ## pytest without the slow tests (pytest.ini deselects them)
	$(PYTHON) -m pytest

test-python-all:  ## pytest with the slow tests
	$(PYTHON) -m pytest -m "slow or not slow"

# The cargo checks build in the dev profile (target/debug), the tests in release: neither
# invalidates the other's artefacts, and clippy and rustdoc share the dependencies' metadata.
lint:  ## rustfmt, clippy and rustdoc with warnings as errors; ruff lint and format; the stub against the extension
	cargo fmt --all --check
	cargo clippy --workspace --all-targets -- -D warnings
	RUSTDOCFLAGS="-D warnings" cargo doc --workspace --no-deps
	$(PYTHON) -m ruff check .
	$(PYTHON) -m ruff format --check .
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
