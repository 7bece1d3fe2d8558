"""Policies of the plugin; importing this package registers their configs with LeRobot."""

from lerobot_mila.policies import mila  # noqa: F401
