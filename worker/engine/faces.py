"""Faces in placed photos: never cut by a seam or a tile boundary (issue 14).

The thesis names faces cut by tile boundaries among its weaknesses (figure 7.3).
Matching already avoids placements whose tile would cut a face
(:func:`worker.engine.matching.face_fractions`); after the path-cost seams
(:mod:`worker.engine.seams`), :func:`keep_faces_whole` gives each face wholly to
its tile or takes it away from it, and protects the faces kept from the
refinement levels. Face boxes come from the index
(:meth:`worker.engine.store.Library.faces`, :func:`worker.engine.content.detect_faces`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from .content import merge_boxes
from .matching import Candidate

__all__ = ["face_boxes", "keep_faces_whole"]


def face_boxes(candidate: Candidate, faces: np.ndarray,
               shape: tuple[int, int]) -> list[tuple[int, int, int, int]]:
    """The photo's face boxes (fractions, :meth:`Library.faces`) placed as
    ``candidate`` places it: ``(r0, c0, r1, c1)`` working pixels, clipped to the
    canvas (boxes left empty by the clipping are dropped)."""
    h, w = candidate.size
    r, c = candidate.offset
    boxes = []
    for f0, g0, f1, g1 in np.asarray(faces, float).reshape(-1, 4):
        box = (max(0, math.floor(r + f0 * h)), max(0, math.floor(c + g0 * w)),
               min(shape[0], math.ceil(r + f1 * h)), min(shape[1], math.ceil(c + g1 * w)))
        if box[2] > box[0] and box[3] > box[1]:
            boxes.append(box)
    return boxes


def _face_groups(boxes: list[tuple[int, int, int, int]]) -> list[tuple[int, int, int, int]]:
    """Overlapping face boxes of one photo (the faces of a group photo, grown by 15% at
    index time) as their unions: kept whole or left out together, since a face kept
    whole next to a neighbour left out would lose the pixels they share."""
    if len(boxes) < 2:
        return boxes
    return [tuple(int(v) for v in box) for box in merge_boxes(np.array(boxes, float))]


def keep_faces_whole(labels: np.ndarray, chosen: Sequence[Candidate], library,
                      protected: np.ndarray, region: np.ndarray | None) -> None:
    """No seam through a face (issue 14; thesis figure 7.3 names the weakness).

    A face of a chosen photo whose tile holds at least half of it after the
    path-cost seams is given wholly to that tile (when this pass may draw all of it
    and no earlier face is kept there) and marked ``protected``, so refinement
    levels do not cut it either. Any other face is taken from its tile:
    in a refinement pass the previous collage shows there, in the first pass the
    neighbour holding most of the face's box (whose photo covers it).
    ``labels`` and ``protected`` are updated in place.
    """
    faces_of = getattr(library, "faces", None)
    if not callable(faces_of):
        return
    covers = [(c.offset[0], c.offset[1], c.offset[0] + c.size[0], c.offset[1] + c.size[1])
              for c in chosen]
    for i, candidate in enumerate(chosen):
        for r0, c0, r1, c1 in _face_groups(face_boxes(candidate, faces_of(candidate.photo),
                                                      labels.shape)):
            window = labels[r0:r1, c0:c1]
            mine = window == i
            if not mine.any():
                continue
            free = ~protected[r0:r1, c0:c1]
            if region is not None:
                free &= region[r0:r1, c0:c1]
            if mine.mean() >= 0.5 and free.all():
                window[:] = i
                protected[r0:r1, c0:c1] = True
            elif region is not None:
                window[mine] = -1
            else:
                others = window[~mine & (window >= 0)]
                if others.size:
                    j = int(np.bincount(others).argmax())
                    a0, b0, a1, b1 = covers[j]
                    if a0 <= r0 and b0 <= c0 and a1 >= r1 and b1 >= c1:
                        window[mine] = j
