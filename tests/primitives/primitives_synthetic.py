"""Synthetic demonstrations for the primitives tests: minimum-jerk motions with a lift, sampled
at 10 Hz like the project's demos (end-effector xyz in metres). Imported by the tests (this
folder is on sys.path under pytest's default import mode) and by conftest.py."""

from __future__ import annotations

import numpy as np

DT = 0.1


def minimum_jerk(start, goal, n: int) -> np.ndarray:
    s = np.linspace(0.0, 1.0, n)[:, None]
    return np.asarray(start) + (np.asarray(goal) - np.asarray(start)) * (10 * s**3 - 15 * s**4 + 6 * s**5)


def lifted_motion(start, goal, n: int, lift: float = 0.08) -> np.ndarray:
    """A reach/place-like motion: minimum jerk plus a vertical arc that is zero at both ends."""
    s = np.linspace(0.0, 1.0, n)
    out = minimum_jerk(start, goal, n)
    out[:, 2] += lift * np.sin(np.pi * s) ** 2
    return out


def skill_demo_set(rng: np.random.Generator, n_demos: int = 7) -> dict[str, list[np.ndarray]]:
    """Per skill: 1 demo for the DMP, the rest for the covariance; starts, goals and lengths vary."""
    base = {
        "reach": (np.array([0.30, 0.00, 0.40]), np.array([0.55, 0.10, 0.05]), 25, 0.08),
        "place": (np.array([0.55, 0.10, 0.05]), np.array([0.60, -0.20, 0.15]), 22, 0.10),
        "approach": (np.array([0.60, -0.20, 0.15]), np.array([0.50, -0.20, 0.02]), 14, 0.03),
        "push": (np.array([0.50, -0.20, 0.02]), np.array([0.65, -0.20, 0.02]), 20, 0.0),
    }
    demos = {}
    for name, (start, goal, n, lift) in base.items():
        out = []
        for _ in range(n_demos):
            a = start + rng.normal(0.0, 0.02, 3)
            b = goal + rng.normal(0.0, 0.02, 3)
            if name == "push":  # a push stays at the height it started at
                b[2] = a[2] + rng.normal(0.0, 3e-4)
            m = n + int(rng.integers(-3, 4))
            out.append(lifted_motion(a, b, m, lift) + rng.normal(0.0, 2e-4, (m, 3)))
        demos[name] = out
    return demos
