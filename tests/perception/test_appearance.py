"""Colour signatures: one object's colours match under shading, two objects' colours do not."""
from __future__ import annotations

import numpy as np
import pytest

from hardware.types import RGBDFrame
from perception.appearance import colour_distance, colour_match, colour_signature, same_colour
from perception.errors import PerceptionError

# The simulation's horse and mango: hues 3 degrees apart, told apart by saturation.
HORSE, MANGO, BOX = (128, 77, 38), (242, 128, 26), (204, 38, 38)


def frame_of(*patches):
    """A 60x120 frame whose patches (colour, brightness) fill columns of 40 px each, with a shading ramp."""
    rgb = np.zeros((60, 40 * len(patches), 3), np.uint8)
    ramp = np.linspace(0.6, 1.0, 60)[:, None, None]  # light falls off across an object
    for i, (colour, brightness) in enumerate(patches):
        rgb[:, 40 * i:40 * (i + 1)] = np.clip(np.asarray(colour) * brightness * ramp, 0, 255)
    return RGBDFrame(rgb, np.ones(rgb.shape[:2], np.float32), np.eye(3), np.eye(4), 0.0)


def columns(frame, i):
    mask = np.zeros(frame.rgb.shape[:2], bool)
    mask[:, 40 * i:40 * (i + 1)] = True
    return mask


def test_one_object_in_light_and_shade_matches_itself():
    frame = frame_of((HORSE, 1.0), (HORSE, 0.7))
    lit, shaded = (colour_signature(frame, columns(frame, i)) for i in range(2))
    assert colour_distance(lit, shaded) < 0.2
    assert same_colour(lit, shaded)


@pytest.mark.parametrize("other", [MANGO, BOX])
def test_objects_of_other_colours_do_not_match(other):
    frame = frame_of((HORSE, 1.0), (other, 1.0))
    horse, other_signature = (colour_signature(frame, columns(frame, i)) for i in range(2))
    assert colour_distance(horse, other_signature) > 0.8
    assert not same_colour(horse, other_signature)


def test_a_mask_of_another_size_or_empty_is_refused():
    frame = frame_of((HORSE, 1.0))
    with pytest.raises(PerceptionError, match="does not match"):
        colour_signature(frame, np.ones((10, 10), bool))
    with pytest.raises(PerceptionError, match="empty mask"):
        colour_signature(frame, np.zeros(frame.rgb.shape[:2], bool))


def test_colour_match_marks_the_object_s_colours_in_light_and_shade_only():
    frame = frame_of((HORSE, 1.0), (HORSE, 0.7), (MANGO, 1.0))
    horse = colour_signature(frame, columns(frame, 0))
    match = colour_match(frame, horse)
    assert match[columns(frame, 0)].mean() > 0.95
    assert match[columns(frame, 1)].mean() > 0.8  # shading keeps hue and saturation
    assert match[columns(frame, 2)].mean() < 0.05
