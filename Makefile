# mm_drake: a fresh clone with only Python 3.11 needs nothing but `make demo` and `make test`.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed-stamp
PIP_INSTALL := $(BIN)/python -m pip install --quiet -c constraints.txt

.PHONY: install demo test test-slow lint docs wheel bench tutorials

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip==26.0.1
	$(PIP_INSTALL) -e '.[dev]'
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

# The API reference from the docstrings; a warning is an error.
docs: install
	rm -rf out/docs/api
	PYTHONWARNINGS=error::UserWarning $(BIN)/pdoc --docformat google -o out/docs/api mm_drake

# The wheel, into dist/ (CI installs it into a clean venv and uses it from outside the repo).
wheel: install
	rm -rf dist
	$(BIN)/python -m pip wheel --quiet --no-deps -c constraints.txt -w dist .

bench: install
	$(BIN)/python benchmarks/bench.py --out benchmarks/results.json

tutorials: install
	$(BIN)/python tutorials/run_tutorials.py --out out/tutorials
