"""MiLa (Meta-Imitation Learning with Adaptive Dynamical Primitives) for LeRobot.

Importing the package registers what the plugin offers with LeRobot: the ``mila_panda`` env
(and its gymnasium ids).
"""

from lerobot_mila import envs  # noqa: F401  (registers EnvConfig and gym ids)
from lerobot_mila import policies  # noqa: F401  (registers the mila policy configs)
