# Set-up is two commands: `make run` (the main job) and `make test`.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin

.PHONY: venv run test demo speed clean

# Reinstalled when pyproject.toml or constraints.txt changes (new or changed dependencies; removed ones stay: make clean).
$(BIN)/activate-done: pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	# The CPU build of torch from local disk, before anything can pull a CUDA build.
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -c constraints.txt -e ".[forecast,agents,dev]"
	touch $@

venv: $(BIN)/activate-done

run: venv
	$(BIN)/python benchmarks/robustness.py

demo: venv  # docs/demo.gif: three planners on test seed 1000 at 30% misses
	$(BIN)/python -m agents.demo --agents forecast_mpc_constant_velocity forecast_mpc_constant_velocity_coast \
		forecast_mpc_crowdmac_tracks --labels "constant velocity" "coasting tracker" "CrowdMAC + tracker" \
		--seed 1000 --miss-rate 0.3 --out docs/demo.gif

test: venv
	$(BIN)/python -m pytest -q

speed: venv
	# The constraints keep the packages the results depend on where they are; jupedsim itself is not pinned.
	$(BIN)/pip install -q -c constraints.txt -e ".[bench]"
	$(BIN)/python benchmarks/speed.py

clean:
	rm -rf $(VENV) .pytest_cache
