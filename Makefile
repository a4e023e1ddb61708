# cmd-bench -- developer entry points. `make demo` and `make test` are the quick start.
#
# Every target that runs Python depends on `venv`, which builds .venv on a fresh clone.

SHELL := /bin/bash
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
# torch goes in FIRST and pinned: on a machine with the CPU wheel on disk this resolves to the
# CPU build; a bare `torch` requirement (pulled in by stable-baselines3) would download a
# multi-GB CUDA build from PyPI.
TORCH_SPEC ?= torch==2.13.0
PYTEST_WORKERS ?= 2

# Headless MuJoCo rendering; use `make ... MUJOCO_GL=osmesa` where EGL is unavailable.
export MUJOCO_GL ?= egl

.PHONY: help venv demo test test-slow bench figures check-paper

help:
	@echo "make demo         the baselines scored by the evaluation harness on the smoke suite, and their leaderboard (< 2 min)"
	@echo "make test         fast test suite (-m 'not slow', $(PYTEST_WORKERS) workers)"
	@echo "make test-slow    the slow-marked tests only"
	@echo "make bench        run every benchmarks/*.py script"
	@echo "make figures      regenerate the paper-figure reproductions"
	@echo "make check-paper  check the model against the paper's printed numbers"
	@echo "make venv         create/refresh .venv (automatic for the targets above)"

venv: $(STAMP)

$(VPY):
	$(PYTHON) -m venv $(VENV)

# Reinstall only when pyproject.toml changes (or the stamp is missing, e.g. a hand-made .venv).
$(STAMP): pyproject.toml | $(VPY)
	$(VPY) -m pip install --upgrade pip
	$(VPY) -m pip install '$(TORCH_SPEC)'
	$(VPY) -m pip install -e '.[test]'
	touch $@

demo: venv
	$(VENV)/bin/cmd-bench demo

# pytest's exit code is the recipe's exit code, so make fails on any failure -- including exit
# code 5, "no tests collected": a run that tests nothing must not pass. Do not add `|| true`
# or `-` in front of these lines.
test: venv
	$(VPY) -m pytest -m "not slow" -n $(PYTEST_WORKERS) -q

test-slow: venv
	$(VPY) -m pip install -q -e '.[test,ray]'   # ray: the Ray backend of cmd-bench sweep
	$(VPY) -m pytest -m slow -n $(PYTEST_WORKERS) -q

bench: venv
	$(VENV)/bin/cmd-bench bench

figures: venv
	$(VENV)/bin/cmd-bench figures

check-paper: venv
	$(VENV)/bin/cmd-bench check-paper
