"""Parts: the pieces of surface of one colour without depth steps that objects are merged from.

A pixel graph over the foreground links 4-neighbours that are depth-continuous and colour-similar,
with creases (the height dips between two rounded objects that touch) cut out; its components are
the parts. The same graph linked by depth alone gives the "sheets" the parts lie on (an object's
stripes and spots share its sheet; a step or a crease cuts one). ``Parts`` keeps, per part, what the
merging rules ask of it (pixel count, colour, mean height, share of steep pixels, sheet) and the
boundaries between parts, so that growing an object costs per part, not per pixel.
"""
from __future__ import annotations

import cv2
import numpy as np

from perception.segmentation.inputs import SegmentationParams


def build_graph(
    h: np.ndarray, foreground: np.ndarray, rgb: np.ndarray, params: SegmentationParams
) -> tuple[np.ndarray, np.ndarray, "Parts"]:
    """The links between horizontal and vertical neighbours over the working image, and the parts.
    ``h`` heights above the plane, ``rgb`` the subsampled colour image."""
    p = params
    # The graph is built only around the foreground (with room for the crease filter).
    rows, cols = foreground.shape
    fj, fi, fw, fh = cv2.boundingRect(foreground.astype(np.uint8))
    m = p.crease_radius + 1
    r0, r1 = max(0, fi - m), max(min(rows, fi + fh + m), max(0, fi - m) + 1)
    c0, c1 = max(0, fj - m), max(min(cols, fj + fw + m), max(0, fj - m) + 1)
    crop = (slice(r0, r1), slice(c0, c1))
    hc, fg = h[crop], foreground[crop]
    rgb = cv2.medianBlur(rgb[crop], 3)
    # Creases (the height dips between two rounded objects that touch) separate objects of one colour.
    filled = np.where(fg, hc, np.float32(0.0))
    crease_kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (2 * p.crease_radius + 1,) * 2)
    crease = cv2.morphologyEx(filled, cv2.MORPH_BLACKHAT, crease_kernel) > p.crease_depth
    nodes = fg & ~crease
    # Links between 4-neighbours: both nodes, depth-continuous, colour-similar.
    lx = _links(hc[:, 1:], hc[:, :-1], rgb[:, 1:], rgb[:, :-1], p) & nodes[:, 1:] & nodes[:, :-1]
    ly = _links(hc[1:], hc[:-1], rgb[1:], rgb[:-1], p) & nodes[1:] & nodes[:-1]
    graph = np.zeros((2 * nodes.shape[0] - 1, 2 * nodes.shape[1] - 1), np.uint8)
    graph[0::2, 0::2] = nodes
    graph[0::2, 1::2] = lx
    graph[1::2, 0::2] = ly
    count, crop_labels = cv2.connectedComponents(graph, connectivity=4, ltype=cv2.CV_32S)
    crop_labels = crop_labels[0::2, 0::2]
    labels = np.zeros((rows, cols), np.int32)
    labels[crop] = crop_labels
    link_x = np.zeros((rows, cols - 1), bool)
    link_x[r0:r1, c0 : c1 - 1] = lx
    link_y = np.zeros((rows - 1, cols), bool)
    link_y[r0 : r1 - 1, c0:c1] = ly
    parts = Parts(labels, crop_labels, (r0, c0), count, hc, rgb, p.merge_step, p.edge_height,
                  steep_pixels(hc, p.wall_slope))
    return link_x, link_y, parts


_CHANNEL_SUM = np.ones((1, 3), np.float32)


def _links(h_a, h_b, rgb_a, rgb_b, p: SegmentationParams) -> np.ndarray:
    colour = cv2.transform(cv2.absdiff(rgb_a, rgb_b), _CHANNEL_SUM)  # L1 over the channels, saturating at 255
    return (np.abs(h_a - h_b) <= p.edge_height) & (colour <= p.edge_colour)


