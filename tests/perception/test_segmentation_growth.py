"""Region growth: which parts join the prompted part's object, on height fields with exact heights."""
from __future__ import annotations

from dataclasses import replace

import numpy as np

from perception.segmentation.growth import grow, object_of
from perception.segmentation.inputs import SegmentationParams
from perception.segmentation.scene import prepare
from synthetic_rgbd import empty_table, height_field_frame

PARAMS = SegmentationParams()
RED, BLUE = (200, 40, 40), (40, 60, 200)


def _members(scene, seed):
    """Labels of the parts grown from the part at working pixel ``seed``."""
    growth = grow(scene, int(scene.parts.labels[seed]), seed, PARAMS)
    return set(np.flatnonzero(growth.member).tolist())


def test_a_facet_a_small_step_up_joins_an_object_standing_on_it_does_not():
    heights, rgb = empty_table()
    heights[20:80, 20:60], rgb[20:80, 20:90] = 0.03, RED
    heights[20:80, 60:90] = 0.038  # a facet 8 mm up: cut from the base by the graph, within merge_step
    heights[40:60, 30:50] = 0.06  # a red box standing on the base
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    labels = scene.parts.labels
    base, facet, on_top = labels[15, 12], labels[15, 37], labels[25, 20]
    assert len({base, facet, on_top}) == 3 and min(base, facet, on_top) > 0
    members = _members(scene, (15, 12))
    assert base in members and facet in members
    assert on_top not in members


def test_pieces_cut_apart_by_something_lying_on_the_object_join_a_look_alike_across_table_does_not():
    heights, rgb = empty_table()
    heights[30:70, 20:80], rgb[30:70, 20:80] = 0.03, RED
    heights[20:80, 46:54], rgb[20:80, 46:54] = 0.045, BLUE  # a blue bar lying across the red box
    heights[30:70, 90:130], rgb[30:70, 90:130] = 0.03, RED  # a second red box, 5 working px away
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    labels = scene.parts.labels
    left, right, look_alike = labels[25, 15], labels[25, 35], labels[25, 55]
    assert len({left, right, look_alike}) == 3 and min(left, right, look_alike) > 0
    members = _members(scene, (25, 15))
    assert right in members
    assert look_alike not in members
    (region,) = object_of(scene, int(left), (25, 15), PARAMS)
    assert region.contains((25, 35)) and not region.contains((25, 55)) and not region.contains((25, 25))


def test_a_box_prompt_joins_parts_of_the_objects_colour_and_height_inside_the_box():
    heights, rgb = empty_table()
    heights[30:70, 20:60], rgb[30:70, 20:60] = 0.03, RED
    heights[30:70, 70:110], rgb[30:70, 70:110] = 0.03, RED  # 5 working px of table between them
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    labels = scene.parts.labels
    first, second = int(labels[25, 15]), int(labels[25, 45])
    assert second not in _members(scene, (25, 15))  # a click keeps them apart
    in_box = np.zeros(scene.parts.count, bool)
    in_box[[first, second]] = True
    growth = grow(scene, first, (25, 15), PARAMS, box_parts=in_box)
    assert growth.member[second]


def test_the_stripes_and_spots_of_a_printed_object_join_it_a_neighbour_of_its_height_does_not():
    heights, rgb = empty_table()
    heights[20:100, 20:100] = 0.03
    for k, c0 in enumerate(range(20, 100, 8)):  # stripes 4 working px wide, across the object
        rgb[20:100, c0 : c0 + 8] = RED if k % 2 == 0 else BLUE
    rgb[40:48, 30:34] = (240, 240, 60)  # a yellow spot on a stripe
    heights[20:100, 100:124], rgb[20:100, 100:124] = 0.03, (40, 180, 60)  # a green box of the same height, touching
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    labels = scene.parts.labels
    stripes = {int(labels[30, j]) for j in range(12, 50, 4)}
    spot, neighbour = int(labels[22, 16]), int(labels[30, 56])
    assert len(stripes) == 10 and spot not in stripes and neighbour not in stripes
    members = _members(scene, (30, 12))
    assert stripes <= members and spot in members
    assert neighbour not in members


def test_a_fine_checkerboard_joins_as_one_object_a_neighbour_of_its_height_does_not():
    heights, rgb = empty_table()
    heights[20:92, 20:92] = 0.03
    for i in range(20, 92, 6):  # squares of 3 working px: each borders the others over a quarter of its outline
        for j in range(20, 92, 6):
            rgb[i : i + 6, j : j + 6] = RED if ((i + j) // 6) % 2 == 0 else BLUE
    heights[20:92, 92:116], rgb[20:92, 92:116] = 0.03, (40, 180, 60)  # a green box of the same height, touching
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    labels = scene.parts.labels
    squares = {int(labels[i, j]) for i in range(11, 46, 3) for j in range(11, 46, 3)}
    neighbour = int(labels[30, 52])
    assert len(squares) >= 100 and neighbour not in squares
    members = _members(scene, (25, 25))
    assert squares <= members and neighbour not in members
    # Without the sheet's pieces the print rule alone leaves most of the board out.
    growth = grow(scene, int(labels[25, 25]), (25, 25), replace(PARAMS, sheet_piece_area=0))
    assert len(squares & set(np.flatnonzero(growth.member).tolist())) < len(squares) / 2


def test_a_click_on_a_spot_means_the_object_it_is_printed_on_a_thin_object_lying_there_stays_itself():
    heights, rgb = empty_table()
    heights[20:100, 20:100], rgb[20:100, 20:100] = 0.03, RED
    rgb[50:58, 50:58] = BLUE  # a spot, level with the surface
    heights[70:86, 70:86], rgb[70:86, 70:86] = 0.038, BLUE  # a card 8 mm thick lying on the object
    scene = prepare(height_field_frame(heights, rgb), PARAMS)
    labels = scene.parts.labels
    body, spot, card = int(labels[15, 15]), int(labels[27, 27]), int(labels[39, 39])
    assert len({body, spot, card}) == 3 and min(body, spot, card) > 0
    assert body in _members(scene, (27, 27))
    assert body not in _members(scene, (39, 39))
