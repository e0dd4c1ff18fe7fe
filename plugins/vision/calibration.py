"""Camera calibration from chessboard images (OpenCV: Zhang's method), and synthetic
chessboard images of a known camera to test it with.

The intrinsics and distortion follow OpenCV's conventions (:mod:`plugins.vision.camera`);
the mounting on the vehicle is not found here (it comes from the rig file).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from plugins.vision.camera import CameraModel, CameraMount, Intrinsics, rot_y, rot_z


@dataclass(frozen=True)
class CalibrationResult:
    """Fitted intrinsics, the reprojection error (rms, pixels), and per image whether its
    board was found (by the name given)."""

    intrinsics: Intrinsics
    rms_px: float
    used: list[str]
    rejected: list[str] = field(default_factory=list)


def board_points(pattern: tuple[int, int], square_m: float) -> np.ndarray:
    """Inner-corner positions ``(cols * rows, 3)`` on the board plane z = 0, metres, in
    OpenCV's order (row by row)."""
    cols, rows = pattern
    grid = np.mgrid[0:cols, 0:rows].T.reshape(-1, 2).astype(np.float32)
    return np.column_stack([grid * square_m, np.zeros(len(grid), np.float32)])


def find_corners(image: np.ndarray, pattern: tuple[int, int]) -> np.ndarray | None:
    """Subpixel inner corners ``(n, 1, 2)`` of a chessboard, or None if not found."""
    found, corners = cv2.findChessboardCorners(
        image, pattern, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found:
        return None
    crit = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_MAX_ITER, 50, 1e-4)
    return cv2.cornerSubPix(image, corners, (5, 5), (-1, -1), crit)


def calibrate(
    images: dict[str, np.ndarray], pattern: tuple[int, int], square_m: float
) -> CalibrationResult:
    """Calibrate from greyscale images (by name); at least 3 must show the whole board.
    Raises ``ValueError`` naming the images otherwise."""
    obj, img, used, rejected = [], [], [], []
    shape: tuple[int, int] | None = None
    for name, image in images.items():
        if shape is not None and image.shape != shape:
            raise ValueError(f"{name}: image is {image.shape}, the others {shape}")
        shape = image.shape
        corners = find_corners(image, pattern)
        if corners is None:
            rejected.append(name)
            continue
        obj.append(board_points(pattern, square_m))
        img.append(corners)
        used.append(name)
    if len(used) < 3 or shape is None:
        raise ValueError(
            f"need at least 3 images showing the whole {pattern[0]}x{pattern[1]} board, "
            f"found it in {len(used)}; not found in: {', '.join(rejected) or '-'}"
        )
    h, w = shape
    rms, k, dist, _, _ = cv2.calibrateCamera(obj, img, (w, h), None, None)
    d = [float(x) for x in np.ravel(dist)[:5]] + [0.0] * max(0, 5 - np.size(dist))
    intr = Intrinsics(
        w,
        h,
        float(k[0, 0]),
        float(k[1, 1]),
        float(k[0, 2]),
        float(k[1, 2]),
        tuple(d[:5]),  # type: ignore[arg-type]
    )
    return CalibrationResult(intr, float(rms), used, rejected)


def render_chessboard(
    intrinsics: Intrinsics,
    rvec: np.ndarray,
    tvec: np.ndarray,
    pattern: tuple[int, int],
    square_m: float,
    rng: np.random.Generator,
    blur_sigma_px: float = 0.7,
    noise_sigma: float = 2.0,
) -> np.ndarray:
    """An 8-bit image of a chessboard (``pattern`` inner corners, white margin of one
    square) at pose ``rvec, tvec`` (camera from board, OpenCV), through the distortion:
    each pixel's ray is undistorted and met with the board plane, 4x4 supersampled."""
    cam = CameraModel(intrinsics, CameraMount((0.0, 0.0, 0.0)))
    h, w = intrinsics.shape
    ss = 4
    off = (np.arange(ss) + 0.5) / ss - 0.5
    u, v = np.meshgrid(np.arange(w * ss) / ss + off[0], np.arange(h * ss) / ss + off[0])
    xy = cam.undistort(np.column_stack([u.ravel(), v.ravel()]))
    rays = np.column_stack([xy, np.ones(len(xy))])
    rmat, _ = cv2.Rodrigues(np.asarray(rvec, np.float64))
    t = np.asarray(tvec, np.float64).reshape(3)
    n = rmat[:, 2]  # board normal in the camera frame; the board passes through t
    s = (n @ t) / (rays @ n)
    pts = s[:, None] * rays - t  # camera frame, relative to the board origin
    bx, by = pts @ rmat[:, 0], pts @ rmat[:, 1]
    cols, rows = pattern
    i, j = np.floor(bx / square_m) + 1, np.floor(by / square_m) + 1  # squares from the edge
    inside = (i >= 0) & (i <= cols) & (j >= 0) & (j <= rows) & (s > 0)
    margin = (i >= -1) & (i <= cols + 1) & (j >= -1) & (j <= rows + 1) & (s > 0)
    val = np.where(inside, np.where((i + j) % 2 == 0, 20.0, 230.0), np.where(margin, 230.0, 90.0))
    img = val.reshape(h * ss, w * ss).reshape(h, ss, w, ss).mean(axis=(1, 3)).astype(np.float32)
    if blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), blur_sigma_px)
    img += noise_sigma * rng.standard_normal(img.shape, dtype=np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def synthetic_views(
    n_views: int, pattern: tuple[int, int], square_m: float, rng: np.random.Generator
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Board poses ``(rvec, tvec)`` (camera from board) 0.45-0.75 m ahead, tilted up to
    35 degrees about both axes, the board centred near the optical axis."""
    cols, rows = pattern
    centre = np.array([(cols - 1) * square_m / 2, (rows - 1) * square_m / 2, 0.0])
    views = []
    for _ in range(n_views):
        ax, ay = (math.radians(a) for a in rng.uniform(-35, 35, 2))
        rz = math.radians(rng.uniform(-15, 15))
        rmat = rot_z(rz) @ rot_y(ay) @ _rot_x(ax)
        dist = rng.uniform(0.45, 0.75)
        shift = np.array([*rng.uniform(-0.06, 0.06, 2), dist])
        t = shift - rmat @ centre
        rvec, _ = cv2.Rodrigues(rmat)
        views.append((rvec.ravel(), t))
    return views


def _rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
