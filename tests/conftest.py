"""Suite-wide settings, applied before any test module imports LeRobot or MuJoCo."""

import os
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_DISABLE_XET", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")  # hub tests switch it off for themselves only
# Caches that LeRobot and datasets write go to a throw-away place, not the user's home.
os.environ.setdefault("HF_HOME", tempfile.mkdtemp(prefix="lerobot_mila_tests_hf_"))
os.environ.setdefault("HF_LEROBOT_HOME", os.path.join(os.environ["HF_HOME"], "lerobot"))
