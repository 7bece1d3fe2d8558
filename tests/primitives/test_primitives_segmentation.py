"""Segmentation of an unsegmented demo by the repertoire (primitives.segment_demo)."""

from __future__ import annotations

import numpy as np
import pytest
from primitives_synthetic import DT, lifted_motion

from lerobot_mila.primitives import segment_demo


def chained_demo(rng: np.random.Generator, lengths: list[int], hold: int = 6) -> np.ndarray:
    """reach, place, approach, push played one after the other (each from where the last ended),
    then the hand holds still: an unsegmented demo with known boundaries."""
    points = [np.array([0.30, 0.00, 0.40]), np.array([0.55, 0.10, 0.05]), np.array([0.60, -0.20, 0.15]),
              np.array([0.50, -0.20, 0.02]), np.array([0.65, -0.20, 0.02])]
    points = [p + rng.normal(0.0, 0.02, 3) for p in points]
    points[4][2] = points[3][2]  # the push stays at its height
    lifts = [0.08, 0.10, 0.03, 0.0]
    pieces = []
    for c, n in enumerate(lengths):
        # Each skill's motion without its last sample: the next one starts there.
        pieces.append(lifted_motion(points[c], points[c + 1], n + 1, lifts[c])[:-1])
    pieces.append(np.repeat(points[4][None], hold, axis=0))
    return np.concatenate(pieces) + rng.normal(0.0, 2e-4, (sum(lengths) + hold, 3))


@pytest.mark.parametrize("lengths", [[25, 22, 14, 20], [20, 27, 12, 24], [29, 18, 16, 17]])
def test_the_boundaries_of_a_chained_demo_are_found(repertoire, lengths):
    demo = chained_demo(np.random.default_rng(sum(lengths)), lengths)
    found = segment_demo(repertoire, demo)
    true = np.cumsum([0, *lengths])
    assert np.abs(np.asarray(found.boundaries) - true).max() <= 1, (found.boundaries, true.tolist())
    np.testing.assert_allclose(found.durations(DT), np.asarray(lengths) * DT, atol=2 * DT)


def test_boundaries_far_from_the_skills_mean_durations_are_found(repertoire):
    # Twice the reach's usual length, half the push's: the durations are not pulled to the means.
    lengths = [44, 22, 14, 11]
    demo = chained_demo(np.random.default_rng(7), lengths)
    found = segment_demo(repertoire, demo)
    assert np.abs(np.asarray(found.boundaries) - np.cumsum([0, *lengths])).max() <= 1, found.boundaries


def test_a_regrasp_costs_far_more_than_the_median_demo(repertoire):
    # What --policy.max_segmentation_cost_ratio (5) leaves out of meta-training: a demo where the
    # hand reached, backed off and reached again has no one-pass-per-skill segmentation.
    rng = np.random.default_rng(3)
    clean = [segment_demo(repertoire, chained_demo(rng, [25, 22, 14, 20])).cost for _ in range(5)]
    demo = chained_demo(rng, [25, 22, 14, 20])
    grasp = demo[24]
    backed_off = grasp + np.array([0.06, -0.05, 0.10])
    regrasp = np.concatenate([lifted_motion(grasp, backed_off, 12, 0.0), lifted_motion(backed_off, grasp, 15)])
    regrasped = np.concatenate([demo[:25], regrasp, demo[25:]])
    cost = segment_demo(repertoire, regrasped).cost
    assert max(clean) < 2 * np.median(clean), clean
    assert cost > 5 * np.median(clean), (cost, clean)


def test_a_demo_too_short_for_the_skills_is_refused(repertoire):
    demo = chained_demo(np.random.default_rng(0), [3, 3, 2, 2], hold=0)
    with pytest.raises(ValueError, match="too short or too long"):
        segment_demo(repertoire, demo, duration_factor=1.2)
    with pytest.raises(ValueError, match=r"shape \(T, 3\)"):
        segment_demo(repertoire, demo[:, :2])
