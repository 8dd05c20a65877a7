"""Properties of the chapter-6 colour correction (worker.engine.postprocess)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from skimage import data

from worker.engine.color import luminance
from worker.engine.metrics import accuracy_at_distance, detail_correlation, detail_retention
from worker.engine.postprocess import (
    _bent_detail,
    detail_enhancement,
    fine_weight,
    guided_in_bands,
    new_base,
    postprocess,
    repair_weight,
    structure_fill,
    texture_simplify,
)

TILE = 85
GRID = 3
SIZE = TILE * GRID
SCALE = TILE / np.sqrt(np.pi)  # equivalent radius of a tile


def _float(image: np.ndarray) -> np.ndarray:
    if image.ndim == 2:
        image = np.dstack([image] * 3)
    return image.astype(np.float32) / 255.0


@pytest.fixture(scope="module")
def scene() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Target astronaut and a crude collage of other sample photos in a 3 x 3 grid."""
    target = cv2.resize(_float(data.astronaut()), (SIZE, SIZE), interpolation=cv2.INTER_AREA)
    photos = [
        _float(getattr(data, name)())
        for name in ("coffee", "chelsea", "rocket", "hubble_deep_field",
                     "immunohistochemistry", "camera")
    ]
    collage = np.empty_like(target)
    labels = np.empty((SIZE, SIZE), np.int64)
    for k in range(GRID * GRID):
        row, col = divmod(k, GRID)
        photo = cv2.resize(photos[k % len(photos)], (2 * TILE, 2 * TILE),
                           interpolation=cv2.INTER_AREA)
        dy, dx = (37 * k) % TILE, (53 * k) % TILE
        tile = (slice(row * TILE, (row + 1) * TILE), slice(col * TILE, (col + 1) * TILE))
        collage[tile] = photo[dy : dy + TILE, dx : dx + TILE]
        labels[tile] = k
    return target, collage, labels


@pytest.fixture(scope="module")
def corrected(scene: tuple[np.ndarray, np.ndarray, np.ndarray]) -> np.ndarray:
    target, collage, _ = scene
    return postprocess(collage, target, scale=SCALE)


def high_pass(image: np.ndarray, sigma: float = 2.0) -> np.ndarray:
    y = luminance(image)
    return (y - cv2.GaussianBlur(y, (0, 0), sigma, borderType=cv2.BORDER_REFLECT)).ravel()


def correlation(first: np.ndarray, second: np.ndarray) -> float:
    return float(np.corrcoef(first, second)[0, 1])


def psnr_2pct(image: np.ndarray, target: np.ndarray) -> float:
    return accuracy_at_distance(image, target, fractions=(0.02,))["psnr_y"]["0.02"]


# --- identity and shapes -------------------------------------------------------------


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_strength_zero_returns_the_collage_bit_identical(scene, dtype) -> None:
    target, collage, _ = scene
    collage = collage.astype(dtype)
    result = postprocess(collage, target, scale=SCALE, strength=0.0)
    assert result is not collage
    assert result.dtype == collage.dtype
    assert result.tobytes() == collage.tobytes()


def test_no_base_blend_and_no_detail_is_the_identity(scene) -> None:
    target, collage, _ = scene
    result = postprocess(collage, target, scale=SCALE, base_blend=0.0, detail_amount=0.0)
    assert np.array_equal(result, collage)


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
def test_result_shape_dtype_and_range(scene, dtype) -> None:
    target, collage, _ = scene
    result = postprocess(collage.astype(dtype), target, scale=SCALE)
    assert result.shape == collage.shape
    assert result.dtype == dtype
    assert result.min() >= 0.0
    assert result.max() <= 1.0


def test_inputs_are_not_mutated(scene) -> None:
    target, collage, _ = scene
    target_copy, collage_copy = target.copy(), collage.copy()
    result = postprocess(collage, target, scale=SCALE)
    base = texture_simplify(collage, radius=SCALE)
    base_copy = base.copy()
    new_base(target, base, radius=SCALE)
    detail_enhancement(target, collage, radius_small=3.0)
    assert np.array_equal(target, target_copy)
    assert np.array_equal(collage, collage_copy)
    assert np.array_equal(base, base_copy)
    assert not np.shares_memory(result, collage)


# --- accuracy, discernibility, no overlay --------------------------------------------


def test_postprocess_raises_accuracy_at_a_distance(scene, corrected) -> None:
    target, collage, _ = scene
    before = accuracy_at_distance(collage, target)
    after = accuracy_at_distance(corrected, target)
    # Measured: 10.7 -> 16.6 dB at 2%; CIEDE2000 29.6 -> 14.5.
    assert after["psnr_y"]["0.02"] > before["psnr_y"]["0.02"] + 3.0
    for key in ("0.01", "0.04"):
        assert after["psnr_y"][key] > before["psnr_y"][key] + 2.0
    assert after["ciede2000_2pct"] < 0.7 * before["ciede2000_2pct"]


