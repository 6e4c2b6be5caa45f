# Set-up and the main jobs. `make train` and `make test` work on a fresh machine.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: install train test docs bench clean

$(STAMP): setup.cfg pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first: the CPU wheel; a bare `torch` requirement would pull a CUDA build. constraints.txt
	# pins the versions the published figures were made with (docs/guide/reproducibility.md).
	$(PY) -m pip install -q -c constraints.txt "torch==2.13.0"
	$(PY) -m pip install -q -c constraints.txt -e ".[test,zoo,video,soundspaces,bench,tune,docs,cluster]"
	touch $(STAMP)

install: $(STAMP)

train: $(STAMP)
	$(VENV)/bin/sb3-davnav quickstart

# Lint and type-check first, so CI fails on either; -q comes from pyproject.toml (a second
# -q would hide pytest's "N passed" line). All tests run, the slow ones (marked `slow`) too.
# Then the docs are built with warnings as errors (a broken link or a stale API entry fails).
test: $(STAMP)
	$(PY) -m ruff check sb3_davnav tests examples tools docs/conf.py docs/_ext
	$(PY) -m mypy sb3_davnav tests
	$(PY) -m pytest -n 2
	$(PY) -m sphinx -E -W --keep-going -q -b dummy docs docs/_build/dummy

# The documentation site, HTML in docs/_build/html (warnings are errors here too).
docs: $(STAMP)
	$(PY) -m sphinx -W --keep-going -q -b html docs docs/_build/html
	@echo "docs/_build/html/index.html"

bench: $(STAMP)
	$(VENV)/bin/sb3-davnav bench all

clean:
	rm -rf $(VENV) build *.egg-info docs/_build
