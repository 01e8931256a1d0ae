"""mask_pixels gives exactly what np.nonzero gives, in its order, for every kind of mask."""
import numpy as np
import pytest

from perception.pixels import mask_pixels


@pytest.mark.parametrize("seed", range(5))
def test_same_pixels_in_the_same_order_as_nonzero(seed):
    rng = np.random.default_rng(seed)
    mask = np.zeros((48, 64), bool)
    r0, c0 = rng.integers(0, 40), rng.integers(0, 56)
    mask[r0 : r0 + 8, c0 : c0 + 8] = rng.random((8, 8)) < 0.5
    mask[rng.integers(0, 48), rng.integers(0, 64)] = True  # a stray pixel widens the box
    rows, cols = mask_pixels(mask)
    expected_rows, expected_cols = np.nonzero(mask)
    np.testing.assert_array_equal(rows, expected_rows)
    np.testing.assert_array_equal(cols, expected_cols)


def test_masks_at_the_image_edges_views_and_other_dtypes():
    mask = np.zeros((30, 40), np.uint8)
    mask[0, 0] = mask[29, 39] = 255
    for m in (mask, mask.astype(bool), mask.T, mask[::2, ::3]):
        got, expected = mask_pixels(m), np.nonzero(m)
        np.testing.assert_array_equal(got[0], expected[0])
        np.testing.assert_array_equal(got[1], expected[1])


def test_an_empty_mask_has_no_pixels():
    rows, cols = mask_pixels(np.zeros((10, 10), bool))
    assert rows.size == 0 and cols.size == 0