def _components(count: int, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Per node of a graph of ``count`` nodes with edges ``lo``-``hi``, the smallest node of its component."""
    label = np.arange(count)
    while True:
        low = np.minimum(label[lo], label[hi])
        new = label.copy()
        np.minimum.at(new, lo, low)
        np.minimum.at(new, hi, low)
        new = new[new]  # each node takes its label's label: long chains collapse in a few rounds
        if np.array_equal(new, label):
            return label
        label = new


def steep_pixels(h: np.ndarray, slope: float) -> np.ndarray:
    """Pixels on a steep surface: the height falls (or rises) by more than ``slope`` on both sides along
    a row or a column. A flat surface next to a wall is not steep, though one of its neighbours differs."""
    out = np.zeros(h.shape, bool)
    before, after = h[:, 1:-1] - h[:, :-2], h[:, 2:] - h[:, 1:-1]
    out[:, 1:-1] |= (before * after > 0) & (np.minimum(np.abs(before), np.abs(after)) > slope)
    before, after = h[1:-1] - h[:-2], h[2:] - h[1:-1]
    out[1:-1] |= (before * after > 0) & (np.minimum(np.abs(before), np.abs(after)) > slope)
    return out


class Parts:
    """The graph's components ("parts": pieces of surface of one colour without depth steps) with their
    pixel count, colour sum, mean height, and the boundaries between them."""

    def __init__(self, labels: np.ndarray, crop_labels: np.ndarray, origin: tuple[int, int], count: int,
                 h: np.ndarray, rgb: np.ndarray, step: float, sheet_step: float, steep: np.ndarray):
        """``labels`` over the working image; ``crop_labels``, ``h``, ``rgb`` over the window holding all
        parts, whose top-left working pixel is ``origin`` (row, column). A boundary pixel pair is continuous
        within ``step`` (m); the parts whose boundaries hold a pair within ``sheet_step`` (the graph's own
        depth link) lie on one sheet."""
        self.labels, self.count = labels, count
        self._crop_labels = crop_labels
        self._r0, self._c0 = origin
        labels = crop_labels
        where = np.flatnonzero(labels)
        flat = labels.ravel()[where]
        self.area = np.bincount(flat, minlength=count)
        colours = rgb.reshape(-1, 3)[where].astype(np.float64)
        self.rgb_sum = np.stack([np.bincount(flat, colours[:, c], minlength=count) for c in range(3)], axis=1)
        self.mean_h = np.bincount(flat, h.ravel()[where], minlength=count) / np.maximum(self.area, 1)
        totals = self.rgb_sum.sum(axis=1)
        self.chroma = self.rgb_sum / np.maximum(totals, 1e-9)[:, None]
        self.brightness = totals / np.maximum(self.area, 1)
        # Share of each part's pixels on steep surfaces: walls seen from above.
        self.steep = np.bincount(flat, steep.ravel()[where], minlength=count) / np.maximum(self.area, 1)
        # Outline length of each part (its pixel pairs with any other label, the table's included), and the
        # boundary pixel pairs between two different parts, ordered (low label, high label).
        self.outline = np.zeros(count, np.int64)
        pairs = []
        for a, b, ha, hb in (
            (labels[:, :-1], labels[:, 1:], h[:, :-1], h[:, 1:]),
            (labels[:-1], labels[1:], h[:-1], h[1:]),
        ):
            differ = a != b
            self.outline += np.bincount(a[differ], minlength=count) + np.bincount(b[differ], minlength=count)
            sel = differ & (a > 0) & (b > 0)
            pairs.append((a[sel], b[sel], (hb[sel] - ha[sel])))
        self.outline[0] = 0
        la = np.concatenate([q[0] for q in pairs])
        lb = np.concatenate([q[1] for q in pairs])
        dh = np.concatenate([q[2] for q in pairs])
        swap = la > lb
        lo, hi = np.where(swap, lb, la), np.where(swap, la, lb)
        rise = np.where(swap, -dh, dh)  # height of the high-label side minus the low-label side
        keys, inverse = np.unique(lo.astype(np.int64) * count + hi, return_inverse=True)
        n = np.bincount(inverse, minlength=len(keys))
        self._pair_lo, self._pair_hi = (keys // count).astype(np.int64), (keys % count).astype(np.int64)
        self._pair_count = n
        self._pair_rise = np.bincount(inverse, rise, minlength=len(keys)) / np.maximum(n, 1)
        self._pair_continuity = np.bincount(inverse, np.abs(rise) <= step, minlength=len(keys)) / np.maximum(n, 1)
        linked = np.bincount(inverse, np.abs(rise) <= sheet_step, minlength=len(keys)) > 0
        # Per part, the sheet it lies on (its smallest part label; 0 for the background): within a part every
        # link is depth-continuous, so the sheets are the components of the parts joined by such a pair.
        self.sheet = _components(count, self._pair_lo[linked], self._pair_hi[linked])
        order_lo, order_hi = np.argsort(self._pair_lo, kind="stable"), np.argsort(self._pair_hi, kind="stable")
        self._by_lo, self._lo_sorted = order_lo, self._pair_lo[order_lo]
        self._by_hi, self._hi_sorted = order_hi, self._pair_hi[order_hi]
        self._cache: dict[int, dict[int, tuple[int, float, float]]] = {}

    def paint(self, flags: np.ndarray) -> np.ndarray:
        """uint8 working image: 1 where the part's flag is set (parts live in the crop, nothing outside)."""
        out = np.zeros(self.labels.shape, np.uint8)
        h, w = self._crop_labels.shape
        out[self._r0 : self._r0 + h, self._c0 : self._c0 + w] = flags[self._crop_labels]
        return out

    def bounding_rect(self, painted: np.ndarray) -> tuple[int, int, int, int]:
        """cv2.boundingRect of a painted image, looking only inside the crop."""
        h, w = self._crop_labels.shape
        j, i, bw, bh = cv2.boundingRect(painted[self._r0 : self._r0 + h, self._c0 : self._c0 + w])
        return j + self._c0, i + self._r0, bw, bh

    def borders(self, sources: np.ndarray, eligible: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per part, its boundary pixels with the ``sources`` parts, how many of them have no depth step, and
        the part's mean rise over the sources along them (m), for the ``eligible`` parts only (zero
        elsewhere); both flags are arrays over the parts."""
        lo, hi = self._pair_lo, self._pair_hi
        n, continuous = self._pair_count, self._pair_count * self._pair_continuity
        rise = self._pair_count * self._pair_rise  # of the high label over the low one
        to_hi, to_lo = sources[lo] & eligible[hi], sources[hi] & eligible[lo]

        def total(values: np.ndarray, sign: float = 1.0) -> np.ndarray:
            return (np.bincount(hi[to_hi], values[to_hi], minlength=self.count)
                    + sign * np.bincount(lo[to_lo], values[to_lo], minlength=self.count))

        count = total(n)
        return count, total(continuous), total(rise, -1.0) / np.maximum(count, 1)

    def neighbours(self, a: int) -> dict[int, tuple[int, float, float]]:
        """Parts bordering part ``a``: {label: (boundary pixels, mean rise of that part over a,
        continuous fraction of the boundary)}."""
        found = self._cache.get(a)
        if found is not None:
            return found
        found = {}
        for order, sorted_labels, other, sign in (
            (self._by_lo, self._lo_sorted, self._pair_hi, 1.0),
            (self._by_hi, self._hi_sorted, self._pair_lo, -1.0),
        ):
            first, last = np.searchsorted(sorted_labels, [a, a + 1])
            for k in order[first:last]:
                found[int(other[k])] = (
                    int(self._pair_count[k]), sign * float(self._pair_rise[k]), float(self._pair_continuity[k])
                )
        self._cache[a] = found
        return found


def chroma_distance(parts: "Parts", labels_a: np.ndarray, labels_b: np.ndarray) -> float:
    """Chromaticity distance between two sets of pixels, given by the labels of the parts they lie on."""
    def chroma(labels: np.ndarray) -> np.ndarray:
        counts = np.bincount(labels[labels > 0], minlength=parts.count).astype(np.float64)
        rgb = (counts[:, None] * parts.rgb_sum / np.maximum(parts.area, 1)[:, None]).sum(axis=0)
        return rgb / max(rgb.sum(), 1e-9)

    return float(np.abs(chroma(labels_a) - chroma(labels_b)).sum())
