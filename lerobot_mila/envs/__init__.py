"""The MuJoCo Franka Panda benchmark: env, task logic, disturbances and LeRobot EnvConfig.

Importing this package registers one gymnasium id per variant and the ``mila_panda`` EnvConfig.
"""

import gymnasium as gym

from lerobot_mila.envs.configuration import MilaPandaEnvConfig, gym_id_for
from lerobot_mila.envs.panda_env import AGENT_POS_NAMES, VARIANTS, WORKSPACE, MilaPandaEnv

for _variant in VARIANTS:
    if gym_id_for(_variant) not in gym.registry:
        gym.register(
            id=gym_id_for(_variant),
            entry_point="lerobot_mila.envs.panda_env:MilaPandaEnv",
            max_episode_steps=300,
            kwargs={"task": _variant},
        )

__all__ = ["AGENT_POS_NAMES", "VARIANTS", "WORKSPACE", "MilaPandaEnv", "MilaPandaEnvConfig", "gym_id_for"]
