# Every target that needs Python first brings .venv up to date with pyproject.toml,
# so on a fresh machine `make test` or `make reproduce` is the only command needed.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: install test reproduce lint bench clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	@touch $(STAMP)

test: install
	$(BIN)/python -m pytest

lint: install
	$(BIN)/ruff check .

reproduce: install
	$(BIN)/python -m pipeline reproduce --out outputs

bench: install
	$(BIN)/python -m pipeline bench

clean:
	rm -rf $(VENV) outputs/* build *.egg-info
