# jaxgait's front door. Every target creates .venv and installs the package (editable,
# with its dev tools) on first use, through the .venv/.stamp target.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.stamp

.PHONY: install test test-slow test-all lint format bench clean friction-study radius-study codesign published

# `make friction-study QUICK=1` runs the tiny variant (sweeps/quick.toml), `DEEP=1` the
# deep one (sweeps/friction_study_deep.toml: longer searches, the electrical criterion).
STUDY_CONFIG := $(if $(QUICK),sweeps/quick.toml,$(if $(DEEP),sweeps/friction_study_deep.toml,sweeps/friction_study.toml))

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q -e ".[dev]"
	touch $(STAMP)

install: $(STAMP)

# The fast tier: every module's behaviour, the model against its oracles, gradients and
# errors. The slow tier (tests marked slow: the study and the CLI run in subprocesses,
# the installed package, notebooks, the documentation's examples, long derivative
# checks) runs in `make test-all`, which runs both, as CI does.
PYTEST := $(BIN)/python -m pytest -q -n 2 --dist loadfile --durations=15

test: $(STAMP)
	$(PYTEST) -m "not slow"

test-slow: $(STAMP)
	$(PYTEST) -m slow

test-all: test test-slow

lint: $(STAMP)
	$(BIN)/ruff check jaxgait jaxgait_cli tests benchmarks dev sweeps
	$(BIN)/ruff format --check jaxgait jaxgait_cli tests benchmarks dev sweeps

format: $(STAMP)
	$(BIN)/ruff format jaxgait jaxgait_cli tests benchmarks dev sweeps
	$(BIN)/ruff check --fix jaxgait jaxgait_cli tests benchmarks dev sweeps

# the benchmarks' own tools (the bench extra) on top of the dev install, once
BENCH_STAMP := $(VENV)/.stamp-bench
$(BENCH_STAMP): $(STAMP)
	$(BIN)/python -m pip install -q -e ".[dev,bench]"
	touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	$(BIN)/python benchmarks/run_all.py

friction-study: $(STAMP)
	$(BIN)/jaxgait study $(STUDY_CONFIG)

radius-study: $(STAMP)
	$(BIN)/jaxgait study sweeps/radius_study.toml

# knee radii by gradient, jointly with the gaits of 0.5, 1.0, 1.4 m/s (docs/exact.md)
codesign: $(STAMP)
	$(BIN)/python -m jaxgait.study.codesign --output results/codesign

# why the published numbers are higher (docs/model.md §8b): the study's procedure replayed,
# the optimum against the step length, the interpretive choices; run again to resume
published: $(STAMP)
	$(BIN)/python -m jaxgait.study.published_run --output docs/results/published

clean:
	rm -rf $(VENV) .pytest_cache build *.egg-info
