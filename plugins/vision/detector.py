"""Stripe detection with subpixel localisation and rejection of spurious blobs (OpenCV).

The light planes draw near-horizontal stripes, thin across (a few pixels) and long along
the rows. Per frame:

1. Ambient light is removed by a vertical top-hat (the image minus its morphological
   opening by a ``tophat_px`` tall line): anything taller than that, a lit wall or a big
   reflection, goes; thin stripes stay.
2. Stripe pixels are the local maxima along each column of at least ``min_peak`` grey
   levels (above the top-hat's floor).
3. Spurious blobs are rejected, each peak counted under its reason: ``short_segment`` if
   its connected component (8-connected, pixels above half ``min_peak``) spans fewer than
   ``min_segment_px`` columns (specks, small reflections); ``thick`` if the run of pixels
   above half the peak's height, up and down its column, is more than ``max_fwhm_px`` long
   (round blobs; a stripe's full width at half maximum is about 3 px); ``local_bump`` if
   fewer than ``min_support`` of its height is carried along the row by a continuous run of
   ``support_run_px`` columns (module section "Support along the stripe").
4. Each kept peak is located to a fraction of a pixel by a 3-point Gaussian fit on the log
   intensities (exact for a Gaussian profile; ECOSYSTEM.md: a few hundredths of a pixel on
   synthetic images, where the argmax alone is about 0.3 px rms).

Support along the stripe. A stripe is a continuous curve across columns; a spurious blob is
a local bump. The support of a pixel is the greyscale opening, by a horizontal line of
``support_run_px`` columns, of the top-hat image first dilated by ``support_rows_px`` rows
up and down: the largest level ``s`` such that some run of ``support_run_px`` consecutive
columns through the pixel stays at ``s`` or brighter within ``support_rows_px`` rows of its
row. The dilation lets a slanted stripe drift by ``support_rows_px`` rows over the run at
its ends, twice that inside (by default 0.21 and 0.43 px per column; on the room's frames
99 % of stripe pixels slope by less than 0.28). A stripe pixel is carried by its own stripe
(support close to its height, also at a stripe's end, where the run lies on one side); a
blob alone is carried by nothing; a blob on or next to a stripe is carried only up to the
stripe's height, and so is a stripe pixel that a blob's flank brightens. The test is the
peak height against its support, a share, not a fixed level: stripe heights span a range
(the projector's fall-off with distance, the albedos).
It is needed beside the other two: blobs of 1.2-2.1 px sigma pass ``thick`` (their FWHM,
cut by the top-hat, is 4 px or less), and ``short_segment`` too, their component widened by
the top-hat's noise above half ``min_peak`` (about 13 % of a frame's pixels) or joined to a
stripe. On the rendered room frames with 40 blobs each, 129 blob points leaked through the
two; 1 through all three (plugins/vision/README.md).

Undistortion and triangulation follow in :mod:`plugins.vision.triangulation`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass(frozen=True)
class StripeDetections:
    """Kept stripe pixels ``(n, 2)`` as distorted ``(u, v)`` (column, subpixel row), their
    top-hat peak heights ``(n,)`` (grey levels), and the rejected peaks by reason."""

    pixels: np.ndarray
    peaks: np.ndarray
    rejected: dict[str, int] = field(default_factory=dict)


@dataclass(frozen=True)
class StripeDetector:
    """Parameters in pixels and grey levels (module doc); ``column_step_px`` keeps one
    column in that many (1: all)."""

    tophat_px: int = 15
    min_peak: float = 10.0
    min_segment_px: int = 12
    max_fwhm_px: int = 4
    column_step_px: int = 1
    support_run_px: int = 15
    support_rows_px: int = 3
    min_support: float = 0.7

    def __post_init__(self) -> None:
        if self.tophat_px < 3 or self.min_peak <= 0 or self.min_segment_px < 1:
            raise ValueError("need tophat_px >= 3, min_peak > 0 and min_segment_px >= 1")
        if self.max_fwhm_px < 1 or self.column_step_px < 1:
            raise ValueError("need max_fwhm_px >= 1 and column_step_px >= 1")
        if self.support_run_px < 1 or self.support_rows_px < 0:
            raise ValueError("need support_run_px >= 1 and support_rows_px >= 0")
        if not 0.0 <= self.min_support <= 1.0:
            raise ValueError(f"need 0 <= min_support <= 1, got {self.min_support}")

    def tophat(self, image: np.ndarray) -> np.ndarray:
        """The ambient-free image (float32): ``image`` minus its vertical opening."""
        img = np.asarray(image)
        if img.ndim != 2:
            raise ValueError(f"need a greyscale image (rows, cols), got shape {img.shape}")
        kernel = cv2.getStructuringElement(cv2.MORPH_RECT, (1, self.tophat_px))
        return cv2.morphologyEx(img.astype(np.float32), cv2.MORPH_TOPHAT, kernel)

    def detect(self, image: np.ndarray) -> StripeDetections:
        """Stripe pixels of one greyscale frame (uint8 or float, ``(rows, cols)``)."""
        t = self.tophat(image)
        h, w = t.shape
        mid = t[1:-1]
        peak = (mid > t[:-2]) & (mid >= t[2:]) & (mid >= self.min_peak)
        if self.column_step_px > 1:
            peak[:, np.arange(w) % self.column_step_px != 0] = False
        rows, cols = np.nonzero(peak)
        rows = rows + 1
        rejected = {"short_segment": 0, "thick": 0, "local_bump": 0}
        if len(rows) == 0:
            return StripeDetections(np.zeros((0, 2)), np.zeros(0), rejected)
        keep = self._long_enough(t, rows, cols)
        rejected["short_segment"] = int((~keep).sum())
        rows, cols = rows[keep], cols[keep]
        thin = self._thin(t, rows, cols)
        rejected["thick"] = int((~thin).sum())
        rows, cols = rows[thin], cols[thin]
        carried = self.support(t)[rows, cols] >= self.min_support * t[rows, cols]
        rejected["local_bump"] = int((~carried).sum())
        rows, cols = rows[carried], cols[carried]
        a, b, c = (np.log(np.maximum(t[rows + k, cols], 0.5)) for k in (-1, 0, 1))
        denom = a - 2.0 * b + c
        with np.errstate(divide="ignore", invalid="ignore"):
            delta = np.where(denom < 0, 0.5 * (a - c) / denom, 0.0)
        delta = np.clip(delta, -0.5, 0.5)
        pixels = np.column_stack([cols.astype(np.float64), rows + delta])
        return StripeDetections(pixels, t[rows, cols].astype(np.float64), rejected)

    def support(self, t: np.ndarray) -> np.ndarray:
        """The support along the stripe of every pixel of the top-hat image ``t`` (module
        doc): its vertical dilation by ``support_rows_px``, opened by a horizontal line of
        ``support_run_px`` columns. Past the image's sides OpenCV's morphology borders let a
        run continue, so a stripe leaving the image keeps its support."""
        rows = cv2.getStructuringElement(cv2.MORPH_RECT, (1, 2 * self.support_rows_px + 1))
        run = cv2.getStructuringElement(cv2.MORPH_RECT, (self.support_run_px, 1))
        return cv2.morphologyEx(cv2.dilate(t, rows), cv2.MORPH_OPEN, run)

    def _long_enough(self, t: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        mask = (t >= 0.5 * self.min_peak).astype(np.uint8)
        _, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
        width = stats[labels[rows, cols], cv2.CC_STAT_WIDTH]
        return width >= self.min_segment_px

    def _thin(self, t: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
        """Whether each peak's run above half its height, along its column, is at most
        ``max_fwhm_px`` long (samples up to one pixel past that either side)."""
        k = self.max_fwhm_px
        offsets = np.arange(-k, k + 1)
        r = np.clip(rows[:, None] + offsets[None, :], 0, t.shape[0] - 1)
        above = t[r, cols[:, None]] >= 0.5 * t[rows, cols][:, None]
        # the contiguous run through the centre: stop at the first sample below half
        up = np.cumprod(above[:, k::-1], axis=1).sum(axis=1)  # centre and upward
        down = np.cumprod(above[:, k:], axis=1).sum(axis=1)  # centre and downward
        run = up + down - 1
        return run <= k