def test_postprocess_keeps_each_photos_detail(scene, corrected) -> None:
    _, collage, labels = scene
    per_tile = detail_correlation(corrected, collage, labels)
    # Measured: median 0.96, minimum 0.92.
    assert np.median(per_tile) > 0.9
    assert per_tile.min() > 0.8


def test_keep_contrast_keeps_the_photos_shapes_for_a_little_accuracy(scene, corrected) -> None:
    """The thesis's base replacement washes a photo's shapes out where the target is flat
    (a smear); keep_contrast keeps a share of them, monotonically, still correcting."""
    target, collage, labels = scene
    kept = [float(np.median(detail_retention(image, collage, labels)))
            for image in (corrected,
                          postprocess(collage, target, scale=SCALE, keep_contrast=0.5),
                          postprocess(collage, target, scale=SCALE, keep_contrast=1.0))]
    assert kept[0] < kept[1] < kept[2]
    assert kept[2] - kept[0] > 0.1
    half = postprocess(collage, target, scale=SCALE, keep_contrast=0.5)
    assert psnr_2pct(half, target) > psnr_2pct(collage, target) + 2.0
    with pytest.raises(ValueError, match="keep_contrast"):
        postprocess(collage, target, scale=SCALE, keep_contrast=1.5)


def test_target_detail_does_not_show_through(scene, corrected) -> None:
    target, collage, _ = scene
    hp_result, hp_collage, hp_target = high_pass(corrected), high_pass(collage), high_pass(target)
    # Measured: 0.96 with the collage, 0.03 with the target.
    assert correlation(hp_result, hp_collage) > 0.9
    assert correlation(hp_result, hp_target) < 0.15
    # The same thresholds catch an overlay of the target (0.45 with the target).
    overlay = 0.7 * collage + 0.3 * target
    assert correlation(high_pass(overlay), hp_target) > 0.15


def test_strength_is_monotone(scene, corrected) -> None:
    target, collage, _ = scene
    half = postprocess(collage, target, scale=SCALE, strength=0.5)
    scores = [psnr_2pct(image, target) for image in (collage, half, corrected)]
    assert scores[0] < scores[1] < scores[2]
    # Linear in strength away from clipping.
    assert np.median(np.abs(2 * half - collage - corrected)) < 1e-6


def test_new_base_weight_moves_towards_the_target(scene) -> None:
    target, collage, _ = scene
    scores = [
        psnr_2pct(postprocess(collage, target, scale=SCALE, base_blend=b), target)
        for b in (0.0, 1.0 / 3.0, 2.0 / 3.0, 1.0)
    ]
    assert scores == sorted(scores)


# --- the layers ----------------------------------------------------------------------


def textured_step(seed: int = 0) -> np.ndarray:
    """Left half: high-contrast noise texture about 0.3; right half: flat 0.8."""
    rng = np.random.default_rng(seed)
    y = np.full((96, 128), 0.8, np.float32)
    y[:, :64] = np.clip(0.3 + 0.15 * rng.standard_normal((96, 64)), 0, 1)
    return np.dstack([y, y, y])


def test_texture_simplify_removes_texture_and_keeps_the_step() -> None:
    image = textured_step()
    base = texture_simplify(image, radius=24.0)
    inner_texture = (slice(16, -16), slice(8, 48))
    assert base[inner_texture].std() < 0.1 * image[inner_texture].std()
    # The step survives (a Gaussian blur of the same radius would halve it).
    assert base[:, 56:60].mean() < 0.4
    assert base[:, 68:72].mean() > 0.75
    detail = image - base
    assert np.abs(detail[:, 72:]).max() < 0.02


def test_new_base_is_strongly_smoothing_where_the_guide_is_flat(scene) -> None:
    target, _, _ = scene
    flat_guide = np.full_like(target, 0.5)
    base = new_base(target, flat_guide, radius=SCALE)
    assert high_pass(base).std() < 0.05 * high_pass(target).std()
    assert np.abs(base.mean(axis=(0, 1)) - target.mean(axis=(0, 1))).max() < 0.02


