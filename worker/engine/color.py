"""Colour spaces used by matching and error measures (ALGORITHM.md section 0).

All matching works in YIQ: Y luminance in [0, 1], I and Q chrominance in about
[-0.6, 0.6] and [-0.53, 0.53] for sRGB input in [0, 1].
"""

from __future__ import annotations

import cv2
import numpy as np

from worker.engine._checks import check_rgb

# NTSC 1953 RGB -> YIQ, rows Y, I, Q.
RGB_TO_YIQ = np.array(
    [
        [0.299, 0.587, 0.114],
        [0.595716, -0.274453, -0.321263],
        [0.211456, -0.522591, 0.311135],
    ],
    dtype=np.float32,
)
YIQ_TO_RGB = np.linalg.inv(RGB_TO_YIQ).astype(np.float32)

# Symmetric bound used to quantise I and Q (|I| <= 0.5957, |Q| <= 0.5226 for sRGB).
IQ_BOUND = 0.6


def _as_rgb(image: np.ndarray) -> np.ndarray:
    return np.ascontiguousarray(check_rgb(image, allow_empty=True), dtype=np.float32)


def rgb_to_yiq(image: np.ndarray) -> np.ndarray:
    """Convert an ``(M, N, 3)`` RGB float image in [0, 1] to YIQ (float32)."""
    return cv2.transform(_as_rgb(image), RGB_TO_YIQ)


def yiq_to_rgb(image: np.ndarray) -> np.ndarray:
    """Convert an ``(M, N, 3)`` YIQ float image back to RGB (float32, not clipped)."""
    return cv2.transform(_as_rgb(image), YIQ_TO_RGB)


def luminance(image: np.ndarray) -> np.ndarray:
    """The Y channel of an ``(M, N, 3)`` RGB float image, shape ``(M, N)``."""
    rgb = _as_rgb(image)
    return (rgb @ RGB_TO_YIQ[0]).astype(np.float32)
