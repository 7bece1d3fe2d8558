"""Input checks shared by the primitives: every failure is a ValueError that names the argument,
what was wrong and, where it helps, what to do."""

from __future__ import annotations

import numpy as np
import torch


def as_demo(demo, name: str = "demo", dim: int | None = None, min_samples: int = 2) -> np.ndarray:
    """A demonstration as a float64 array (n_samples, dim), checked for shape and finiteness."""
    try:
        array = np.asarray(demo, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise ValueError(f"{name} must be an array of positions (n_samples, dim): {err}") from None
    if array.ndim != 2:
        raise ValueError(
            f"{name} must have shape (n_samples, dim), got an array of shape {array.shape}"
        )
    if dim is not None and array.shape[1] != dim:
        raise ValueError(f"{name} has {array.shape[1]} dimensions, expected {dim}")
    if array.shape[0] < min_samples:
        raise ValueError(f"{name} has {array.shape[0]} samples, at least {min_samples} are needed")
    bad = ~np.isfinite(array)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise ValueError(
            f"{name} contains {int(bad.sum())} non-finite value(s) (first at sample {row}, "
            f"dimension {col}: {array[row, col]}); clean or drop the demonstration"
        )
    return array


def check_dt(dt: float, name: str = "dt") -> float:
    dt = float(dt)
    if not np.isfinite(dt) or dt <= 0:
        raise ValueError(f"{name} must be a finite time step > 0 (seconds), got {dt}")
    return dt


def check_durations(tau: torch.Tensor, name: str = "tau") -> None:
    # One host sync per call; cheap next to a rollout, and a silent negative duration would
    # otherwise play the primitive backwards.
    if not torch.isfinite(tau).all():
        raise ValueError(f"{name} (durations) contains non-finite values")
    if (tau <= 0).any():
        raise ValueError(
            f"{name} (durations) must be > 0 seconds; got min {tau.min().item():.4g}. "
            "A network predicting durations should map its output through softplus or exp."
        )


def check_finite(tensor: torch.Tensor, name: str) -> None:
    if not torch.isfinite(tensor).all():
        raise ValueError(f"{name} contains non-finite values")


def check_last_dim(tensor: torch.Tensor, dim: int, name: str) -> None:
    if tensor.ndim == 0 or tensor.shape[-1] != dim:
        raise ValueError(
            f"{name} must end with the trajectory dimension {dim}, got shape {tuple(tensor.shape)}"
        )


def broadcast_or_raise(shapes: dict[str, tuple[int, ...]]) -> torch.Size:
    """torch.broadcast_shapes with an error that lists which arguments disagree."""
    try:
        return torch.broadcast_shapes(*shapes.values())
    except RuntimeError:
        listed = ", ".join(f"{k} {tuple(v)}" for k, v in shapes.items())
        raise ValueError(f"shapes do not broadcast together: {listed}") from None
