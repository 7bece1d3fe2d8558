"""The MAML baseline as a LeRobot policy: `--policy.type=maml`."""

from .configuration_maml import MamlConfig

__all__ = ["MamlConfig"]