def test_new_base_follows_the_guides_edges() -> None:
    target = np.zeros((96, 128, 3), np.float32)
    target[:, 64:] = 1.0
    guide_step = target * 0.6 + 0.2
    along = new_base(target, guide_step, radius=32.0)
    across = new_base(target, np.full_like(target, 0.5), radius=32.0)
    # Columns 60-61 and 66-67 straddle the edge at column 64.
    assert along[:, 66:68].mean() - along[:, 60:62].mean() > 0.8
    assert across[:, 66:68].mean() - across[:, 60:62].mean() < 0.2


def test_detail_enhancement_is_luminance_only_and_linear_in_amount(scene) -> None:
    target, collage, _ = scene
    once = detail_enhancement(target, collage, radius_small=3.0)
    twice = detail_enhancement(target, collage, radius_small=3.0, amount=2.0)
    assert once.shape == collage.shape
    assert np.array_equal(once[..., 0], once[..., 1])
    assert np.array_equal(once[..., 0], once[..., 2])
    assert np.abs(once).max() > 1e-3
    np.testing.assert_allclose(twice, 2.0 * once, atol=1e-6)
    assert not detail_enhancement(target, collage, radius_small=3.0, amount=0.0).any()


def test_bent_detail_vanishes_where_the_collage_is_flat(scene) -> None:
    target, _, _ = scene
    target_y = luminance(target)
    flat = np.full_like(target_y, 0.4)
    # Same truncated Gaussian in both filters: exactly the same result.
    assert np.abs(_bent_detail(target_y, flat, 4.0, 0.1)).max() < 1e-6


def test_detail_enhancement_adds_nothing_to_a_flat_collage(scene) -> None:
    target, _, _ = scene
    flat = np.full_like(target, 0.4)
    assert np.abs(detail_enhancement(target, flat, radius_small=3.0)).max() < 1e-6


# --- validation ----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "name"),
    [
        ({"scale": 0.0}, "scale"),
        ({"scale": -3.0}, "scale"),
        ({"scale": float("nan")}, "scale"),
        ({"strength": 1.5}, "strength"),
        ({"strength": -0.1}, "strength"),
        ({"base_blend": 1.01}, "base_blend"),
        ({"detail_amount": -1.0}, "detail_amount"),
        ({"detail_radius": 0.0}, "detail_radius"),
        ({"range_sigma": 0.0}, "range_sigma"),
        ({"fill_structure": 1.5}, "fill_structure"),
        ({"fill_structure": -0.5}, "fill_structure"),
        ({"shape_repair": 1.5}, "shape_repair"),
        ({"shape_repair": -0.1}, "shape_repair"),
    ],
)
def test_postprocess_rejects_bad_options(scene, options, name) -> None:
    target, collage, _ = scene
    kwargs = {"scale": SCALE, **options}
    with pytest.raises(ValueError, match=name):
        postprocess(collage, target, **kwargs)


def test_postprocess_rejects_bad_images(scene) -> None:
    target, collage, _ = scene
    with pytest.raises(ValueError, match="same shape"):
        postprocess(collage, target[:-1], scale=SCALE)
    with pytest.raises(ValueError, match="collage"):
        postprocess(collage[..., 0], target, scale=SCALE)
    with pytest.raises(ValueError, match="float"):
        postprocess((collage * 255).astype(np.uint8), target, scale=SCALE)
    broken = target.copy()
    broken[3, 4, 1] = np.nan
    with pytest.raises(ValueError, match="target"):
        postprocess(collage, broken, scale=SCALE)


def test_layer_functions_reject_bad_options(scene) -> None:
    target, collage, _ = scene
    with pytest.raises(ValueError, match="radius"):
        texture_simplify(collage, radius=0.0)
    with pytest.raises(ValueError, match="texture_radius"):
        texture_simplify(collage, radius=10.0, texture_radius=0)
    with pytest.raises(ValueError, match="same shape"):
        new_base(target, collage[:, :-1], radius=10.0)
    with pytest.raises(ValueError, match="radius_small"):
        detail_enhancement(target, collage, radius_small=-1.0)
    with pytest.raises(ValueError, match="amount"):
        detail_enhancement(target, collage, radius_small=2.0, amount=-0.5)


# --- structure fill (issue 14: the target's thin strong shapes) -----------------------


def _photo_texture(size: int, seed: int = 3) -> np.ndarray:
    """A mid-grey photo-like texture: smoothed noise, +-0.1 around 0.5."""
    noise = np.random.default_rng(seed).normal(0.0, 1.0, (size, size)).astype(np.float32)
    texture = cv2.GaussianBlur(noise, (0, 0), 1.5)
    texture = 0.5 + 0.1 * texture / float(np.abs(texture).max())
    return np.dstack([texture] * 3)


