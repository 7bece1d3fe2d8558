# Two entry points for a newcomer; each does the setup first when it is missing.
#   make demo   the main job on a small built-in default
#   make test   the test suite
.PHONY: setup demo test bench
VENV := .venv
STAMP := $(VENV)/.installed

setup: $(STAMP)

# Re-runs only when pyproject.toml changes, so a second `make` takes seconds.
$(STAMP): pyproject.toml scripts/setup.sh
	bash scripts/setup.sh
	touch $(STAMP)

demo: $(STAMP)
	MUJOCO_GL=egl $(VENV)/bin/lerobot-mila-demo

test: $(STAMP)
	MUJOCO_GL=egl HF_HUB_OFFLINE=1 HF_HUB_DISABLE_XET=1 $(VENV)/bin/python -m pytest -q tests

bench: $(STAMP)
	MUJOCO_GL=egl $(VENV)/bin/python -m benchmarks
