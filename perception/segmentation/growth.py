"""Region growth: from the part a prompt lands on to the object that part belongs to.

Parts are merged into an object when they look like one surface of it (``merge_parts``, ``joins``);
pieces of the object that something standing on it, or a gap of a pixel or two, cuts off are joined
when they lie at its height and have its colour (``pieces_behind_occluders``); its prints (``printed_parts``)
and the fine pieces of its texture (``sheet_parts``) join by where they lie, and a prompt that falls on a
print means the object it is printed on (``printed_on``); for a box prompt,
parts of that colour and height inside the box join as well. ``object_of`` then hands the grown
region to the rules that cut it into objects (``separation``) and give each its side walls (``walls``).

The rules work on part statistics, not pixels: ``Growth`` keeps the running colour sum, pixel count and
reference height of the parts merged so far, against which every candidate part is judged (a texture's
fine pieces join without changing the object's colour).
"""
from __future__ import annotations

import cv2
import numpy as np

from perception.segmentation.inputs import SegmentationParams, gap_kernel
from perception.segmentation.parts import Parts
from perception.segmentation.region import Region
from perception.segmentation.scene import Scene
from perception.segmentation.separation import split_at_necks, without_gap_neighbours
from perception.segmentation.walls import take_walls


def object_of(
    scene: Scene, label: int, seed: tuple[int, int], params: SegmentationParams, box_parts: np.ndarray | None = None
) -> list[Region]:
    """The object that part ``label`` belongs to: its parts merged, pieces split off by things
    standing on it joined, side walls taken back; several when objects of one colour touch over a neck.
    With ``box_parts`` (a flag per part: mostly inside the prompt box), parts of the object's colour and
    height in the box join without touching it; without (a click), a neighbour of the object's colour
    lying a pixel or two away is left out."""
    growth = grow(scene, label, seed, params, box_parts)
    whole, (i0, i1, j0, j1) = _around(scene.parts, growth, params.wall_reach)
    region = Region(whole[i0:i1, j0:j1].astype(bool), i0, j0)
    if box_parts is None:
        region = without_gap_neighbours(scene, region, seed, params)
    return [take_walls(scene, blob, params) for blob in split_at_necks(region, params)]


def object_at(scene: Scene, label: int, pixel: tuple[int, int], params: SegmentationParams) -> Region:
    """The object that part ``label`` belongs to which holds ``pixel`` (one of the part's): of the objects a
    neck split it into, the one holding the pixel, or the first when the split gave the pixel to none."""
    blobs = object_of(scene, label, pixel, params)
    return next((b for b in blobs if b.contains(pixel)), blobs[0])


def grow(
    scene: Scene, label: int, seed: tuple[int, int], params: SegmentationParams, box_parts: np.ndarray | None = None
) -> Growth:
    """The parts of the object that part ``label`` (holding pixel ``seed``) belongs to, before the
    object is cut at necks and given its walls; ``box_parts`` as for ``object_of``."""
    p = params
    parts = scene.parts
    growth = Growth(parts, label)
    merge_parts(parts, growth, [label], p)
    surface = printed_on(parts, growth, p)
    if surface is not None:  # the prompt fell on a stripe or a spot: it means the object it is printed on
        growth.add(surface)
        merge_parts(parts, growth, [surface], p)
    while found := printed_parts(parts, growth, p):
        for b in found:
            growth.add(b)
        merge_parts(parts, growth, found, p)
    for b in sheet_parts(parts, growth, p):
        growth.add_piece(b)
    if box_parts is not None:
        mates = np.flatnonzero(box_parts & like_parts(parts, growth, p.merge_drop, p.merge_rise, p))
        for b in mates:
            growth.add(int(b))
        merge_parts(parts, growth, [int(b) for b in mates], p)
    for _ in range(p.occluder_rounds):
        whole, window = _around(parts, growth, p.occluder_reach)
        i0, i1, j0, j1 = window
        found = pieces_behind_occluders(scene, growth, whole[i0:i1, j0:j1], window, seed, p)
        if not found:
            break
        for b in found:
            growth.add(b)
        merge_parts(parts, growth, found, p)
    return growth


