"""Promptable segmentation on synthetic ray-cast RGB-D frames: boxes and upright cylinders on the
table z = 0, seen by the workcell's top-down camera, with seeded depth noise and holes."""
from __future__ import annotations

import numpy as np
import pytest

from hardware.types import RGBDFrame
from perception.errors import PerceptionError
from perception.segmentation import BoxPrompt, PointPrompt, SegmentationParams, Segmenter, segment
from synthetic_rgbd import HEIGHT, WIDTH, Solid, project, render


def box_of(ids: np.ndarray, k: int) -> BoxPrompt:
    v, u = np.nonzero(ids == k)
    return BoxPrompt(float(u.min()), float(v.min()), float(u.max() + 1), float(v.max() + 1))


def iou(mask: np.ndarray, truth: np.ndarray) -> float:
    return np.count_nonzero(mask & truth) / max(1, np.count_nonzero(mask | truth))


# Touching: a red box against a blue box of the same height, and a yellow cylinder against the red box.
TOUCHING = [
    Solid("box", (-0.03, -0.45), 0.03, 0.02, 0.0, 0.04, (200, 40, 40)),
    Solid("box", (0.03, -0.45), 0.03, 0.025, 0.0, 0.04, (40, 60, 200)),
    Solid("cylinder", (-0.03, -0.40), 0.03, 0.0, 0.0, 0.06, (220, 200, 40)),
]
# Stacked: a small box on a big one of the same colour, off the optical axis so side walls show.
STACKED = [
    Solid("box", (0.10, -0.52), 0.05, 0.04, 0.0, 0.03, (60, 160, 70)),
    Solid("box", (0.10, -0.52), 0.02, 0.015, 0.03, 0.06, (60, 160, 70), yaw=0.4),
]


# Occluded: a thin blue bar lying across a green box splits its top face in two visible pieces.
OCCLUDED = [
    Solid("box", (0.0, -0.45), 0.05, 0.035, 0.0, 0.03, (60, 160, 70)),
    Solid("box", (0.0, -0.45), 0.006, 0.06, 0.03, 0.045, (40, 60, 200)),
]


@pytest.fixture(scope="module")
def touching():
    return render(TOUCHING, seed=1)


@pytest.fixture(scope="module")
def stacked():
    return render(STACKED, seed=2)


@pytest.mark.parametrize("k", [0, 1, 2])
def test_point_prompt_separates_touching_objects(touching, k):
    frame, ids = touching
    u, v = project(*TOUCHING[k].centre, TOUCHING[k].top)
    result = segment(frame, PointPrompt(u, v))
    assert result.prompt == "point"
    assert result.mask.shape == (HEIGHT, WIDTH) and result.mask.dtype == bool
    assert iou(result.mask, ids == k) >= 0.8
    assert 0.0 <= result.score <= 1.0


def test_click_joins_the_pieces_of_an_object_across_an_occluder():
    frame, ids = render(OCCLUDED, seed=4)
    mask = segment(frame, PointPrompt(*project(0.03, -0.45, OCCLUDED[0].top))).mask
    left = (ids == 0) & (np.arange(WIDTH)[None, :] > project(0.0, -0.45, 0.0)[0])  # optical x = -x_base
    assert np.count_nonzero(left) > 200 and np.count_nonzero(ids == 0) > 1.5 * np.count_nonzero(left)
    assert iou(mask, ids == 0) >= 0.8
    assert np.count_nonzero(mask & (ids == 1)) < 0.1 * np.count_nonzero(ids == 1)


def _bar(x0: float, x1: float, y0: float, y1: float) -> Solid:
    return Solid("box", ((x0 + x1) / 2, -0.45 + (y0 + y1) / 2), (x1 - x0) / 2, (y1 - y0) / 2, 0.0, 0.02, (200, 120, 40))


# A square ring of one colour broken at two opposite corners by 4 mm of table (a tape seen from above whose
# thin sides dip below the foreground): two L-shaped pieces that together close round the table inside.
H, W, G = 0.04, 0.012, 0.004
BROKEN_RING = [
    _bar(-H, H - W - G, H - W, H), _bar(-H, -H + W, -H + W + G, H),  # top and left
    _bar(-H, H, -H, -H + W), _bar(H - W, H, -H, H),  # bottom and right
]


@pytest.mark.parametrize("click", [(-0.01, H - W / 2), (0.01, -H + W / 2)], ids=["top", "bottom"])
def test_click_keeps_both_halves_of_a_broken_ring(click):
    frame, ids = render(BROKEN_RING, seed=5)
    mask = segment(frame, PointPrompt(*project(click[0], -0.45 + click[1], 0.02))).mask
    assert iou(mask, ids >= 0) >= 0.85


@pytest.mark.parametrize("k", [0, 1, 2])
def test_box_prompt_separates_touching_objects(touching, k):
    frame, ids = touching
    result = segment(frame, box_of(ids, k))
    assert result.prompt == "box"
    assert iou(result.mask, ids == k) >= 0.8


def test_stacked_object_is_cut_from_the_one_below(stacked):
    frame, ids = stacked
    top = segment(frame, PointPrompt(*project(*STACKED[1].centre, STACKED[1].top)))
    assert iou(top.mask, ids == 1) >= 0.8
    assert np.count_nonzero(top.mask & (ids == 0)) < 0.1 * np.count_nonzero(ids == 1)
    below_u, below_v = project(STACKED[0].centre[0] + 0.04, STACKED[0].centre[1], STACKED[0].top)
    below = segment(frame, PointPrompt(below_u, below_v))
    assert iou(below.mask, ids == 0) >= 0.8
    assert np.count_nonzero(below.mask & (ids == 1)) < 0.2 * np.count_nonzero(ids == 1)  # at most the wall base


