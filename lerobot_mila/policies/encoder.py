"""Small convolutional image encoders, trained from scratch (no downloaded weights).

`keypoints` (the default) ends in spatial-softmax keypoints, `flatten` flattens its last small
feature map. Measured on glance -> goal regression (supervised, a diagnostic only: 66 training
episodes, 20 held-out ones with new objects, 64 px, 1000 Adam steps): median goal error on the
held-out episodes 3.0 cm with keypoints against 5.4 cm with flatten, which fits its training
episodes to 0.5 cm and generalises worse.

GroupNorm rather than BatchNorm: MAML evaluates the network functionally on one demo at a
time, and batch statistics of a handful of frames (or running statistics that differ between
the inner and the outer pass) would make the adapted parameters depend on the batch.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn


def resize_images(images: torch.Tensor, size: int) -> torch.Tensor:
    """(N, 3, H, W) floats in [0, 1] -> (N, 3, size, size); the same resampling for the
    training cache and for the env's frames, so train and test inputs match."""
    if images.shape[-2:] == (size, size):
        return images
    return F.interpolate(images, size=(size, size), mode="bilinear", antialias=True, align_corners=False)


def random_shift(images: torch.Tensor, max_shift: int) -> torch.Tensor:
    """(N, 3, S, S) -> the same size, each image moved by its own random whole-pixel offset of up
    to `max_shift` in x and y, the border repeated (DrQ's pad-and-crop). Behaviour cloning from
    a few hundred demos otherwise learns exact pixel positions; a shifted copy still shows the
    object in the same place relative to the gripper and the basket, which is what the action
    depends on. Uses torch's global generator, which lerobot-train seeds."""
    if max_shift <= 0:
        return images
    size = images.shape[-1]
    padded = F.pad(images, (max_shift,) * 4, mode="replicate")
    offsets = torch.randint(0, 2 * max_shift + 1, (images.shape[0], 2)).tolist()
    return torch.stack([padded[i, :, y : y + size, x : x + size] for i, (y, x) in enumerate(offsets)])


class ImageEncoder(nn.Module):
    """(N, 3, S, S) in [0, 1] -> (N, embedding_dim). Stride-2 convolutions, then the last small
    feature map is flattened rather than averaged: the head has to say WHERE the object, the
    basket and the marker are, and a global average would throw positions away."""

    def __init__(self, channels: list[int], embedding_dim: int, image_size: int):
        super().__init__()
        layers, in_ch = [], 3
        for out_ch in channels:
            layers += [nn.Conv2d(in_ch, out_ch, 3, stride=2, padding=1), nn.GroupNorm(min(8, out_ch), out_ch), nn.ReLU()]
            in_ch = out_ch
        self.conv = nn.Sequential(*layers)
        with torch.no_grad():
            side = self.conv(torch.zeros(1, 3, image_size, image_size)).shape[-1]
        # Flattening keeps position information; a 4x4 map of 64 channels is 1024 numbers.
        self.project = nn.Linear(in_ch * side * side, embedding_dim)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        features = self.conv(images * 2.0 - 1.0)
        return torch.relu(self.project(features.flatten(1)))


ENCODERS = ("keypoints", "flatten")


def make_encoder(kind: str, channels: list[int], embedding_dim: int, image_size: int, keypoints: int) -> nn.Module:
    if kind == "keypoints":
        return KeypointEncoder(channels, embedding_dim, image_size, keypoints)
    if kind == "flatten":
        return ImageEncoder(channels, embedding_dim, image_size)
    raise ValueError(f"--policy.encoder={kind!r}: choose one of {ENCODERS}")


class KeypointEncoder(nn.Module):
    """(N, 3, S, S) in [0, 1] -> (N, embedding_dim) through spatial-softmax keypoints (Finn et
    al.'s deep spatial autoencoder, LeRobot's `SpatialSoftmax`): each keypoint channel's
    soft-argmax is an image position, which is what a goal in the table plane is read from.
    Two stride-2 convolutions, then stride 1, so the keypoints live on an S/4 grid."""

    def __init__(self, channels: list[int], embedding_dim: int, image_size: int, keypoints: int = 32):
        super().__init__()
        # Here, not at the top: LeRobot's diffusion module takes ~4 s to import (diffusers), a
        # cost only a policy with this encoder should pay.
        from lerobot.policies.diffusion.modeling_diffusion import SpatialSoftmax

        layers, in_ch = [], 3
        for i, out_ch in enumerate(channels):
            stride = 2 if i < 2 else 1
            layers += [nn.Conv2d(in_ch, out_ch, 3, stride=stride, padding=1), nn.GroupNorm(min(8, out_ch), out_ch), nn.ReLU()]
            in_ch = out_ch
        self.conv = nn.Sequential(*layers)
        with torch.no_grad():
            shape = self.conv(torch.zeros(1, 3, image_size, image_size)).shape[1:]
        self.keypoints = SpatialSoftmax(tuple(shape), num_kp=keypoints)
        self.project = nn.Linear(2 * keypoints, embedding_dim)

    def forward(self, images: torch.Tensor) -> torch.Tensor:
        points = self.keypoints(self.conv(images * 2.0 - 1.0))
        return torch.relu(self.project(points.flatten(1)))