def test_structure_fill_draws_a_thin_dark_line_the_tiles_lack() -> None:
    size, scale = 160, 40.0
    target = np.full((size, size, 3), 0.6, np.float32)
    target[:, 76:84] = 0.05  # a dark branch, 8 px wide, across a flat ground
    collage = _photo_texture(size)
    plain = postprocess(collage, target, scale=scale)
    filled = postprocess(collage, target, scale=scale, fill_structure=1.0)
    line = (slice(None), slice(76, 84))
    # The thesis's correction smooths the line away at tile scale; the fill darkens it.
    assert luminance(filled)[line].mean() < luminance(plain)[line].mean() - 0.1
    assert psnr_2pct(filled, target) > psnr_2pct(plain, target) + 1.0
    # ...and the photo's own texture passes through: its fine detail is unchanged.
    assert correlation(high_pass(filled), high_pass(collage)) > 0.9


def test_structure_fill_never_paints_over_a_photos_object_on_a_flat_target() -> None:
    size, scale = 160, 40.0
    target = np.full((size, size, 3), 0.6, np.float32)
    collage = _photo_texture(size)
    collage[60:100, 60:100] = 0.1  # the photo's own dark object
    fill = structure_fill(target, collage, scale=scale)
    assert np.abs(fill).max() < 1e-6
    plain = postprocess(collage, target, scale=scale)
    filled = postprocess(collage, target, scale=scale, fill_structure=1.0)
    np.testing.assert_allclose(filled, plain, atol=1e-6)


def test_structure_fill_is_linear_in_amount_and_off_at_zero(scene) -> None:
    target, collage, _ = scene
    one = structure_fill(target, collage, scale=SCALE, amount=1.0)
    half = structure_fill(target, collage, scale=SCALE, amount=0.5)
    assert np.abs(one).max() > 0.01
    np.testing.assert_allclose(half, 0.5 * one, atol=1e-6)
    np.testing.assert_array_equal(
        postprocess(collage, target, scale=SCALE, fill_structure=0.0),
        postprocess(collage, target, scale=SCALE),
    )


def test_fine_weight_is_zero_on_prominent_tiles_and_one_on_tiles_ratio_times_smaller() -> None:
    labels = np.zeros((180, 240), np.int64)  # tile 0: the left 180 x 180
    radius = float(np.sqrt(180 * 180 / np.pi))
    side = int(round(180 / 3))  # tiles 1-3: 60 x 60, a third of the prominent radius
    for k in range(3):
        labels[k * side:(k + 1) * side, 180:] = k + 1
    weight = fine_weight(labels, radius, ratio=3.0)
    assert weight.dtype == np.float32 and weight.shape == labels.shape
    assert np.abs(weight[20:160, 20:160]).max() < 1e-6  # the prominent tile: the thesis's
    assert weight[70:110, 200:230].min() > 0.99  # a small tile's inside: its own scale
    # between the two sizes the share grows with ln(R / r)
    labels[:, 180:] = 1  # one 180 x 60 tile: r = R / sqrt(3), half-way in ln
    half = fine_weight(labels, radius, ratio=3.0)
    assert abs(float(half[90, 210]) - 0.5) < 0.01
    with pytest.raises(ValueError, match="ratio"):
        fine_weight(labels, radius, ratio=1.0)


def test_fine_weight_lets_a_small_tile_take_a_target_shape_of_its_own_size() -> None:
    size, scale = 160, 40.0
    target = np.full((size, size, 3), 0.6, np.float32)
    target[66:94, 66:94] = 0.1  # a dark patch the size of a small refinement tile
    collage = _photo_texture(size)
    patch = (slice(66, 94), slice(66, 94))
    plain = postprocess(collage, target, scale=scale)
    weight = np.ones((size, size), np.float32)
    fine = postprocess(collage, target, scale=scale, fine_weight=weight)
    error = [float(np.abs(luminance(r)[patch] - 0.1).mean()) for r in (plain, fine)]
    # at the prominent scale the new base averages the patch with its ground (eq 6.6)
    assert error[1] < 0.75 * error[0]
    # the photo's texture still passes through
    assert correlation(high_pass(fine), high_pass(collage)) > 0.9
    # a zero weight is the thesis's one-scale correction, bit for bit
    np.testing.assert_array_equal(
        postprocess(collage, target, scale=scale, fine_weight=np.zeros_like(weight)), plain)


@pytest.mark.parametrize("weight", [np.ones((10, 10)), np.full((160, 160), 1.5),
                                    np.full((160, 160), np.nan)])
def test_postprocess_rejects_a_bad_fine_weight(weight) -> None:
    collage = _photo_texture(160)
    with pytest.raises(ValueError, match="fine_weight"):
        postprocess(collage, collage, scale=40.0, fine_weight=weight)