def _around(parts: Parts, growth: Growth, reach: int) -> tuple[np.ndarray, tuple[int, int, int, int]]:
    """The grown parts painted over the working image, and the window (i0, i1, j0, j1) reaching
    ``reach`` working px beyond them on every side, clipped to the image."""
    whole = parts.paint(growth.member)
    j, i, w, h = parts.bounding_rect(whole)
    rows, cols = parts.labels.shape
    return whole, (max(0, i - reach), min(rows, i + h + reach), max(0, j - reach), min(cols, j + w + reach))


class Growth:
    """The parts merged so far into one object, with their colour sum, pixel count and reference height."""

    def __init__(self, parts: Parts, seed: int):
        self.parts = parts
        self.member = np.zeros(parts.count, np.uint8)
        self.member[seed] = 1
        self.rgb_sum = parts.rgb_sum[seed].copy()
        self.area = int(parts.area[seed])
        self.ref = float(parts.mean_h[seed])

    def add(self, b: int) -> None:
        self.member[b] = 1
        self.rgb_sum += self.parts.rgb_sum[b]
        self.area += int(self.parts.area[b])

    def add_piece(self, b: int) -> None:
        """Part ``b`` joins by where it lies (a texture's piece): the object's colour stays what it was."""
        self.member[b] = 1


def merge_parts(parts: Parts, growth: Growth, frontier: list[int], params: SegmentationParams) -> None:
    """Grow over neighbouring parts of the same object.

    A neighbour joins when its colour matches in chromaticity (shading changes brightness, not
    chromaticity), the boundary between them is partly depth-continuous, and it neither stands
    well above the seed part (an object on top) nor, being a large flat surface, lies well below
    it (the object underneath); small steep parts reached by climbing are the walls of something
    standing on the object and stay out.
    """
    p = params
    frontier = list(frontier)
    while frontier:
        a = frontier.pop()
        for b, (_, rise, continuity) in parts.neighbours(a).items():
            if growth.member[b] or continuity <= 0.25 or not joins(parts, growth, b, p):
                continue
            if parts.mean_h[b] > growth.ref + p.merge_rise and (
                continuity < p.rise_continuity
                or parts.steep[a] > p.wall_fraction
                or parts.area[b] > p.rise_max_area
            ):
                continue  # well above the object behind a depth step or up a wall: something standing on it
            if rise > p.edge_height and (parts.area[b] < p.merge_flat_area or parts.steep[b] > p.wall_fraction):
                continue  # climbing a wall (or a speck): the side of something standing on the object
            growth.add(b)
            frontier.append(b)


def smooth_border(count: np.ndarray, smooth: np.ndarray, params: SegmentationParams) -> np.ndarray:
    """Per part, whether it has a border (``count`` boundary pixels, as ``Parts.borders`` gives them) with no
    depth step along ``print_continuity`` of it (``smooth`` of those pixels)."""
    return (count > 0) & (smooth >= params.print_continuity * count)


def printed_parts(parts: Parts, growth: Growth, params: SegmentationParams) -> list[int]:
    """Neighbouring parts of another colour that run mostly along the object, on its surface: its stripes,
    spots and labels.

    A part joins when at least ``print_share`` of its outline borders the object and that border has no
    depth step: a print lies on the object's surface and is surrounded by it, while another object touching
    this one shares a small part of its outline, or stands on it behind a step.
    """
    p = params
    member = growth.member.astype(bool)
    count, smooth, _ = parts.borders(member, ~member)
    printed = (smooth_border(count, smooth, p) & (count >= p.print_share * parts.outline)
               & (parts.steep <= p.wall_fraction))  # a wall seen from above is the side walls' rule's
    return [int(b) for b in np.flatnonzero(printed)]


def printed_on(parts: Parts, growth: Growth, params: SegmentationParams) -> int | None:
    """The larger part that the object so far is printed on, if it is a print: at least ``print_share`` of
    its outline borders that part, without a step along ``print_continuity`` of it and level with it on
    average (within ``print_relief``: a print has no thickness, a thin object lying on another has)."""
    p = params
    member = growth.member.astype(bool)
    inside, _, _ = parts.borders(member, member)
    outline = int(parts.outline[member].sum() - inside.sum())
    count, smooth, rise = parts.borders(member, ~member)
    under = (smooth_border(count, smooth, p) & (count >= p.print_share * outline) & (np.abs(rise) <= p.print_relief)
             & (parts.area > growth.area) & (parts.steep <= p.wall_fraction))
    return int(np.argmax(np.where(under, count, -1))) if under.any() else None


