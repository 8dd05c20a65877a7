from __future__ import annotations

import numpy as np
import pytest

from worker.engine.visualise import active_tiles_overlay, error_heatmap


def test_heatmap_is_rgb_uint8_and_brighter_where_the_error_is_larger() -> None:
    errors = np.tile(np.linspace(0.0, 1.0, 64, dtype=np.float32), (8, 1))
    heat = error_heatmap(errors)
    assert heat.shape == (8, 64, 3) and heat.dtype == np.uint8
    brightness = heat.astype(int).sum(axis=2)[0]
    assert brightness[-1] > brightness[32] > brightness[0]


def test_outliers_saturate_instead_of_darkening_everything() -> None:
    errors = np.full((20, 20), 0.5, np.float32)
    errors[0, 0] = 1e6
    heat = error_heatmap(errors, percentile=99.0)
    # the bulk is scaled to the top of the colour map, not crushed near black
    assert heat[10, 10].astype(int).sum() > 500


def test_rejects_non_2d() -> None:
    with pytest.raises(ValueError, match="error_map"):
        error_heatmap(np.zeros((4, 4, 3)))


def test_passes_animation_is_a_looping_gif_with_one_frame_per_image() -> None:
    import io

    from PIL import Image

    from worker.engine.visualise import passes_animation

    frames = [np.full((300, 900, 3), v, np.float32) for v in (0.1, 0.5, 0.9)]
    gif = Image.open(io.BytesIO(passes_animation(frames, max_side=450)))
    assert gif.format == "GIF" and gif.n_frames == 3 and gif.size == (450, 150)
    assert gif.info["loop"] == 0
    means = []
    for i in range(3):
        gif.seek(i)
        means.append(np.asarray(gif.convert("RGB")).mean())
    assert means[0] < means[1] < means[2]
    with pytest.raises(ValueError, match="one shape"):
        passes_animation([frames[0], frames[0][:10]])


def test_passes_animation_keeps_the_collage_size_and_stores_only_what_changed() -> None:
    """By default every frame is at the collage's own size; one palette for all frames
    means a pass that changes a corner costs about that corner, not another image."""
    import io

    from PIL import Image

    from worker.engine.visualise import passes_animation

    rng = np.random.default_rng(3)
    rows, cols = np.mgrid[0:240, 0:1000] / np.array([[[240]], [[1000]]])
    first = np.dstack([rows, cols, (rows + cols) / 2]).astype(np.float32)  # smooth colours
    first += rng.normal(0, 0.02, first.shape).astype(np.float32)
    frames = [first]
    for k in range(4):  # each later frame changes one 40 x 40 square
        frame = frames[-1].copy()
        frame[:40, 40 * k:40 * k + 40] = rng.random(3)
        frames.append(frame)
    one = passes_animation(frames[:1])
    five = passes_animation(frames)
    gif = Image.open(io.BytesIO(five))
    assert gif.n_frames == 5 and gif.size == (1000, 240)
    assert len(five) < 1.3 * len(one)
    gif.seek(4)
    last = np.asarray(gif.convert("RGB")).astype(float)
    assert np.abs(last - frames[-1] * 255).mean() < 6  # close to the frame it shows


def test_active_tiles_overlay_dims_the_rest_and_outlines_the_active_tiles() -> None:
    collage = np.full((20, 30, 3), 0.8, np.float32)
    labels = np.repeat(np.arange(3), 10)[None, :].repeat(20, axis=0)  # 3 vertical tiles
    out = active_tiles_overlay(collage, labels, np.array([1]))
    np.testing.assert_allclose(out[:, :9], 0.8 * 0.45)  # tile 0 dimmed
    np.testing.assert_allclose(out[5, 14], 0.8)  # tile 1 as it is inside
    assert np.allclose(out[5, 10], (1.0, 0.25, 0.1))  # and outlined at its border
    assert np.array_equal(collage, np.full((20, 30, 3), 0.8, np.float32))  # not mutated
