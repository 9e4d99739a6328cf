# h4 — the two commands:  make demo   |   make test
# Both set the workspace up first (make setup): .venv, pinned requirements, colcon build.

SHELL := /bin/bash
WITH_ENV := tools/with_env

.PHONY: setup demo test lint unit graph bench soak lock clean help

help:
	@echo "make demo   set up, then run the paper's typical move, record it and analyse the bag"
	@echo "            (CLOCK=lockstep: the drive owns time and steps with the controller)"
	@echo "make test   set up, then lint, check the format and the types (mypy strict), and run"
	@echo "            the whole test suite with the docstrings' examples"
	@echo "make setup  create .venv, install requirements.lock, colcon build (incremental)"
	@echo "make bench  run every benchmark and write BENCHMARKS.md (figures beside their goals)"
	@echo "            (BENCH=quick: shorter phases, about 15 minutes)"
	@echo "make soak   MINUTES (default 30) of random moves on the live graph, recorder on"
	@echo "make lock   regenerate requirements.lock from the current .venv"
	@echo "make clean  remove build/, install/ and log/ (keeps .venv)"

setup:
	@tools/setup.sh

CLOCK ?= realtime

demo: setup
	@$(WITH_ENV) python tools/demo.py --clock $(CLOCK)

test: setup
	@$(WITH_ENV) ruff check src test tools
	@$(WITH_ENV) ruff format --check src test tools
	@$(WITH_ENV) mypy
	@$(WITH_ENV) python -m pytest

BENCH ?= full
MINUTES ?= 30

bench: setup
	@$(WITH_ENV) python tools/bench_report.py --profile $(BENCH)

soak: setup
	@$(WITH_ENV) python tools/soak.py --minutes $(MINUTES)

lock:
	@{ sed -n '1,2p' requirements.lock; .venv/bin/python -m pip freeze --exclude-editable \
	  | .venv/bin/python tools/filter_lock.py; } > requirements.lock.new && mv requirements.lock.new requirements.lock

clean:
	rm -rf build install log
