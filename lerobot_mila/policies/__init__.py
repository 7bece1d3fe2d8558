"""Policies of the plugin; importing this package registers their configs with LeRobot:
mila and mila_noweight, and the paper's baseline gcbc."""

from lerobot_mila.policies import gcbc, mila  # noqa: F401
