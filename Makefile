# Two entry points: `make demo` (the paper study through the node graph) and `make test`.
# Both set up .venv from requirements.txt (once; again only when it changes) and build the
# workspace with colcon, so they work on a fresh Debian 12 / Python 3.11 machine without ROS.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
PKGS := $(wildcard src/*/package.xml)
SRCS := $(shell find src -name '*.py' -o -name '*.yaml' -o -name 'setup.cfg' -o -name 'package.xml' 2>/dev/null)
BUILT := install/.built

.PHONY: setup build test lint demo study bench clean

setup: $(STAMP)

$(STAMP): requirements.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.txt
	@touch $@

build: $(BUILT)

$(BUILT): $(STAMP) $(SRCS)
	source $(BIN)/activate && colcon --log-base build/log build --symlink-install \
		--base-paths src --build-base build --install-base install \
		--event-handlers console_direct- summary- >/dev/null
	@touch $@

lint: $(STAMP)
	$(BIN)/ruff check src tests $(wildcard bench tools)
	$(BIN)/mypy

test: build lint
	source $(BIN)/activate && source install/setup.bash && python -m pytest -q

study: build
	source $(BIN)/activate && source install/setup.bash && python -m hazard_core.study paper

# The paper study through the graph, recorded into bags/paper_binary and bags/paper_ternary,
# and the report drawn from those bags (bags/report.md and the PNG figures beside it).
demo: build
	rm -rf bags/paper_binary bags/paper_ternary
	source $(BIN)/activate && source install/setup.bash && hazard run paper --record bags/paper \
		&& hazard report bags/paper_binary bags/paper_ternary --out bags

bench: build
	source $(BIN)/activate && source install/setup.bash && python bench/core.py && python bench/graph.py \
		&& python bench/bags.py

clean:
	rm -rf build install log