@pytest.mark.parametrize("k", [0, 1])
def test_box_prompt_on_stacked_objects(stacked, k):
    frame, ids = stacked
    assert iou(segment(frame, box_of(ids, k)).mask, ids == k) >= 0.8


def _grid_votes(ids: np.ndarray, probability_of) -> np.ndarray:
    """Votes on a 20-pixel grid (the detector's finest cells), each with the probability of the object under it."""
    vs, us = np.mgrid[10:HEIGHT:20, 10:WIDTH:20]
    return np.column_stack((us.ravel(), vs.ravel(), probability_of(ids[vs.ravel(), us.ravel()])))


def test_box_prompt_takes_the_object_the_votes_favour(stacked):
    """A loose box round the small box fits the big one under it better; the cells' votes say which is meant."""
    frame, ids = stacked
    box = box_of(ids, 0)
    votes = _grid_votes(ids, lambda under: np.where(under == 1, 0.6, 0.05))
    assert iou(segment(frame, BoxPrompt(box.u0, box.v0, box.u1, box.v1, votes=votes)).mask, ids == 1) >= 0.8
    # Votes that favour no object leave the choice to the fit; more cells weigh more than one or two.
    even = _grid_votes(ids, lambda under: np.full(under.shape, 0.3))
    assert iou(segment(frame, BoxPrompt(box.u0, box.v0, box.u1, box.v1, votes=even)).mask, ids == 0) >= 0.8


def test_malformed_votes_are_a_bad_prompt(stacked):
    frame, ids = stacked
    box = box_of(ids, 0)
    for votes in (np.zeros((4, 2)), np.array([[10.0, 10.0, np.nan]])):
        with pytest.raises(PerceptionError) as err:
            segment(frame, BoxPrompt(box.u0, box.v0, box.u1, box.v1, votes=votes))
        assert err.value.reason == "bad_prompt"


def test_side_walls_belong_to_the_object(stacked):
    frame, ids = stacked
    walls = (ids == 0) & (frame.depth > 0)
    walls &= np.abs(frame.depth - np.median(frame.depth[ids == 0])) > 0.01  # the visible sides, below the top face
    assert np.count_nonzero(walls) > 50, "scene must show side walls for this test to mean anything"
    mask = segment(frame, box_of(ids, 0)).mask
    assert np.count_nonzero(mask & walls) >= 0.7 * np.count_nonzero(walls)


def test_table_click_is_no_object(touching):
    frame, _ = touching
    with pytest.raises(PerceptionError) as err:
        segment(frame, PointPrompt(*project(0.15, -0.60, 0.0)))
    assert err.value.reason == "no_object_at_point"


def test_empty_table_box_is_no_object(touching):
    frame, _ = touching
    u, v = project(0.15, -0.60, 0.0)
    with pytest.raises(PerceptionError) as err:
        segment(frame, BoxPrompt(u - 10, v - 10, u + 10, v + 10))
    assert err.value.reason == "no_object_in_box"


@pytest.mark.parametrize(
    "prompt",
    [
        PointPrompt(-1, 10),
        PointPrompt(10, HEIGHT),
        PointPrompt(float("nan"), 10),
        BoxPrompt(650, 10, 700, 50),
        BoxPrompt(-50, 10, -5, 50),
        BoxPrompt(10, HEIGHT, 40, HEIGHT + 20),
        BoxPrompt(100, 100, 100, 150),
        BoxPrompt(120, 100, 110, 150),
        (100, 100),
    ],
)
def test_bad_prompts_are_rejected(touching, prompt):
    frame, _ = touching
    with pytest.raises(PerceptionError) as err:
        segment(frame, prompt)
    assert err.value.reason == "bad_prompt"
    assert "\n" not in str(err.value)


def test_box_reaching_past_the_image_edge_is_clipped(touching):
    frame, ids = touching
    box = box_of(ids, 1)
    result = segment(frame, BoxPrompt(box.u0, box.v0, WIDTH + 40.0, box.v1))
    assert iou(result.mask, ids == 1) >= 0.8


def test_fitted_plane_when_the_camera_pose_is_unknown(touching):
    frame, ids = touching
    unknown = RGBDFrame(frame.rgb, frame.depth, frame.K, np.eye(4), 0.0)  # e.g. a dataset image
    u, v = project(*TOUCHING[1].centre, TOUCHING[1].top)
    assert iou(segment(unknown, PointPrompt(u, v)).mask, ids == 1) >= 0.8
    fit = Segmenter(SegmentationParams(plane="fit"))
    assert iou(fit.segment(frame, box_of(ids, 2)).mask, ids == 2) >= 0.8


def test_clear_object_scores_higher_than_a_ragged_one(touching):
    frame, ids = touching
    good = segment(frame, box_of(ids, 1))
    ragged_rgb, ragged_depth = frame.rgb.copy(), frame.depth.copy()
    rng = np.random.default_rng(5)
    n = np.count_nonzero(ids == 1)
    # No coherence in colour or surface (colour alone no longer suffices: the print rule joins a print's pieces).
    ragged_rgb[ids == 1] = rng.integers(0, 255, (n, 3), dtype=np.uint8)
    ragged_depth[ids == 1] += rng.uniform(-0.015, 0.015, n).astype(np.float32)
    ragged = segment(RGBDFrame(ragged_rgb, ragged_depth, frame.K, frame.T_base_camera, 0.0), box_of(ids, 1))
    assert good.score > ragged.score
