"""Suite-wide settings, applied before any test module imports LeRobot or MuJoCo."""

import atexit
import os
import shutil
import tempfile

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_DISABLE_XET", "1")
os.environ.setdefault("HF_HUB_OFFLINE", "1")  # hub tests switch it off for themselves only
# Caches that LeRobot and datasets write go to a throw-away place, not the user's home.
if "HF_HOME" not in os.environ:
    os.environ["HF_HOME"] = tempfile.mkdtemp(prefix="lerobot_mila_tests_hf_")
    atexit.register(shutil.rmtree, os.environ["HF_HOME"], ignore_errors=True)
os.environ.setdefault("HF_LEROBOT_HOME", os.path.join(os.environ["HF_HOME"], "lerobot"))
