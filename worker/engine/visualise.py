"""Images for people: the error map as a heat map (ALGORITHM.md section 6, eq 4.8), the
tiles chosen for refinement over the collage (section 6) and an animation of the
refinement passes (section 7) for sharing."""

from __future__ import annotations

import cv2
import numpy as np

__all__ = ["active_tiles_overlay", "error_heatmap", "passes_animation"]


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


def active_tiles_overlay(collage: np.ndarray, labels: np.ndarray,
                         active: np.ndarray) -> np.ndarray:
    """The collage (M, N, 3) float dimmed outside the ``active`` tiles of ``labels``
    (M, N), their outlines drawn in orange: the next level's tiles to refine."""
    inside = np.isin(labels, active)
    dim = np.where(inside, 1.0, 0.45).astype(collage.dtype)
    out = collage * dim[..., None]  # whole-array products: no boolean gathers
    edges = np.zeros(labels.shape, bool)
    edges[:, 1:] |= labels[:, 1:] != labels[:, :-1]
    edges[1:, :] |= labels[1:, :] != labels[:-1, :]
    edges = cv2.dilate(edges.astype(np.uint8), np.ones((2, 2), np.uint8)).astype(bool) & inside
    out[edges] = (1.0, 0.25, 0.1)
    return out


def passes_animation(frames: list[np.ndarray], *, max_side: int | None = None,
                     frame_ms: int = 900, last_ms: int = 2500) -> bytes:
    """An endlessly looping GIF of ``frames`` (each (M, N, 3) float in [0, 1] or uint8,
    all the same shape): the passes, then the result, held longer. At the frames' own
    size unless ``max_side`` bounds the long side.

    One palette for every frame (made from all of them), without dithering: the parts a
    pass leaves unchanged stay the same indices, so the GIF writer stores only the
    rectangle that changed from the frame before (the file stays a few times a PNG)."""
    import io

    from PIL import Image

    if not frames:
        msg = "an animation needs at least one frame"
        raise ValueError(msg)
    shape = frames[0].shape
    if any(f.shape != shape for f in frames) or len(shape) != 3 or shape[2] != 3:
        msg = f"frames must all be (M, N, 3) of one shape, got {[f.shape for f in frames]}"
        raise ValueError(msg)
    scale = 1.0 if max_side is None else min(1.0, max_side / max(shape[:2]))
    size = (max(1, round(shape[1] * scale)), max(1, round(shape[0] * scale)))
    pixels = []
    for frame in frames:
        rgb = frame if frame.dtype == np.uint8 else (
            np.clip(frame, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)
        rgb = np.ascontiguousarray(rgb)
        if size != (shape[1], shape[0]):
            rgb = cv2.resize(rgb, size, interpolation=cv2.INTER_AREA)
        pixels.append(rgb)
    # the palette of every frame at once (a sample of each: at most ~250k pixels in all)
    step = max(1, int(np.sqrt(len(pixels) * size[0] * size[1] / 250_000)))
    sample = np.concatenate([p[::step, ::step].reshape(-1, 1, 3) for p in pixels])
    palette = Image.fromarray(sample).quantize(colors=256, method=Image.Quantize.MEDIANCUT)
    images = [Image.fromarray(p).quantize(palette=palette, dither=Image.Dither.NONE)
              for p in pixels]
    out = io.BytesIO()
    durations = [frame_ms] * (len(images) - 1) + [last_ms]
    images[0].save(out, "GIF", save_all=True, append_images=images[1:], duration=durations,
                   loop=0, optimize=True, disposal=1)
    return out.getvalue()
