# Two entry points for a newcomer; each does the setup first when it is missing.
#   make demo   the main job on a small built-in default
#   make test   the test suite
.PHONY: setup demo test
VENV := .venv

# scripts/setup.sh is idempotent: it returns in seconds when nothing changed.
setup:
	@bash scripts/setup.sh

demo: setup
	MUJOCO_GL=egl $(VENV)/bin/lerobot-mila-demo

test: setup
	MUJOCO_GL=egl HF_HUB_OFFLINE=1 HF_HUB_DISABLE_XET=1 $(VENV)/bin/python -m pytest -q tests
