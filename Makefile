# Two entry points for a fresh machine: `make demo` and `make test`. Both create .venv and install.
# `make test-fast` skips the few slow tests while developing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-fast fuzz lint install clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev,bodies]"
	# the second body (myolegs22) is built from MyoAssist's packages; --no-deps: assist-sim asks for mujoco<3.12,
	# and its export runs on the mujoco 4.0.1 reflexdsl pins (envs/build.py, docs/MODEL.md)
	$(BIN)/pip install -q --no-deps assist-sim==1.0.0 myo-sim==0.2.3
	$(BIN)/reflexdsl body build myolegs22
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/reflexdsl check topologies/h0918_rs2.reflex
	$(BIN)/reflexdsl compile topologies/h0918_rs2.reflex --emit summary
	$(BIN)/reflexdsl render topologies/h0918_rs2.reflex --out out/demo/h0918_rs2.png
	MUJOCO_GL=egl $(BIN)/reflexdsl walk topologies/h0918_rs2.reflex --params topologies/h0918_rs2.speed1.2.params.json \
	  --speed 1.2 --duration 25 --sto out/demo/walk.sto --video out/demo/walk.mp4 --analyze out/demo/analysis
	$(BIN)/reflexdsl evaluate policies/residual_h0918_rs2_speed1.2 --episodes 3
	MUJOCO_GL=egl $(BIN)/reflexdsl protocol protocols/quick.toml --out out/demo/quick --no-progress

test: $(STAMP)
	@$(BIN)/python -m reflexdsl.bench.machine
	$(BIN)/ruff check reflexdsl envs agents tests examples
	MUJOCO_GL=egl $(BIN)/pytest

# the development loop: everything but the tests marked `slow` (pyproject.toml lists the marker)
test-fast: $(STAMP)
	@$(BIN)/python -m reflexdsl.bench.machine
	MUJOCO_GL=egl $(BIN)/pytest -m "not slow"

# a nightly-size run of the property/fuzz tests (tests/test_reliability*.py):
# 2 000 examples per property instead of CI's 25
fuzz: $(STAMP)
	REFLEXDSL_FUZZ_EXAMPLES=2000 MUJOCO_GL=egl $(BIN)/pytest tests/test_reliability*.py -k "fuzz or any_text or mutated" -q

lint: $(STAMP)
	$(BIN)/ruff check reflexdsl envs agents tests examples

clean:
	rm -rf $(VENV) out .pytest_cache
