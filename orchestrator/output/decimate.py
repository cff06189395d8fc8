"""Decimation of a drawn polyline to what its pixels show.

A line of 40 000 samples across 500 pixel columns draws 80 samples a column, of which only
the column's extremes are visible. The polyline, in display pixels, is cut into runs of
consecutive samples that fall in the same strip of ``1 / per_pixel`` pixel; a run keeps its
first and last sample and the samples of the minimum and maximum of each coordinate, in
their original order. So every strip, hence every pixel column, keeps the minimum and
maximum of its samples (every run of it does), the segments between strips are unchanged,
and what moves stays inside its strip: a fraction of a pixel. For a time series this is the
M4 scheme (first, min, max, last); an x-y curve (path, phase portrait) keeps the x extremes
of its runs too. Non-finite samples (the gaps of a line) are kept and cut runs.
"""
from __future__ import annotations

import numpy as np

#: strips per pixel: a line keeps at most 4 * 4 samples a pixel column (time series)
PER_PIXEL = 4


def _first_where(mask: np.ndarray, run: np.ndarray) -> np.ndarray:
    """Index of the first sample of each run where ``mask`` holds (runs without one: none)."""
    index = np.flatnonzero(mask)
    first = np.ones(index.size, dtype=bool)
    first[1:] = run[index[1:]] != run[index[:-1]]
    return index[first]


def kept_samples(px: np.ndarray, py: np.ndarray, per_pixel: int = PER_PIXEL) -> np.ndarray:
    """The ascending indices of the samples of the polyline (``px``, ``py``), in display
    pixels, that draw the same pixels: per run in one strip of ``1 / per_pixel`` pixel
    column, its first, last and the samples of the extremes of both coordinates."""
    px, py = np.asarray(px, dtype=float), np.asarray(py, dtype=float)
    n = px.size
    if n < 3:
        return np.arange(n)
    finite = np.isfinite(px) & np.isfinite(py)
    strip = np.floor(np.where(finite, px, 0.0) * per_pixel)
    start = np.ones(n, dtype=bool)
    start[1:] = (strip[1:] != strip[:-1]) | ~finite[1:] | ~finite[:-1]
    starts = np.flatnonzero(start)
    run = np.cumsum(start) - 1
    keep = start.copy()
    keep[starts[1:] - 1] = True  # the last sample of each run
    keep[-1] = True
    for value in (px, py):
        value = np.where(finite, value, 0.0)
        for reduce in (np.minimum, np.maximum):
            extreme = reduce.reduceat(value, starts)
            keep[_first_where(finite & (value == extreme[run]), run)] = True
    return np.flatnonzero(keep)
