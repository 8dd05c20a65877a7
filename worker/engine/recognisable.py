"""Will a placement be recognised? The library's own keypoints predict it (issue 14).

The discernibility measure (:mod:`worker.engine.discernibility`) finds a tile's photo
again from the SIFT features of what the tile shows and needs at least
:data:`~worker.engine.recognition.MIN_INLIERS` verified matches. On the dev set a
level-0 tile whose visible region holds fewer than about 20 of its photo's stored
keypoints (the :data:`~worker.engine.recognition.MAX_KEYPOINTS` strongest, kept at index
time) is almost never recognised, one holding 40 or more almost always is: a crop of fog,
of a plain table top or of a slate shows none. So a candidate placement's energy is
multiplied by ``1 + w * max(0, 1 - n / SHOWN_KEYPOINTS)``, ``n`` the keypoints its tile
shows and ``w`` the parameter ``w_recognisable`` (:func:`recognition_factor`): among
placements that match about as well the one a person can recognise wins, and a far better
match still beats it (a flat sky of the target keeps a flat photo when no photo with
content comes close).
Not in the thesis.
"""

from __future__ import annotations

import numpy as np

__all__ = ["SHOWN_KEYPOINTS", "recognition_factor", "shown_keypoints"]

#: Keypoints a tile should show for its photo to be found again (fewer: penalised).
SHOWN_KEYPOINTS = 40


def shown_keypoints(points: np.ndarray, size: tuple[int, int], offset: tuple[int, int],
                    bbox: tuple[int, int, int, int], mask: np.ndarray) -> int:
    """How many of a photo's keypoints a placement shows inside the tile.

    ``points`` (n, >= 2): rows and columns in units of the photo's long side
    (:class:`worker.engine.recognition.PhotoFeatures`); ``size`` the placed photo's
    (h, w) and ``offset`` its top-left, in working pixels; ``bbox`` and ``mask`` the
    tile's box and its mask over it (> 0.5 inside)."""
    if not len(points):
        return 0
    side = float(max(size))
    rows = np.floor(points[:, 0] * side + (offset[0] - bbox[0])).astype(np.int64)
    cols = np.floor(points[:, 1] * side + (offset[1] - bbox[1])).astype(np.int64)
    inside = (rows >= 0) & (rows < mask.shape[0]) & (cols >= 0) & (cols < mask.shape[1])
    return int(np.count_nonzero(mask[rows[inside], cols[inside]] > 0.5))


def recognition_factor(shown: int, weight: float) -> float:
    """Factor on the energy of a placement showing ``shown`` keypoints: 1 from
    :data:`SHOWN_KEYPOINTS` on, ``1 + weight`` for none (``weight`` =
    ``Params.w_recognisable``; 6 at the presets: on the dev set at balanced the
    discernible area went 84% -> 90% and level-0 tiles' 87% -> 94%, with the refinement's
    :data:`worker.engine.refine.PIXEL_SHARE`; 3 gave 89.8% without it, and adding
    ``gain (1 - n / 40)`` to the energy instead 86.5-89.6% for as much accuracy lost)."""
    missing = max(0.0, 1.0 - shown / SHOWN_KEYPOINTS)
    return 1.0 + float(weight) * missing
