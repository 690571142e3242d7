# hrcsim: set up, reproduce the study, test, benchmark.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
N ?= 40
# The study under reproduce runs the event backend: on 2 CPU cores dynamics=mjx (the
# default of hrcsim) about doubles its time (docs/mjx.md). make reproduce DYN=mjx for the MJX room.
DYN ?= event
# The paper's study runs in its own simulation world (the 2022 simulator); WORLD=kitting for the user-study room.
WORLD ?= sim2022

.PHONY: setup reproduce test test-fast bench clean

$(STAMP): requirements.lock pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q -r requirements.lock
	$(BIN)/python -m pip install -q --no-deps --no-build-isolation -e .
	touch $(STAMP)

setup: $(STAMP)

# The paper's 9 human cells x 3 planners at N humans per cell; prints the tables.
reproduce: $(STAMP)
	$(BIN)/hrcsim study scenario=$(WORLD) n_humans=$(N) dynamics=$(DYN) out=results/study_$(WORLD)_N$(N)

test: $(STAMP)
	$(BIN)/python -m pytest -q -n 2

# The tests not marked slow (those of about 4 s or more each are; make test runs them all), on two workers.
test-fast: $(STAMP)
	$(BIN)/python -m pytest -q -n 2 -m "not slow"

bench: $(STAMP)
	$(BIN)/python -m benchmarks run

clean:
	rm -rf $(VENV) .pytest_cache
