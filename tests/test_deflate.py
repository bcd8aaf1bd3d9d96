"""The PNG writer's own deflate: Pillow and zlib decode its PNGs and streams back to the bytes."""

import io
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from pointslice.export.deflate import huffman_lengths, zlib_rle
from pointslice.export.raster import png_bytes, png_mask


def decoded(png):
    from PIL import Image

    img = Image.open(io.BytesIO(png))
    assert img.mode == "L"
    return np.asarray(img)


def banded(h, w, top, bottom, seed):
    """A mask of zeros with a band of random 0 / 255 runs and grey pixels between ``top``
    zero rows and ``bottom`` zero rows."""
    rng = np.random.default_rng(seed)
    mask = np.zeros((h, w), np.uint8)
    band = np.where(rng.random((h - top - bottom, w)) < 0.5, 255, 0)
    band = np.maximum.accumulate(band, axis=1) * (rng.random((h - top - bottom, 1)) < 0.8)  # long runs
    grey = rng.random(band.shape) < 0.05
    band[grey] = rng.integers(1, 255, grey.sum())
    mask[top:h - bottom] = band
    return mask


MASKS = {
    "zero bands": banded(301, 257, 120, 90, 1),
    "odd width, band at the top": banded(64, 1001, 0, 40, 2),
    "all zero": np.zeros((77, 333), np.uint8),
    "all full": np.full((50, 517), 255, np.uint8),
    "one row": banded(1, 999, 0, 0, 3),
    "one pixel": np.full((1, 1), 7, np.uint8),
    "noise": np.random.default_rng(4).integers(0, 256, (40, 31)).astype(np.uint8),
}


@pytest.mark.parametrize("name", MASKS)
def test_png_decodes_to_the_mask(name):
    mask = MASKS[name]
    assert np.array_equal(decoded(png_bytes(mask)), mask)
    rows = png_mask(mask.shape)  # the rasteriser's layout: the same image without a copy
    rows[:] = mask
    assert np.array_equal(decoded(png_bytes(rows)), mask)


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7, 8, 9, 258, 259, 260, 261, 262, 516, 517, 518, 519, 100_003])
def test_runs_about_the_match_lengths(n):
    """A run of n bytes is a literal then matches of up to 258: every cut at the limits."""
    raw = np.r_[np.full(n, 9, np.uint8), np.zeros(n, np.uint8), [1, 2, 2]].astype(np.uint8)
    z = zlib_rle(raw)
    assert zlib.decompress(z) == raw.tobytes()  # zlib checks the adler32 too


def test_skewed_frequencies_keep_codes_within_15_bits():
    """Fibonacci frequencies make Huffman's tree 24 deep: the lengths must be cut to 15 and
    still make a complete code (Kraft's sum 1), and the stream must decode."""
    fib = [1, 1]
    while len(fib) < 25:
        fib.append(fib[-1] + fib[-2])
    freq = np.zeros(286, np.int64)
    freq[:25] = fib
    assert huffman_lengths(freq, 64).max() == 24  # Huffman's own: one more level a symbol
    lengths = huffman_lengths(freq, 15)
    assert lengths.max() <= 15 and (lengths[:25] > 0).all() and not lengths[25:].any()
    assert sum(2.0 ** -n for n in lengths[lengths > 0]) == 1.0
    rng = np.random.default_rng(5)
    raw = rng.permutation(np.repeat(np.arange(25, dtype=np.uint8), [f // 8 + 1 for f in fib]))
    assert zlib.decompress(zlib_rle(raw)) == raw.tobytes()


@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 40), w=st.integers(1, 70), top=st.integers(0, 40), bottom=st.integers(0, 40),
       seed=st.integers(0, 2**32 - 1))
def test_random_banded_masks_decode(h, w, top, bottom, seed):
    top, bottom = min(top, h), min(bottom, h - min(top, h))
    mask = banded(h, w, top, bottom, seed)
    assert np.array_equal(decoded(png_bytes(mask)), mask)
