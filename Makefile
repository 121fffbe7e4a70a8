# pilotclone: `make run` (set up + main job) and `make test` (set up + tests); each creates .venv.
PYTHON ?= python3
FEATURES ?= dcm20
RUN_OPTS ?=
VENV := .venv
BIN := $(VENV)/bin
# what the run needs (the package and its dependencies), and on top of it what the tests and the
# linters need (the dev and ray extras): `make run` installs only the first (about 25 s less)
RUN_STAMP := $(VENV)/.installed-run
STAMP := $(VENV)/.installed

.PHONY: run test test-slow bench lint clean

$(RUN_STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	# CPU build of PyTorch from the pinned wheel first; an unpinned torch pulls a multi-GB CUDA build
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e .
	touch $(RUN_STAMP)

$(STAMP): $(RUN_STAMP)
	$(BIN)/pip install --quiet -e ".[dev,ray]"
	touch $(STAMP)

# demonstrations -> behaviour cloning -> critical error -> 4 Limit-DAgger iterations -> transfer
# -> evaluation -> robustness -> report (runs/default/report.html); up-to-date stages are skipped, an
# interrupted one continues (docs/pipeline.md). RUN_OPTS: more options, e.g. "--set KEY=VALUE".
run: $(RUN_STAMP)
	$(BIN)/pilotclone run --profile quick --out runs/default --resume \
		--set train.features=$(FEATURES) $(RUN_OPTS)

test: $(STAMP)
	$(BIN)/python -m pytest

test-slow: $(STAMP)
	$(BIN)/python -m pytest -m slow

bench: $(RUN_STAMP)
	$(BIN)/python benchmarks/bench_sim.py
	$(BIN)/python benchmarks/bench_demos.py
	$(BIN)/python benchmarks/bench_policy.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/ruff format --check src tests benchmarks examples
	# the layers of docs/architecture.md and no module cycles (pyproject.toml, [tool.importlinter])
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) runs
