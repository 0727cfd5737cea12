# legnav_jax: `make test` and `make train ROBOT=spot` set everything up themselves.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
ROBOT ?= spot
SIM ?= kinematic
NOISE ?= none
STEPS ?=
CONTROLLER ?= raibert
TRAIN_ARGS ?=
# pytest workers; a test file runs whole in one worker, so its cached rollouts are shared.
# Three on two cores: one worker's single-threaded tracing overlaps the others' XLA work
# (whole suite on a 2-core CPU, cold compilation cache: 2 workers 981 s, 3 889 s, 4 1004 s).
TEST_WORKERS ?= 3

.PHONY: venv test lint train rma eval bench clean

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e '.[test]'
	touch $@

venv: $(VENV)/.installed

lint: venv
	$(VENV)/bin/ruff check legnav_jax tests experiments
	$(VENV)/bin/ruff format --check legnav_jax tests experiments

test: venv lint
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

train: venv
	$(PY) -m legnav_jax.train --robot $(ROBOT) --sim $(SIM) --noise $(NOISE) \
		--controller $(CONTROLLER) $(if $(STEPS),--total-steps $(STEPS),) $(TRAIN_ARGS)

# The RMA walking policy of ROBOT, both phases (runs/rma_$(ROBOT)/rma_policy.msgpack).
RMA_ARGS ?=
rma: venv
	$(PY) -m legnav_jax.rma train --robot $(ROBOT) $(RMA_ARGS)

bench: venv
	$(PY) -m legnav_jax.bench kinematic

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
