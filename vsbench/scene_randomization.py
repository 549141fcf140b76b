"""Helpers that scenes share for domain randomization: colours, spots on a table, and image
noise that depends on the pose alone (so every render process draws the same bytes)."""

from __future__ import annotations

import colorsys
import hashlib
from collections.abc import Sequence

import numpy as np

FACTOR_STREAMS = ("texture", "distractors", "lighting", "fovy", "goal", "noise")


def factor_generators(seed: int) -> dict[str, np.random.Generator]:
    """One generator per randomization factor (``FACTOR_STREAMS``), each from its own stream
    of ``SeedSequence([seed]).spawn(6)``: switching a factor off leaves the others' draws as
    they were."""
    streams = np.random.SeedSequence([int(seed)]).spawn(len(FACTOR_STREAMS))
    return {name: np.random.default_rng(s) for name, s in zip(FACTOR_STREAMS, streams, strict=True)}


def random_colour(rng: np.random.Generator) -> np.ndarray:
    """An RGB colour with uniformly random hue, any saturation and a not-too-dark value."""
    h, s, v = rng.random(), rng.random(), rng.uniform(0.25, 1.0)
    return np.array(colorsys.hsv_to_rgb(h, s, v))


def gaussian_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """``(H, W, C)`` float image blurred by a separable Gaussian, edges repeated."""
    radius = max(1, int(np.ceil(2.5 * sigma)))
    taps = np.exp(-0.5 * (np.arange(-radius, radius + 1) / sigma) ** 2)
    taps /= taps.sum()
    padded = np.pad(image, ((radius, radius), (radius, radius), (0, 0)), mode="edge")
    h, w = image.shape[:2]
    rows = sum(t * padded[k : k + h] for k, t in enumerate(taps))
    return sum(t * rows[:, k : k + w] for k, t in enumerate(taps))


def degrade_image(
    image: np.ndarray,
    pose: np.ndarray,
    noise_seed: int | None,
    blur_sigma: float,
    noise_sigma: float,
) -> np.ndarray:
    """A uint8 image blurred by ``blur_sigma`` pixels, then with Gaussian sensor noise of
    ``noise_sigma`` (in [0, 1] units) drawn from ``noise_seed`` and the camera ``pose`` alone;
    the image itself where ``noise_seed`` is None (the noise factor off)."""
    if noise_seed is None:
        return image
    pixels = image.astype(np.float32)
    if blur_sigma > 0.05:
        pixels = gaussian_blur(pixels, blur_sigma)
    digest = hashlib.blake2b(np.ascontiguousarray(pose).tobytes(), digest_size=8).digest()
    rng = np.random.default_rng([noise_seed, int.from_bytes(digest, "little")])
    pixels += rng.normal(0.0, 255.0 * noise_sigma, pixels.shape).astype(np.float32)
    return np.clip(np.rint(pixels), 0, 255).astype(np.uint8)


def scatter(
    rng: np.random.Generator,
    slots: Sequence[int],
    radii: Sequence[float],
    half: tuple[float, float],
    clearance: float,
    shift: tuple[float, float] = (0.0, 0.0),
) -> dict[int, tuple[float, float, float]]:
    """Non-overlapping spots ``(x, y, yaw)`` for objects ``slots`` (of radius ``radii[slot]``)
    in a ``2·half`` box, each at least ``clearance`` plus its radius from the origin (where
    the target lies). The box is centred on ``shift``; coordinates are about the origin. A slot
    that finds no spot in 20 tries is left out."""
    placed: dict[int, tuple[float, float, float]] = {}
    for slot in slots:
        radius = radii[slot]
        for _ in range(20):
            x = rng.uniform(-half[0] + radius, half[0] - radius)
            y = rng.uniform(-half[1] + radius, half[1] - radius)
            x, y = x + shift[0], y + shift[1]
            if np.hypot(x, y) < clearance + radius:
                continue
            if all(
                np.hypot(x - px, y - py) > radius + radii[other] + 0.01
                for other, (px, py, _) in placed.items()
            ):
                placed[slot] = (x, y, rng.uniform(-np.pi, np.pi))
                break
    return placed