def sheet_parts(parts: Parts, growth: Growth, params: SegmentationParams) -> list[int]:
    """The rest of the object's sheet (its depth-continuous surface, colour ignored) where it continues the
    object without a step: the pieces of a texture too fine, or too broken, for ``printed_parts``.

    A piece of the sheet smaller than ``sheet_piece_area`` joins when its border with the object has no depth
    step along ``print_continuity`` of its length and it lies within the heights ``merge_parts`` allows
    (neither lying on the object nor under it); then its own neighbours are judged, and so on. Larger parts
    are surfaces of their own: another object touching this one at its height, with no step between them,
    is told apart by its colour alone, so only the print rule's long shared outline joins those.
    """
    p = params
    member = growth.member.astype(bool)
    candidate = np.isin(parts.sheet, parts.sheet[member]) & ~member
    candidate &= parts.area < p.sheet_piece_area
    candidate &= parts.mean_h <= growth.ref + p.merge_rise
    candidate &= parts.mean_h >= growth.ref - p.merge_drop
    joined = np.zeros(parts.count, bool)
    while True:
        count, smooth, _ = parts.borders(member, candidate)
        found = candidate & smooth_border(count, smooth, p)
        if not found.any():
            return [int(b) for b in np.flatnonzero(joined)]
        member |= found
        joined |= found
        candidate &= ~found


def joins(parts: Parts, growth: Growth, b: int, params: SegmentationParams) -> bool:
    """Whether part ``b`` may be of the object by its looks: its chromaticity (twice as loose for a speck of
    a pixel or two) and brightness match the object's, and it is not a large surface well below it."""
    p = params
    if parts.brightness[b] <= 0:
        return False
    chroma = growth.rgb_sum / growth.rgb_sum.sum()
    if np.abs(chroma - parts.chroma[b]).sum() > p.merge_chroma * (2.0 if parts.area[b] <= 2 else 1.0):
        return False
    ratio = parts.brightness[b] / (growth.rgb_sum.sum() / growth.area)
    if not (1.0 / p.merge_brightness <= ratio <= p.merge_brightness):
        return False
    h = parts.mean_h[b]
    return not (parts.area[b] >= p.merge_flat_area and h < growth.ref - p.merge_drop)


def like_parts(parts: Parts, growth: Growth, below: float, above: float, params: SegmentationParams) -> np.ndarray:
    """Flag per part: not yet merged, of the object's colour, its mean height within [ref - below, ref + above]."""
    p = params
    chroma = growth.rgb_sum / growth.rgb_sum.sum()
    brightness = growth.rgb_sum.sum() / growth.area
    like = (
        (np.abs(parts.chroma - chroma).sum(axis=1) <= p.merge_chroma)
        & (parts.brightness >= brightness / p.merge_brightness)
        & (parts.brightness <= brightness * p.merge_brightness)
        & (parts.mean_h >= growth.ref - below)
        & (parts.mean_h <= growth.ref + above)
        & (parts.area >= 3)
        & (growth.member == 0)
    )
    like[0] = False
    return like


def pieces_behind_occluders(
    scene: Scene, growth: Growth, inner: np.ndarray, window, seed, params: SegmentationParams
) -> list[int]:
    """Parts of the object's colour at its height that the object reaches only across pixels standing
    higher than it (other objects lying on it) or across a gap of a pixel or two."""
    p = params
    parts = scene.parts
    i0, i1, j0, j1 = window
    like = like_parts(parts, growth, p.occluder_height, p.occluder_height, p)
    if not np.any(like):
        return []
    labels = parts.labels[i0:i1, j0:j1]
    candidate = like[labels]
    if not np.any(candidate):
        return []
    higher = scene.height[i0:i1, j0:j1] > growth.ref + p.occluder_height
    # Crossing a gap of a pixel or two (a thin object dipping under the foreground height, a crease).
    near = cv2.dilate(inner.astype(np.uint8), gap_kernel(p)).astype(bool)
    passable = (near | higher | candidate).astype(np.uint8)
    fill = np.zeros((passable.shape[0] + 2, passable.shape[1] + 2), np.uint8)
    cv2.floodFill(passable, fill, (seed[1] - j0, seed[0] - i0), 1, 0, 0, 4 | cv2.FLOODFILL_MASK_ONLY | (1 << 8))
    reached = fill[1:-1, 1:-1].astype(bool) & candidate
    return [int(b) for b in np.unique(labels[reached])]
