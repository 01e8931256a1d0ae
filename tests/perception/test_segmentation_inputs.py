"""The segmenter's input checks: prompts, frames and parameters that designate nothing are refused
with the project's error before any stage runs."""
from __future__ import annotations

import numpy as np
import pytest

from hardware.types import RGBDFrame
from perception.errors import PerceptionError
from perception.segmentation import BoxPrompt, PointPrompt, SegmentationParams, Segmenter
from perception.segmentation.inputs import check_frame, check_params, check_prompt

WIDTH, HEIGHT = 160, 120


@pytest.mark.parametrize("prompt", [PointPrompt(WIDTH, 10), PointPrompt(10, -0.5), PointPrompt(np.inf, 10)])
def test_a_click_outside_the_image_is_a_bad_prompt(prompt):
    with pytest.raises(PerceptionError) as err:
        check_prompt(prompt, WIDTH, HEIGHT)
    assert err.value.reason == "bad_prompt"
    assert f"outside the {WIDTH}x{HEIGHT} image" in str(err.value)


def test_a_click_on_the_last_pixel_is_taken():
    check_prompt(PointPrompt(WIDTH - 0.5, HEIGHT - 0.5), WIDTH, HEIGHT)


def test_a_box_reaching_past_the_edge_is_taken_one_wholly_outside_is_not():
    check_prompt(BoxPrompt(WIDTH - 10, 10, WIDTH + 30, 40), WIDTH, HEIGHT)
    with pytest.raises(PerceptionError) as err:
        check_prompt(BoxPrompt(WIDTH, 10, WIDTH + 30, 40), WIDTH, HEIGHT)
    assert err.value.reason == "bad_prompt"


def test_a_frame_with_float_colours_is_a_bad_frame():
    rgb = np.zeros((HEIGHT, WIDTH, 3), np.float32)
    frame = RGBDFrame(rgb=rgb, depth=np.ones((HEIGHT, WIDTH), np.float32), K=np.eye(3), T_base_camera=np.eye(4), stamp=0.0)
    with pytest.raises(PerceptionError) as err:
        check_frame(frame)
    assert err.value.reason == "bad_frame"
    good = RGBDFrame(rgb.astype(np.uint8), frame.depth, frame.K, frame.T_base_camera, 0.0)
    assert check_frame(good) == (HEIGHT, WIDTH)


@pytest.mark.parametrize("params", [SegmentationParams(plane="table"), SegmentationParams(scale=0)])
def test_unusable_parameters_are_refused_when_the_segmenter_is_made(params):
    with pytest.raises(PerceptionError) as err:
        check_params(params)
    assert err.value.reason == "bad_parameters"
    with pytest.raises(PerceptionError):
        Segmenter(params)
