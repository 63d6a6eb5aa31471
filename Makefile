# The two commands of the quick start: `make demo` and `make test`.
VENV ?= .venv
STAMP := $(VENV)/.installed

.PHONY: demo test setup bench lint

$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh

setup: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/crystalbox demo --force

test: $(STAMP)
	$(VENV)/bin/python -m pytest

bench: $(STAMP)
	$(VENV)/bin/python benchmarks/run_all.py

# The layer contracts of pyproject.toml (also run by the tests).
lint: $(STAMP)
	$(VENV)/bin/python scripts/lint_imports.py
