# The two commands of the README: `make reproduce` (the main job) and `make test`.
# Each creates the virtual environment in .venv on first use and installs environment.txt
# and the package into it.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: reproduce reproduce-smoke test lint venv clean

venv: $(VENV)/.installed

$(VENV)/.installed: environment.txt pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet -r environment.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	touch $@

reproduce: $(VENV)/.installed
	$(BIN)/mowerlib reproduce

reproduce-smoke: $(VENV)/.installed
	$(BIN)/mowerlib reproduce --smoke

lint: $(VENV)/.installed
	$(BIN)/ruff check .

test: $(VENV)/.installed
	$(BIN)/ruff check .
	$(BIN)/python -m pytest

clean:
	rm -rf $(VENV)
