"""Import shim: LeRobot auto-imports installed distributions named ``lerobot_policy_*`` by a
module of the same name; importing this registers everything lerobot_mila offers."""

import lerobot_mila  # noqa: F401  (registration happens on import)
