"""The GCBC baseline as a LeRobot policy: `--policy.type=gcbc`."""

from .configuration_gcbc import GcbcConfig

__all__ = ["GcbcConfig"]
