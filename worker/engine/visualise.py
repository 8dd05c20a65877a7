"""Images for people: the error map as a heat map (ALGORITHM.md section 6, eq 4.8)."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["error_heatmap"]


def error_heatmap(error_map: np.ndarray, *, percentile: float = 99.5) -> np.ndarray:
    """(M, N) ``E_final`` as (M, N, 3) uint8 RGB (inferno), scaled so that the
    ``percentile`` of the errors is the brightest colour (outliers saturate)."""
    if error_map.ndim != 2 or error_map.size == 0:
        msg = f"error_map must be a non-empty (M, N) array, got shape {error_map.shape}"
        raise ValueError(msg)
    values = np.nan_to_num(error_map.astype(np.float32), nan=0.0, posinf=0.0, neginf=0.0)
    scale = float(np.percentile(values, percentile)) or 1.0
    grey = np.clip(values / scale * 255.0, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(cv2.applyColorMap(grey, cv2.COLORMAP_INFERNO)[..., ::-1])
