"""Policies of the plugin; importing this package registers their configs with LeRobot:
mila and mila_noweight, and the paper's baselines gcbc and maml."""

from lerobot_mila.policies import gcbc, maml, mila  # noqa: F401
