"""The mathematical core of MiLa: batched differentiable DMPs, their fitting from one
demonstration, GMR covariance functions, the skill repertoire and the covariance-weighted
trajectory loss. Torch, NumPy, SciPy and scikit-learn only: no environment, no LeRobot."""

from .covariance import SkillCovariance
from .dmp import DMP, DMPBasis, DMPConfig, cubic_lookup, hermite_coefficients
from .fitting import FIT_METHODS, FitReport, evaluate_fit, fit_dmp
from .loss import covariance_weighted_loss, skill_windows
from .segmentation import Segmentation, Segmenter, segment_demo
from .repertoire import (
    DEFAULT_SKILL_SPECS,
    ConcatenatedRollout,
    SkillRepertoire,
    SkillSpec,
    parse_skill_specs,
)

__all__ = [
    "DEFAULT_SKILL_SPECS",
    "DMP",
    "DMPBasis",
    "DMPConfig",
    "FIT_METHODS",
    "ConcatenatedRollout",
    "FitReport",
    "SkillCovariance",
    "SkillRepertoire",
    "Segmentation",
    "Segmenter",
    "SkillSpec",
    "covariance_weighted_loss",
    "evaluate_fit",
    "fit_dmp",
    "cubic_lookup",
    "hermite_coefficients",
    "parse_skill_specs",
    "segment_demo",
    "skill_windows",
]