@pytest.mark.parametrize("band_rows", [25, 64, 333])
def test_the_new_base_in_bands_is_the_whole_images_filter(band_rows: int) -> None:
    # a pixel depends on the rows within 2 x 12 of it: each band must borrow that many
    # rows of its neighbours (with only 12 the first case differs by 0.03); the last
    # band is a partial one
    guide = data.astronaut()[:500].astype(np.float32) / 255
    source = cv2.resize(data.coffee(), (512, 500)).astype(np.float32) / 255
    whole = cv2.ximgproc.guidedFilter(guide, source, 12, 0.01)
    banded = guided_in_bands(guide, source, 12, 0.01, band_pixels=512 * band_rows)
    assert banded.dtype == np.float32 and banded.shape == whole.shape
    np.testing.assert_allclose(banded, whole, atol=1e-6)


# --- shape repair (issue 14: the target's shapes the corrected collage still lacks) -----


def _flipper_scene(size: int = 200) -> tuple[np.ndarray, np.ndarray, tuple[slice, slice]]:
    """A flat mid ground with a dark bar 16 px wide (a flipper) in the target; the
    collage is a photo-like texture with no bar."""
    target = np.full((size, size, 3), 0.55, np.float32)
    bar = (slice(60, 140), slice(92, 108))
    target[bar] = 0.05
    return target, _photo_texture(size), bar


def test_repair_weight_marks_the_missing_shape_and_nothing_else() -> None:
    target, collage, bar = _flipper_scene()
    scale = 40.0
    corrected = postprocess(collage, target, scale=scale)
    weight = repair_weight(target, corrected, scale=scale)
    assert weight.dtype == np.float32 and weight.shape == target.shape[:2]
    assert weight.min() >= 0.0 and weight.max() <= 1.0
    # the bar the correction left pale (0.44 against 0.05): remade, most along its middle
    assert weight[bar].mean() > 0.3 and weight[100, 100] > 0.5
    # far from the bar the corrected collage reads as the flat ground: untouched
    assert np.abs(weight[:, :40]).max() < 1e-6
    assert np.abs(weight[:20]).max() < 1e-6
    # a collage that already shows the target's shapes needs no repair
    assert np.abs(repair_weight(target, target, scale=scale)).max() < 1e-6


def test_shape_repair_draws_the_missing_shape_and_keeps_the_photos_texture() -> None:
    target, collage, bar = _flipper_scene()
    scale = 40.0
    plain = postprocess(collage, target, scale=scale)
    repaired = postprocess(collage, target, scale=scale, shape_repair=1.0)
    y_plain, y_repaired = luminance(plain)[bar].mean(), luminance(repaired)[bar].mean()
    # the thesis's correction at the tiles' scale leaves the bar pale; the repair darkens it
    assert y_repaired < y_plain - 0.05
    assert psnr_2pct(repaired, target) > psnr_2pct(plain, target) + 1.0
    # the photo's texture still passes through (only its shading bends)
    assert correlation(high_pass(repaired), high_pass(collage)) > 0.9
    # away from the bar the result is the thesis's, bit for bit
    np.testing.assert_array_equal(repaired[:, :30], plain[:, :30])


def test_shape_repair_off_is_the_thesis_correction_and_grows_with_its_weight(scene) -> None:
    target, collage, _ = scene
    plain = postprocess(collage, target, scale=SCALE)
    np.testing.assert_array_equal(postprocess(collage, target, scale=SCALE, shape_repair=0.0),
                                  plain)
    half = postprocess(collage, target, scale=SCALE, shape_repair=0.5)
    full = postprocess(collage, target, scale=SCALE, shape_repair=1.0)
    errors = [psnr_2pct(image, target) for image in (plain, half, full)]
    assert errors[0] < errors[1] < errors[2]


def test_corrections_at_several_scales_are_the_same_made_at_once_or_in_turn(
        scene, monkeypatch) -> None:
    import worker.engine.postprocess as module

    target, collage, labels = scene
    weight = fine_weight(labels + np.eye(SIZE, dtype=np.int64) * 9, SCALE)  # thin tiles
    kwargs = {"scale": SCALE, "fine_weight": weight, "shape_repair": 1.0}
    at_once = postprocess(collage, target, **kwargs)  # 3 corrections, on threads
    monkeypatch.setattr(module, "_CONCURRENT_PIXELS", 0)
    in_turn = postprocess(collage, target, **kwargs)
    np.testing.assert_array_equal(at_once, in_turn)
    assert np.abs(at_once - postprocess(collage, target, scale=SCALE)).max() > 0.01
