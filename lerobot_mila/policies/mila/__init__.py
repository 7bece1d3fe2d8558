"""MiLa as a LeRobot policy: `--policy.type=mila` (and the ablation `mila_noweight`)."""

from .configuration_mila import MilaConfig, MilaNoWeightConfig

__all__ = ["MilaConfig", "MilaNoWeightConfig"]
