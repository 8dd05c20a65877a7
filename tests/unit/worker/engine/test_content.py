"""Content maps and faces (issue 14): what each photo shows, and matching that keeps it."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import skimage.data

from tests.conftest import save_image
from worker.engine.content import (
    content_map,
    detect_faces,
    keypoint_density,
    saliency_map,
    structure_map,
)
from worker.engine.faces import face_boxes
from worker.engine.index import update_index
from worker.engine.matching import TileJob, face_fractions, match_tile
from worker.engine.params import make_params
from worker.engine.pipeline import run, target_features
from worker.engine.store import MANIFEST, Library, photo_file

#: Where the astronaut's face is in skimage.data.astronaut() (fractions: r0, c0, r1, c1).
ASTRONAUT_FACE = (0.12, 0.36, 0.32, 0.53)


def _texture(shape: tuple[int, int], seed: int = 0) -> np.ndarray:
    """Blurred noise with mean 0.5 and standard deviation 0.15, like leaves or gravel."""
    rng = np.random.default_rng(seed)
    noise = cv2.GaussianBlur(rng.random(shape).astype(np.float32), (0, 0), 1.5)
    return np.clip(0.5 + 0.15 * (noise - noise.mean()) / noise.std(), 0, 1)


def test_structure_is_low_on_flat_and_blurred_regions_and_rises_with_contrast() -> None:
    flat = np.full((128, 128), 0.5, np.float32)
    texture = _texture((128, 128))
    soft = cv2.GaussianBlur(texture, (0, 0), 8)
    assert structure_map(flat).max() < 0.01
    assert structure_map(texture).mean() > 0.5
    assert structure_map(soft).mean() < 0.5 * structure_map(texture).mean()
    low = 0.5 + 0.2 * (texture - texture.mean())
    assert structure_map(low).mean() < structure_map(texture).mean()


def test_saliency_peaks_on_the_odd_one_out() -> None:
    y = np.full((96, 128), 0.4, np.float32)
    y[40:56, 90:106] = 0.95
    sal = saliency_map(y)
    assert sal.max() == pytest.approx(1.0)
    peak = np.unravel_index(np.argmax(sal), sal.shape)
    assert 30 <= peak[0] <= 66 and 80 <= peak[1] <= 116


def test_detects_the_astronauts_face_and_no_face_in_a_cup_of_coffee() -> None:
    faces = detect_faces(skimage.data.astronaut())
    assert len(faces) == 1
    r0, c0, r1, c1 = faces[0]
    f0, g0, f1, g1 = ASTRONAUT_FACE
    assert r0 <= f0 and c0 <= g0 and r1 >= f1 and c1 >= g1  # the face is inside the box
    assert (r1 - r0) < 0.4 and (c1 - c0) < 0.4  # and the box is a face, not the photo
    assert len(detect_faces(skimage.data.coffee())) == 0


def test_content_map_is_uint8_at_the_stored_size_and_full_on_faces() -> None:
    rgb = skimage.data.astronaut()
    faces = detect_faces(rgb)
    content = content_map(rgb, faces)
    assert content.dtype == np.uint8 and max(content.shape) == 128
    r0, c0, r1, c1 = (np.array(faces[0]) * 128).astype(int)
    assert (content[r0 + 1:r1 - 1, c0 + 1:c1 - 1] == 255).all()
    flat = content_map(np.full((200, 300, 3), 120, np.uint8))
    assert flat.max() < 5


def test_keypoint_density_is_where_the_keypoints_are_and_absolute() -> None:
    rng = np.random.default_rng(4)
    shape = (96, 128)
    assert keypoint_density(np.zeros((0, 4), np.float32), shape).max() == 0.0
    # 400 keypoints on the right half of a 4:3 photo (coordinates in units of its long side)
    right = np.column_stack([rng.uniform(0, 0.75, 400), rng.uniform(0.55, 1.0, 400)])
    density = keypoint_density(right, shape)
    assert density.dtype == np.float32 and density.shape == shape
    assert density[:, 80:].mean() > 0.8 and density[:, :40].max() < 0.05
    # the scale is absolute: a photo with few distinctive points is low everywhere
    few = np.column_stack([rng.uniform(0, 0.75, 30), rng.uniform(0, 1.0, 30)])
    many = np.column_stack([rng.uniform(0, 0.75, 600), rng.uniform(0, 1.0, 600)])
    assert keypoint_density(few, shape).mean() < 0.3 < 0.9 < keypoint_density(many, shape).mean()
    with pytest.raises(ValueError, match="rows and columns"):
        keypoint_density(np.zeros(5), shape)


def test_the_content_map_is_high_on_the_subject_and_low_on_the_flat_wall() -> None:
    content = content_map(_flat_and_subject_photo()).astype(float)
    h, w = content.shape
    assert content[:, int(0.7 * w):].mean() > 4 * content[:, :int(0.4 * w)].mean()
    # the same photo's map from the SIFT points given (what the index does)
    from worker.engine.recognition import photo_features

    given = content_map(_flat_and_subject_photo(),
                        keypoints=photo_features(_flat_and_subject_photo()).points)
    assert np.array_equal(given, content.astype(np.uint8))


def _flat_and_subject_photo() -> np.ndarray:
    """A photo whose left 60% is a flat wall and whose right 40% holds a textured subject
    of the same mean colour."""
    h, w = 240, 400
    photo = np.full((h, w, 3), 0.5, np.float32)
    texture = _texture((h, 160), seed=3)
    photo[:, 240:] = texture[..., None]
    return (np.clip(photo, 0, 1) * 255).astype(np.uint8)


@pytest.fixture(scope="module")
def subject_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    folder = tmp_path_factory.mktemp("subject-photos")
    sources = {"wall-and-subject.png": save_image(folder / "wall-and-subject.png",
                                                  _flat_and_subject_photo())}
    for name in ("astronaut", "coffee", "chelsea"):
        sources[f"{name}.png"] = save_image(folder / f"{name}.png", getattr(skimage.data, name)())
    store = tmp_path_factory.mktemp("subject-store") / "store"
    for _ in update_index(sources, store, workers=1):
        pass
    return store


def test_the_content_term_moves_a_tile_from_a_flat_corner_to_the_subject(subject_store) -> None:
    library = Library.open(subject_store)
    k = library.names.index("wall-and-subject.png")
    # a textured target (gravel) of the wall's mean: the flat wall matches it better
    # than an unrelated texture does, so only the content term moves the crop
    target = np.repeat(_texture((256, 256), seed=11)[..., None], 3, axis=2)
    bbox = (64, 64, 192, 192)
    job = TileJob(0, 0, bbox, np.ones((128, 128), np.float32))

    def crop_centre(weight: float) -> float:
        params = make_params({"size": 256, "levels": 1, "s_roi": 2.5, "centre_bias": 0.0,
                              "w_content": weight, "reduction_coarse": 1.0,
                              "reduction_fine": 1.0})
        features = target_features(target, [4], params)
        found = [c for c in match_tile(job, features.match, library, params, keep=8)
                 if c.photo == k]
        assert found, "the photo is among the candidates"
        best = found[0]
        # the column of the photo (as a fraction) at the tile's centre
        return (128 - best.offset[1]) / best.size[1]

    assert crop_centre(0.0) < 0.6  # without the term the flat wall matches best
    assert crop_centre(8.0) > 0.6  # with it the crop moves onto the subject


def test_a_store_without_content_maps_is_upgraded_on_the_next_update(tmp_path) -> None:
    folder = tmp_path / "photos"
    sources = {"astronaut.png": save_image(folder / "astronaut.png", skimage.data.astronaut())}
    store = tmp_path / "store"
    for _ in update_index(sources, store, workers=1):
        pass
    sha = Library.open(store).sha256[0]
    # make it look like a store written before content maps existed
    manifest = json.loads((store / MANIFEST).read_text())
    for key in ("content", "faces"):
        del manifest["photos"][sha][key]
    (store / MANIFEST).write_text(json.dumps(manifest))
    photo_file(store, sha, "content").unlink()
    old = Library.open(store)
    assert old.content_missing == 1 and len(old.faces(0)) == 0
    assert old.content(0).dtype == np.uint8  # still usable: computed from the preview
    for _ in update_index(sources, store, workers=1):
        pass
    upgraded = Library.open(store)
    assert upgraded.content_missing == 0
    assert photo_file(store, sha, "content").exists()
    assert len(upgraded.faces(0)) == 1


def test_no_face_is_cut_by_a_seam_or_a_tile_boundary(subject_store) -> None:
    """The astronaut's face, in every tile that shows that photo, is wholly inside the
    tile or not in it at all, through all refinement levels."""
    library = Library.open(subject_store)
    k = library.names.index("astronaut.png")
    assert len(library.faces(k)) == 1
    # the astronaut herself: the photo is chosen for large tiles that can hold the
    # face and, at the refinement levels, for small ones that cannot
    target = skimage.data.astronaut().astype(np.float32) / 255
    params = make_params({"size": 512, "levels": 3, "initial_tiles": 4, "s_roi": 1.2,
                          "repetition_penalty": 0.0})
    done = run(target, library, params, rng=1)
    shape = done.labels.shape
    uses = 0
    for i, tile in enumerate(done.plan["tiles"]):
        if tile["photo"]["name"] != "astronaut.png":
            continue
        from worker.engine.matching import Candidate
        placed = Candidate(k, tuple(tile["size"]), tuple(tile["translation"]), 0.0)
        for r0, c0, r1, c1 in face_boxes(placed, library.faces(k), shape):
            share = float((done.labels[r0:r1, c0:c1] == i).mean())
            assert share == 0.0 or share == 1.0, f"tile {i} shows {share:.0%} of a face"
            uses += share == 1.0
    assert uses >= 1, "the face is shown whole at least once"


def test_face_fractions_measure_the_share_of_a_face_inside_the_tile() -> None:
    from worker.engine.matching import Candidate

    faces = np.array([[0.25, 0.25, 0.75, 0.75]], np.float32)
    mask = np.ones((100, 100), np.float32)
    whole = Candidate(0, (200, 200), (-50, -50), 0.0)  # face box = tile box
    half = Candidate(0, (200, 200), (-50, 0), 0.0)  # face box shifted half out
    assert face_fractions(whole, (0, 0, 100, 100), mask, faces)[0] == pytest.approx(1.0)
    assert face_fractions(half, (0, 0, 100, 100), mask, faces)[0] == pytest.approx(0.5)


def test_the_content_term_weighs_most_where_the_target_is_not_flat() -> None:
    from worker.engine.matching import (
        CONTENT_FLOOR,
        CONTENT_SCALE,
        LEVEL0_CONTENT_FLOOR,
        content_gain,
    )

    params = make_params({"w_content": 2.0})
    mask = np.ones((64, 64), np.float32)
    full = 2.0 * CONTENT_SCALE
    assert content_gain(params) == pytest.approx(full)
    flat = content_gain(params, np.full((64, 64), 0.3, np.float32), mask)
    assert flat == pytest.approx(CONTENT_FLOOR * full)
    # the first level's big tiles keep more of it over a flat target
    first = content_gain(params, np.full((64, 64), 0.3, np.float32), mask, level=0)
    assert first == pytest.approx(LEVEL0_CONTENT_FLOOR * full) and first > flat
    textured = content_gain(params, _texture((64, 64)), mask)
    assert flat < textured <= full
    assert content_gain(make_params({"w_content": 0.0}), _texture((64, 64)), mask) == 0.0


class _FacesOf:
    """A library stand-in holding only what keep_faces_whole reads: face boxes."""

    def __init__(self, boxes: list[tuple[float, float, float, float]]) -> None:
        self.boxes = np.array(boxes, np.float32)

    def faces(self, photo: int) -> np.ndarray:
        return self.boxes


def test_overlapping_faces_of_a_group_photo_are_kept_or_left_out_together() -> None:
    """Two faces whose grown boxes overlap (a group photo): in a refinement pass that may
    draw the first face but not all of the second, neither is kept half; before, the
    first was kept and lost the pixels it shares with the second, left out."""
    from worker.engine.faces import keep_faces_whole
    from worker.engine.matching import Candidate

    shape = (40, 40)
    placed = Candidate(0, (40, 40), (0, 0), 0.0)
    # face boxes in fractions: (10..20, 10..20) and (10..20, 18..28) overlap in columns 18-19
    library = _FacesOf([(0.25, 0.25, 0.5, 0.5), (0.25, 0.45, 0.5, 0.7)])
    labels = np.zeros(shape, np.int64)  # the tile (index 0) holds both after the seams
    region = np.ones(shape, bool)
    region[10:20, 27:] = False  # the pass may not draw the second face's last column
    protected = np.zeros(shape, bool)
    keep_faces_whole(labels, [placed], library, protected, region)
    for r0, c0, r1, c1 in face_boxes(placed, library.faces(0), shape):
        share = float((labels[r0:r1, c0:c1] == 0).mean())
        assert share in (0.0, 1.0), f"a face {share:.0%} inside its tile"
    # and one face alone is kept whole and protected from later levels
    alone = _FacesOf([(0.25, 0.25, 0.5, 0.5)])
    labels = np.zeros(shape, np.int64)
    labels[10:20, 18:20] = -1  # the seams gave a sliver of it to the previous collage
    keep_faces_whole(labels, [placed], alone, protected := np.zeros(shape, bool), region)
    assert (labels[10:20, 10:20] == 0).all() and protected[10:20, 10:20].all()
