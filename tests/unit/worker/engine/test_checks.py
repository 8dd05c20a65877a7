"""Tests of worker.engine._checks: the engine's shared argument checks and their wording."""

from __future__ import annotations

import re

import numpy as np
import pytest

from worker.engine._checks import check_labels, check_map, check_shape


def test_check_shape_names_the_array_the_shape_and_where_it_comes_from():
    check_shape(np.zeros((2, 3)), "offsets", (2, 3))
    with pytest.raises(ValueError, match=re.escape("offsets must have shape (2, 2), got (2, 3)")):
        check_shape(np.zeros((2, 3)), "offsets", (2, 2))
    with pytest.raises(
        ValueError, match=re.escape("mask must have shape (4, 5) (canvas), got (4, 6)")
    ):
        check_shape(np.zeros((4, 6)), "mask", (4, 5), of="canvas")


def test_check_shape_says_numpy_integers_as_plain_numbers():
    with pytest.raises(ValueError, match=re.escape("must have shape (3,), got (2,)")):
        check_shape(np.zeros(2), "shown_sides", (np.int64(3),))


def test_check_map_checks_the_dimensions_before_the_shape_and_converts():
    with pytest.raises(ValueError, match=re.escape("cost must be a 2-D (H, W) array")):
        check_map(np.zeros((4, 5, 1)), "cost", (4, 5), of="canvas")
    with pytest.raises(ValueError, match="cost is empty"):
        check_map(np.zeros((0, 5)), "cost", (0, 5))
    with pytest.raises(ValueError, match=re.escape("cost must have shape (4, 5) (canvas)")):
        check_map(np.zeros((5, 4)), "cost", (4, 5), of="canvas")
    out = check_map([[1, 2], [3, 4]], "cost", (2, 2), dtype=np.float32)
    assert out.dtype == np.float32 and out.shape == (2, 2)


def test_check_labels_takes_the_same_shape_check():
    labels = np.zeros((3, 4), dtype=np.int32)
    assert check_labels(labels, shape=(3, 4)) is labels
    with pytest.raises(
        ValueError, match=re.escape("fallback_labels must have shape (3, 5) (cost), got (3, 4)")
    ):
        check_labels(labels, "fallback_labels", shape=(3, 5), of="cost")
    with pytest.raises(ValueError, match="must be an integer array"):
        check_labels(labels.astype(float), shape=(3, 4))
