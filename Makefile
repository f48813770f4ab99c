# mm_drake: a fresh clone with only Python 3.11 needs nothing but `make demo` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp

.PHONY: install demo test test-slow lint bench tutorials

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip==26.0.1
	$(BIN)/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: install
	$(BIN)/mm-drake run approach_slide_leave --out out/approach_slide_leave

test: install
	$(BIN)/pytest -q -m "not slow" -n 2

test-slow: install
	$(BIN)/pytest -q -m slow -n 2

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench: install
	$(BIN)/python benchmarks/bench.py --out benchmarks/results.json

tutorials: install
	$(BIN)/python tutorials/run_tutorials.py --out out/tutorials
