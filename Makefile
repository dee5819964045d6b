# gearcan: `make demo` and `make test` are the two quick-start commands; both set up .venv when missing.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: install demo test lint typecheck unit vm bench perf clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

demo: $(STAMP)
	$(PY) -m gearcan demo

lint: $(STAMP)
	$(PY) -m ruff check gearcan tests
	$(PY) -m ruff format --check gearcan tests

typecheck: $(STAMP)
	$(PY) -m mypy gearcan/core

unit: $(STAMP)
	$(PY) -m pytest tests -m "not vm"

vm: $(STAMP)
	$(PY) -m pytest tests -m vm

test: lint typecheck $(STAMP)
	$(PY) -m pytest tests

bench: $(STAMP)
	$(PY) -m gearcan bench --suite quick

perf: $(STAMP)
	$(PY) -m gearcan perf

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache build *.egg-info
