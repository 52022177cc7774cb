"""Label points, unique names with true spatial words, and SoM marks."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from unograsp.builder import naming
from unograsp.unobench.marks import label_points
from unograsp.builder.som import draw_marks


def _map(shape, boxes):
    m = np.zeros(shape, np.int32)
    for oid, (x0, y0, x1, y1) in boxes.items():
        m[y0:y1, x0:x1] = oid
    return m


@pytest.mark.parametrize("boxes,expected", [
    # a square: the centre
    ({1: (10, 10, 21, 21)}, {1: (15, 15)}),
    # touching the image border: the border counts as mask edge, so the point moves inside
    ({1: (0, 0, 9, 9)}, {1: (4, 4)}),
    # a one-pixel object still gets its only pixel
    ({1: (30, 5, 31, 6)}, {1: (30, 5)}),
    # a long bar: the middle of its ridge x = 2..37 (centroid 19.5, the tie goes to 19), not an end
    ({2: (0, 20, 40, 25)}, {2: (19, 22)}),
])
def test_label_points_hand_checked(boxes, expected):
    assert label_points(_map((40, 40), boxes)) == expected


def test_label_point_lies_deep_inside_an_l_shape():
    m = np.zeros((50, 50), np.int32)
    m[5:45, 5:15] = 1   # vertical arm
    m[35:45, 5:45] = 1  # foot
    (x, y), = label_points(m).values()
    dist = cv2.distanceTransform(np.pad(m == 1, 1).astype(np.uint8), cv2.DIST_L2, 5)
    assert m[y, x] == 1 and dist[y + 1, x + 1] == pytest.approx(dist.max())


def test_objects_without_visible_pixels_get_no_point():
    assert label_points(_map((20, 20), {2: (1, 1, 5, 5)}), ids=[1, 2, 3]) == {2: (2, 2)}


RED_CAN = ("can", "red", "cylindrical")


@pytest.mark.parametrize("words,points,expected", [
    # a unique object keeps its plain name
    ({1: RED_CAN, 2: ("box", "blue", None)}, {1: (5, 5), 2: (50, 5)}, {1: "red can", 2: "blue box"}),
    # two side by side: left and right
    ({1: RED_CAN, 2: RED_CAN}, {1: (100, 40), 2: (10, 42)}, {1: "right red can", 2: "left red can"}),
    # two in a column (same x): top and bottom
    ({1: RED_CAN, 2: RED_CAN}, {1: (30, 90), 2: (30, 10)}, {1: "bottom red can", 2: "top red can"}),
    # three in a row
    ({1: RED_CAN, 2: RED_CAN, 3: RED_CAN}, {1: (50, 9), 2: (5, 10), 3: (90, 12)},
     {1: "middle red can", 2: "left red can", 3: "right red can"}),
    # four in two rows of two
    ({i: RED_CAN for i in (1, 2, 3, 4)}, {1: (10, 10), 2: (60, 12), 3: (12, 70), 4: (62, 72)},
     {1: "top left red can", 2: "top right red can", 3: "bottom left red can", 4: "bottom right red can"}),
    # five in a row: ordinals from the left
    ({i: RED_CAN for i in range(1, 6)}, {i: (10 * i, 5 * (i % 2)) for i in range(1, 6)},
     {i: f"{w} red can from the left" for i, w in zip(range(1, 6), naming.ORDINALS)}),
    # no category word: colour and shape
    ({1: (None, "green", "round")}, {1: (0, 0)}, {1: "green round"}),
    # a generic category takes the shape word, which the longer description then does not repeat
    ({1: ("object", "black", "irregular"), 2: ("object", "black", None)}, {1: (0, 0), 2: (40, 0)},
     {1: "black irregular object", 2: "black object"}),
    # numbered category variants are one kind of thing to a person
    ({1: ("box_1", None, None), 2: ("box_3", None, None)}, {1: (5, 5), 2: (80, 5)},
     {1: "left box", 2: "right box"}),
])
def test_assign_names(words, points, expected):
    names = naming.assign_names(words, points)
    assert names == expected
    assert naming.spatial_words_hold(names, words, points)


def test_unseparable_group_falls_back_to_longer_description_then_numbers():
    # Five objects on a plus sign: x and y both repeat, so no spatial or ordinal word is true.
    pts = {1: (10, 10), 2: (10, 50), 3: (50, 10), 4: (50, 50), 5: (30, 30)}
    shapes = {1: "round", 2: "tall", 3: "flat", 4: "short", 5: "wide"}
    longer = naming.assign_names({i: ("can", "red", shapes[i]) for i in pts}, pts)
    assert longer == {i: f"red {shapes[i]} can" for i in pts}
    numbered = naming.assign_names({i: RED_CAN for i in pts}, pts)
    assert len(set(numbered.values())) == 5 and numbered[1] == "red can number 1"


def test_spatial_check_rejects_false_words():
    words = {1: RED_CAN, 2: RED_CAN}
    points = {1: (10, 5), 2: (90, 5)}
    assert not naming.spatial_words_hold({1: "right red can", 2: "left red can"}, words, points)


def test_check_unique_names_the_clash():
    with pytest.raises(ValueError, match="objects 1 and 2"):
        naming.check_unique({1: "red can", 2: "red can"})


def test_names_on_random_scenes_are_unique_and_true():
    from unograsp.testing.drawn import random_scene

    for seed in range(15):
        view = random_scene(seed, n_objects=(8, 20)).views[0]
        points = label_points(view.instance_map, view.object_ids)
        words = {i: (o.category, o.colour, o.shape) for i, o in view.objects.items()}
        names = naming.assign_names(words, points)
        assert set(names) == set(points)
        naming.check_unique(names)
        assert naming.spatial_words_hold(names, words, points), (seed, names)
        for oid, (x, y) in points.items():
            assert view.instance_map[y, x] == oid


def test_som_marks_are_legible_and_local():
    rgb = np.full((480, 640, 3), 250, np.uint8)  # a white bin: the hardest background for white text
    out = draw_marks(rgb, {7: (100, 100), 12: (400, 300)})
    for x, y in ((100, 100), (400, 300)):
        patch = out[y - 12:y + 13, x - 12:x + 13].reshape(-1, 3)
        assert (patch.max(axis=1) < 60).any()   # the dark disc
        assert (patch.min(axis=1) > 240).any()  # the white digits
    assert (out[450:, :50] == 250).all()  # far from the marks nothing changes
    assert (rgb == 250).all()             # the input is not drawn on
