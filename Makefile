# dynfm: `make demo` (set-up + the main job) and `make test` (the test suite), from nothing.
PYTHON ?= python3
VENV   ?= .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.installed
export DYNFM_MIRROR ?= $(abspath ../shared/mirror)

.PHONY: install demo test lint bench clean chromium publish

$(STAMP): pyproject.toml constraints.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -c constraints.txt -e '.[dev,distributed]'
	touch $(STAMP)

install: $(STAMP)

# Chromium for the leaderboard's browser test (Debian package; installed only where missing).
chromium:
	@command -v chromium >/dev/null 2>&1 || command -v chromium-browser >/dev/null 2>&1 || \
	  { (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null) || \
	    echo "warning: could not install chromium; the browser test will be skipped"; }

demo: $(STAMP)
	$(PY) -m dynfm.demo

test: $(STAMP) chromium
	$(VENV)/bin/ruff check src tests perf
	$(VENV)/bin/lint-imports --no-cache
	$(PY) -m pytest -q -p no:cacheprovider

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests perf
	$(VENV)/bin/lint-imports --no-cache

bench: $(STAMP)
	$(PY) perf/bench_data.py

# The published leaderboard: every built-in model on benchmark/quick.yaml and
# benchmark/ip02-fewshot.yaml, and the fine-tuning budget study benchmark/ft-budget.yaml for the
# models it compares, into leaderboard/results/; then the leaderboard and the README's results
# block. Hours on a 2-core CPU (`dynfm bench plan --protocol quick` prints the matrix); every run
# is appended as it finishes, so an interrupted `make publish` resumes where it stopped. Run
# nothing else meanwhile: the trained models' budgets are wall-clock seconds.
# PUBLISH_MODELS: the built-ins whose class says `published = True` (dynfm.models.catalog; a test checks it):
# the first recipe's fm-pre-r1 / fm-ft-r1 (their committed results) and the second recipe's fm-pre / fm-ft
# (whose protocols, quick-steps and ip02-fewshot-steps, are not in this loop yet).
# BUDGET_MODELS: the models of the ft-budget study, which is a study of the first recipe (fm-ft-r1).
PUBLISH_MODELS ?= persistence parrot oracle lr fm-pre-r1 fm-pre fm-pre-control fm-pre-mech fnn st fm-ft-r1 fm-ft fm-ft-control
BUDGET_MODELS ?= fm-ft-r1 st fnn lr fm-pre-r1 persistence
PUBLISH_WORKERS ?= 2
publish: $(STAMP)
	for p in quick ip02-fewshot; do for m in $(PUBLISH_MODELS); do \
	  $(VENV)/bin/dynfm bench run --model $$m --protocol $$p --workers $(PUBLISH_WORKERS) --no-progress || exit 1; \
	done; done
	for m in $(BUDGET_MODELS); do \
	  $(VENV)/bin/dynfm bench run --model $$m --protocol ft-budget --workers $(PUBLISH_WORKERS) --no-progress || exit 1; \
	done
	$(VENV)/bin/dynfm leaderboard build --readme README.md --strict

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
