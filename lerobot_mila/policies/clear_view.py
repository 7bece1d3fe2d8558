"""Is the camera's view of the scene clear? A colour model of clean frames of the scene.

A glance reads the whole subtask's plan from one image, so a glance taken while something covers
the camera (a hand passing over it) plans the whole subtask from what is not the scene. The
colours of a clear view are few and known: the table, the basket, the marker, the robot, the
object. `SceneColours` keeps which colours (quantised to `bits` per channel) clean frames of the
scene hold; a view in which more than a small share of the pixels has a colour no clean frame
had is taken as covered.

A pixel counts only when its four neighbours are unseen too (`unseen_share` says why).
Measured on the benchmark (`bits=5`, 64 px; the colours of the recipe's one-shot dataset, 6
episodes decoded from its videos; the expert's episodes on 20 evaluation seeds in the clean and
the occlusion variants, 3947 frames; the forearm's true share of each view found by rendering the
frame again with the forearm parked): in the frames the forearm did not touch, at most 0.1% of
the pixels counted; every one of the 308 frames where it covered 5% of the view or more was
above the limit, `clear_view_max_unseen` (0.5%). Without the neighbour rule, on 50 seeds, clear
frames reached 0.76% and covered ones fell to 4.5%; with the rule and the 0.5% limit, no frame
of the 20 seeds is judged otherwise than without it at 2%. Colours seen once only
(`min_share=0`) made 12 of 81 frames covered 15-30% look clear.

What it cannot see: an occluder with the colours of the scene.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import binary_erosion


class SceneColours:
    def __init__(self, frames: np.ndarray, bits: int = 5, min_share: float = 2e-5):
        """`frames`: (N, 3, H, W) uint8 clean views of the scene. A colour counts as seen when at
        least `min_share` of their pixels have it: decoded video frames hold stray colours where
        the codec blends edges, and those would make the forearm's colours look familiar."""
        if not 1 <= bits <= 8:
            raise ValueError(f"SceneColours: bits per channel must be in 1..8, got {bits}")
        self.bits = int(bits)
        counts = np.zeros(1 << (3 * self.bits), dtype=np.int64)
        # A chunk at a time: the frames are usually a memory-mapped cache larger than needed at once.
        for start in range(0, len(frames), 256):
            counts += np.bincount(self._bins(np.asarray(frames[start : start + 256])).ravel(), minlength=len(counts))
        self.seen = counts >= max(1, round(min_share * counts.sum()))

    def _bins(self, frames: np.ndarray) -> np.ndarray:
        shift = 8 - self.bits
        levels = frames.astype(np.int64) >> shift
        return (levels[..., 0, :, :] << (2 * self.bits)) | (levels[..., 1, :, :] << self.bits) | levels[..., 2, :, :]

    def unseen_share(self, image: torch.Tensor) -> float:
        """Share of the pixels of `image` ((3, H, W) or (1, 3, H, W), floats in [0, 1]) whose colour
        no clean frame had, and neither had that of any of their four neighbours. Why the
        neighbours: resampling an image to the policy's size blends colours along every edge, in
        lines one pixel wide (2% of a 32 px view when the env renders at 48 or 64 px), while
        anything that covers the camera is a solid patch."""
        pixels = (image.detach().float().cpu().clamp(0, 1) * 255).round().to(torch.uint8).numpy()
        unseen = ~self.seen[self._bins(pixels)].reshape(pixels.shape[-2:])
        # The default structuring element is the 4-neighbour cross; the border counts as seen.
        return float(binary_erosion(unseen).sum() / unseen.size)
