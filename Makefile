# The one task runner: README, CI and developers all call these targets.
PYTHON ?= python

.PHONY: install develop test test-rust test-python bench

install:  ## install pst and its dependencies (builds the Rust extension)
	$(PYTHON) -m pip install "./crates/pst-py[test,bench]"

develop:  ## editable install for development: re-run after changing Rust code
	$(PYTHON) -m pip install --no-build-isolation --no-deps -e ./crates/pst-py

test: test-rust test-python  ## the whole test suite

test-rust:
	cargo test --release

test-python:
	$(PYTHON) -m pytest
