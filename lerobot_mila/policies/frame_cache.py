"""A training dataset's top-camera frames, decoded once with LeRobot's decoder at a policy's
input size and kept as uint8 in a memory-mapped file, for policies that read frames of episodes
other than the one LeRobot's sampler handed them (MiLa's whole demos, MAML's inner-step
segments): a training step then reads a few frames from memory instead of decoding video.

The file is keyed by the dataset (root, repo id, info.json's time stamp), the camera, the size
and the number of frames, so a changed dataset gets a new cache.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
from pathlib import Path

import numpy as np
from tqdm import tqdm

from lerobot_mila.policies.dataset_files import decode_frames, describe

logger = logging.getLogger(__name__)


def cache_path(meta, total: int, image_key: str, image_size: int, cache_dir: str | None) -> Path:
    from lerobot.utils.constants import HF_LEROBOT_HOME

    base = Path(cache_dir) if cache_dir else HF_LEROBOT_HOME / "mila_frame_cache"
    info = Path(meta.root, "meta", "info.json")
    stamp = info.stat().st_mtime_ns if info.exists() else 0
    key = json.dumps([str(Path(meta.root).resolve()), meta.repo_id, total, image_key, image_size, stamp])
    digest = hashlib.sha1(key.encode()).hexdigest()[:16]
    return base / f"{meta.repo_id.replace('/', '--')}-{image_size}px-{digest}.npy"


def cached_frames(meta, spans: dict[int, tuple[int, int]], image_key: str, image_size: int,
                  cache_dir: str | None, owner: str) -> np.ndarray:
    """(total, 3, S, S) uint8, memory-mapped; episode e's frames at rows spans[e] = (offset, length)."""
    total = sum(length for _, length in spans.values())
    path = cache_path(meta, total, image_key, image_size, cache_dir)
    shape = (total, 3, image_size, image_size)
    if path.exists():
        frames = np.load(path, mmap_mode="r")
        if frames.shape == shape:
            return frames
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_suffix(f".partial-{os.getpid()}.npy")
    out = np.lib.format.open_memmap(partial, mode="w+", dtype=np.uint8, shape=shape)
    logger.info("%s: decoding %d frames of %s once into %s", owner, total, describe(meta), path)
    for episode in tqdm(sorted(spans), desc=f"{owner}: decoding frames once", unit="episode", leave=False):
        offset, length = spans[episode]
        out[offset : offset + length] = decode_frames(meta, episode, image_key, range(length), image_size)
    out.flush()
    del out
    partial.replace(path)  # readers never see a half-written cache
    return np.load(path, mmap_mode="r")
